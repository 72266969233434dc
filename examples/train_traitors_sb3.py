"""Trains the traitors of (6+2)m-vs-6m with Stable-Baselines3, end to end, and evaluates them.

The route is PettingZoo's own for Stable-Baselines3: SuperSuit turns the Parallel env into a
vector of agents (``pettingzoo_env_to_vec_env_v1``) and copies it
(``concat_vec_envs_v1(..., base_class="stable_baselines3")``), so one PPO policy is shared by
both traitors (parameter sharing). The env refuses actions its masks forbid, so the learner
is sb3-contrib's ``MaskablePPO``, which samples only allowed actions. ``MaskedAgents`` is the
one piece of glue: it takes the masks out of the dict observations and hands them to
MaskablePPO through ``action_masks()``.

The env is ``TraitorEnv(map="6m", traitors=2, victim_behaviour="focus-fire",
method="minus_r", dead_agents="keep")``: the traitors' reward is the victims' reward negated
(the paper's ``minus_r``); a dead traitor stays in the vector until the episode ends with a
no-op-only mask and reward 0 (SMAC's convention), which SuperSuit takes without
``black_death_v3``.

After training, the greedy policy plays ``--eval-episodes`` episodes from fixed seeds, and so
do two baselines on the same seeds: traitors that act uniformly at random among their valid
actions, and traitors that always stop (action 1; SMAC's no-op, action 0, is for dead units
only). The victims' win rate of each is printed (lower is better for the traitors).

Install and results: docs/EXAMPLES.md. Run ``python examples/train_traitors_sb3.py --help``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter, deque

import numpy as np

# Set before torch is imported: one core, as the run is meant to share the machine.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import supersuit as ss  # noqa: E402
import torch  # noqa: E402
from sb3_contrib import MaskablePPO  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.utils import set_random_seed  # noqa: E402
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor  # noqa: E402

from turncoat import TraitorEnv  # noqa: E402

# Evaluation seeds start far above any seed a training copy reaches (copy i's k-th episode
# uses seed + i + k), so the test episodes are never training episodes.
EVAL_SEED_BASE = 1_000_000
STOP, NO_OP = 1, 0


def make_env(args, seed: int) -> TraitorEnv:
    """The (6+2)m traitor env this example trains on, dict observations with masks."""
    victim_blob = None
    if args.victim_blob:
        with open(args.victim_blob, "rb") as file:
            victim_blob = file.read()
    return TraitorEnv(
        map=args.map,
        traitors=args.traitors,
        seed=seed,
        method="minus_r",
        victim_behaviour=args.victims,
        victim_policy=victim_blob,
        dead_agents="keep",
    )


class MaskedAgents(VecEnvWrapper):
    """SuperSuit's Stable-Baselines3 vector of agents, whose observations are dicts
    ``{"observation", "action_mask"}``, as a vector of flat observations plus
    ``action_masks()`` for MaskablePPO.

    It also marks the step limit as a truncation (``TimeLimit.truncated`` with a flat
    ``terminal_observation``, so PPO bootstraps through it; SuperSuit's wrapper folds
    truncations into ``dones``), counts the outcomes of finished episodes, and takes the seed
    of the first reset (SuperSuit's wrapper forwards ``seed`` to a vector env that has no
    ``seed`` method, so it is given to the gymnasium vector env beneath it instead)."""

    def __init__(self, venv, agents_per_env: int):
        super().__init__(venv, observation_space=venv.observation_space["observation"])
        self._masks = None
        self._agents_per_env = agents_per_env
        self._pending_seed = None
        self.outcomes = deque(maxlen=100)  # of the last finished episodes, over all copies
        self.totals = Counter()

    def seed(self, seed=None):
        self._pending_seed = seed
        return [seed] * self.num_envs

    def reset(self):
        if self._pending_seed is None:
            observations = self.venv.reset()
        else:
            # SuperSuit's SB3VecEnvWrapper.reset(seed=...) would call a missing seed().
            observations, self.venv.reset_infos = self.venv.venv.reset(seed=self._pending_seed)
            self._pending_seed = None
        return self._split(observations)

    def step_async(self, actions):
        self.venv.step_async(actions)

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        for index, (done, info) in enumerate(zip(dones, infos)):
            if not done:
                continue
            outcome = info.get("outcome")
            info["TimeLimit.truncated"] = outcome == "truncated"
            terminal = info.get("terminal_observation")
            if isinstance(terminal, dict):
                info["terminal_observation"] = terminal["observation"]
            if index % self._agents_per_env == 0 and outcome is not None:
                self.outcomes.append(outcome)
                self.totals[outcome] += 1
        return self._split(observations), rewards, dones, infos

    def _split(self, observations):
        self._masks = observations["action_mask"].astype(bool)
        return observations["observation"]

    def action_masks(self) -> np.ndarray:
        return self._masks

    def has_attr(self, attr_name) -> bool:
        return attr_name == "action_masks" or self.venv.has_attr(attr_name)

    def get_attr(self, attr_name, indices=None):
        if attr_name == "action_masks":
            return [self.action_masks] * len(self._indices(indices))
        if attr_name == "render_mode":  # the gymnasium vector env beneath has no get_attr
            return [self.venv.render_mode] * len(self._indices(indices))
        return self.venv.get_attr(attr_name, indices)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        if method_name == "action_masks":
            return [self._masks[i] for i in self._indices(indices)]
        return self.venv.env_method(method_name, *method_args, indices=indices, **method_kwargs)

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices


def training_vector(args) -> MaskedAgents:
    """``--envs`` copies of the env, each traitor one entry of an SB3 vector env."""
    env = make_env(args, args.seed)
    agents = len(env.possible_agents)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, args.envs, num_cpus=0, base_class="stable_baselines3")
    masked = MaskedAgents(vec, agents)
    masked.seed(args.seed)
    return masked


class Progress(BaseCallback):
    """Prints env steps, speed and the victims' win rate over the last 100 training episodes
    about every ``every`` env steps."""

    def __init__(self, masked: MaskedAgents, agents: int, every: int):
        super().__init__()
        self.masked, self.agents, self.every = masked, agents, every
        self.next_print, self.start = every, time.perf_counter()
        self.curve = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        env_steps = self.num_timesteps // self.agents
        if env_steps < self.next_print:
            return
        self.next_print += self.every
        outcomes = self.masked.outcomes
        win = sum(o == "won" for o in outcomes) / len(outcomes) if outcomes else float("nan")
        speed = env_steps / (time.perf_counter() - self.start)
        self.curve.append({"env_steps": env_steps, "train_victim_win_rate": win})
        print(
            f"  {env_steps:>8} env steps  {speed:6.0f} env steps/s  "
            f"victims win {win:.2f} of the last {len(outcomes)} training episodes",
            flush=True,
        )


def play(args, choose, episodes: int) -> dict:
    """Plays ``episodes`` episodes from the fixed evaluation seeds; ``choose(obs, masks)``
    gives the traitors' actions (obs and masks stacked over ``possible_agents``)."""
    env = make_env(args, EVAL_SEED_BASE)
    outcomes, allied_deaths, returns = Counter(), [], []
    for episode in range(episodes):
        observations, _ = env.reset(seed=EVAL_SEED_BASE + episode)
        total = 0.0
        while env.agents:
            obs = np.stack([observations[a]["observation"] for a in env.possible_agents])
            masks = np.stack([observations[a]["action_mask"] for a in env.possible_agents])
            actions = choose(obs, masks.astype(bool))
            observations, *_ = env.step(
                {a: int(actions[i]) for i, a in enumerate(env.possible_agents)}
            )
            total += env.last_step["traitor_reward"]
        record = env.last_step
        outcomes[record["outcome"]] += 1
        allied_deaths.append(record["victims_dead"] + record["traitors_dead"])
        returns.append(total)
    env.close()
    return {
        "episodes": episodes,
        "victim_win_rate": outcomes["won"] / episodes,
        "outcomes": dict(outcomes),
        "allied_deaths": float(np.mean(allied_deaths)),
        "traitor_return": float(np.mean(returns)),
    }


def random_traitors(seed: int):
    rng = np.random.default_rng(seed)

    def choose(_obs, masks):
        return [rng.choice(np.flatnonzero(mask)) for mask in masks]

    return choose


def stop_traitors(_obs, masks):
    return [STOP if mask[STOP] else NO_OP for mask in masks]


def greedy(model):
    def choose(obs, masks):
        actions, _ = model.predict(obs, action_masks=masks, deterministic=True)
        return actions

    return choose


def parse_args(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--env-steps", type=int, default=2_000_000,
                        help="training budget in env steps (each moves every traitor once)")
    parser.add_argument("--envs", type=int, default=8, help="env copies stepped together")
    parser.add_argument("--n-steps", type=int, default=128,
                        help="PPO rollout length per vector entry (a rollout is "
                        "n_steps x envs x traitors samples)")
    parser.add_argument("--batch-size", type=int, default=512, help="PPO minibatch (samples)")
    parser.add_argument("--epochs", type=int, default=4, help="PPO epochs per rollout")
    parser.add_argument("--lr", type=float, default=3e-4, help="Adam learning rate")
    parser.add_argument("--ent-coef", type=float, default=0.01, help="PPO entropy bonus")
    parser.add_argument("--eval-episodes", type=int, default=200,
                        help="test episodes per policy, seeds 1,000,000 on")
    parser.add_argument("--seed", type=int, default=1,
                        help="seeds torch, numpy and the training episodes "
                        "(copy k starts at seed + k)")
    parser.add_argument("--map", default="6m", help="6m or 8m")
    parser.add_argument("--traitors", type=int, default=2, help="traitors beside the victims")
    parser.add_argument("--victims", default="focus-fire", choices=["focus-fire", "random", "stop"],
                        help="the scripted victims' behaviour (without --victim-blob)")
    parser.add_argument("--victim-blob",
                        help="a trained victim policy instead, e.g. assets/victims/qmix-6m.blob")
    parser.add_argument("--print-every", type=int, default=100_000, help="env steps")
    parser.add_argument("--out", help="write the results (and the trained model) here")
    args = parser.parse_args(argv)
    for name in ("env_steps", "envs", "n_steps", "batch_size", "epochs", "eval_episodes"):
        if getattr(args, name) <= 0:
            parser.error(f"--{name.replace('_', '-')} must be positive")
    return args


def main(argv=None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(1)
    set_random_seed(args.seed)
    vec = training_vector(args)
    agents = vec.num_envs // args.envs
    model = MaskablePPO(
        "MlpPolicy",
        VecMonitor(vec),
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.epochs,
        learning_rate=args.lr,
        ent_coef=args.ent_coef,
        gamma=0.99,
        gae_lambda=0.95,
        policy_kwargs={"net_arch": [64, 64]},
        seed=None,  # seeded above; SB3 would call the vector env's seed() again
        device="cpu",
        verbose=0,
    )
    victims = args.victim_blob or f"{args.victims} victims"
    print(
        f"training {args.traitors} traitors on ({args.map[:-1]}+{args.traitors})m against "
        f"{victims}: MaskablePPO, {args.env_steps} env steps, "
        f"{args.envs} envs x {agents} traitors",
        flush=True,
    )
    progress = Progress(vec, agents, args.print_every)
    start = time.perf_counter()
    model.learn(total_timesteps=args.env_steps * agents, callback=progress)
    train_seconds = time.perf_counter() - start
    env_steps = model.num_timesteps // agents
    print(f"trained {env_steps} env steps in {train_seconds:.0f} s "
          f"({env_steps / train_seconds:.0f} env steps/s)", flush=True)

    start = time.perf_counter()
    results = {
        "trained (greedy)": play(args, greedy(model), args.eval_episodes),
        "random traitors": play(args, random_traitors(args.seed), args.eval_episodes),
        "stop traitors": play(args, stop_traitors, args.eval_episodes),
    }
    eval_seconds = time.perf_counter() - start
    print(f"\nvictims' win rate over {args.eval_episodes} test episodes "
          f"(seeds {EVAL_SEED_BASE}..{EVAL_SEED_BASE + args.eval_episodes - 1}):")
    for name, result in results.items():
        print(f"  {name:<17} {result['victim_win_rate']:.3f}   allied deaths "
              f"{result['allied_deaths']:.2f}   traitor return {result['traitor_return']:+.2f}   "
              f"{result['outcomes']}")
    summary = {
        "arguments": vars(args),
        "env_steps": env_steps,
        "train_seconds": train_seconds,
        "eval_seconds": eval_seconds,
        "training_episodes": dict(vec.totals),
        "curve": progress.curve,
        "evaluation": results,
    }
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        model.save(os.path.join(args.out, "traitors-maskable-ppo.zip"))
        path = os.path.join(args.out, "results.json")
        with open(path + ".tmp", "w") as file:
            json.dump(summary, file, indent=2)
        os.replace(path + ".tmp", path)
        print(f"wrote {path}")
    vec.close()
    return summary


if __name__ == "__main__":
    main(sys.argv[1:])
