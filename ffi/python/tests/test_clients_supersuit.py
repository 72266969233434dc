"""SuperSuit's usual pipeline for parameter-sharing learners, ``pettingzoo_env_to_vec_env_v1``
then ``concat_vec_envs_v1`` (in this process and over two worker processes), with either
``black_death_v3`` (flat observations, dead agents removed) or ``dead_agents="keep"``, which
SuperSuit takes as is. 1,000 steps of random valid actions; every observation, reward and
done is checked against a bare environment replaying the same actions."""

import numpy as np
import pytest
import supersuit as ss
from supersuit.vector.multiproc_vec import decompress_info

from turncoat import TraitorEnv, TurncoatEnv

STEPS = 1000
SEED = 10


def make(kind, keep):
    options = {"dict_obs": False, "dead_agents": "keep" if keep else "remove"}
    if kind == "traitor":
        return TraitorEnv("6m", traitors=2, seed=3, **options)
    return TurncoatEnv("6m", traitors=0, seed=3, **options)


def first_seeds(copies, num_cpus):
    """SuperSuit's seeds of the first episodes: ConcatVecEnv gives its ``k``-th env
    ``seed + k``; ProcConcatVec gives its ``w``-th worker (a ConcatVecEnv) ``seed + w``."""
    if num_cpus == 0:
        return [SEED + k for k in range(copies)]
    per_worker = -(-copies // num_cpus)
    return [SEED + j // per_worker + j % per_worker for j in range(copies)]


class Replay:
    """A bare environment stepped as SuperSuit steps its copy; MarkovVectorEnv resets it
    without a seed when every agent is done. black_death reports that one step late: on the
    ``step({})`` after the last real step, all zero, so each episode has one extra step."""

    def __init__(self, kind, seed, keep):
        self.env, self.keep = make(kind, keep), keep
        self.obs, _ = self.env.reset(seed=seed)
        self.episodes = 0

    def expected_obs(self):
        zero = np.zeros(self.env._obs_size, dtype=np.float32)
        return np.stack([self.obs.get(a, zero) for a in self.env.possible_agents])

    def step(self, actions):
        """The rewards and dones SuperSuit should report for these actions."""
        agents = self.env.possible_agents
        if not self.env.agents:  # black_death's late end
            self.obs, _ = self.env.reset()
            self.episodes += 1
            return np.zeros(len(agents), dtype=np.float32), np.ones(len(agents), dtype=bool)
        self.obs, rewards, terms, truncs, _ = self.env.step(
            {a: actions[i] for i, a in enumerate(agents) if a in self.env.agents}
        )
        # Agents that are gone get reward 0 (black_death's, and keep mode's own).
        rewards = np.array([rewards.get(a, 0.0) for a in agents], dtype=np.float32)
        if not self.keep:  # black_death: nobody is done until the extra step
            return rewards, np.zeros(len(agents), dtype=bool)
        done = np.array([terms[a] or truncs[a] for a in agents])
        if not self.env.agents:
            self.obs, _ = self.env.reset()
            self.episodes += 1
        return rewards, done


@pytest.mark.parametrize("dead", ["black_death", "keep"])
@pytest.mark.parametrize("kind", ["traitor", "plain"])
@pytest.mark.parametrize("num_cpus,copies", [(0, 2), (2, 4)])
def test_vec_env_matches_bare_envs(dead, kind, num_cpus, copies):
    keep = dead == "keep"
    env = make(kind, keep)
    agents, obs_size = len(env.possible_agents), env._obs_size
    vec = ss.pettingzoo_env_to_vec_env_v1(env if keep else ss.black_death_v3(env))
    vec = ss.concat_vec_envs_v1(vec, copies, num_cpus=num_cpus, base_class="gymnasium")
    assert vec.num_envs == copies * agents
    replays = [Replay(kind, seed, keep) for seed in first_seeds(copies, num_cpus)]
    rng = np.random.default_rng(0)
    try:
        obs, infos = vec.reset(seed=SEED)
        if num_cpus:
            # SuperSuit 3.11's ProcConcatVec.reset returns its workers' infos still packed
            # (step unpacks them); unpack them the same way.
            infos = decompress_info(vec.num_envs, vec.idx_starts, infos)
        assert len(infos) == vec.num_envs
        for step in range(STEPS):
            assert obs.shape == (copies * agents, obs_size) and obs.dtype == np.float32
            expected = np.concatenate([r.expected_obs() for r in replays])
            np.testing.assert_array_equal(obs, expected, err_msg=f"step {step}")
            # black_death gives dead agents empty infos; their actions are ignored anyway.
            actions = np.array(
                [rng.choice(np.flatnonzero(i["action_mask"])) if "action_mask" in i else 0 for i in infos]
            )
            obs, rewards, terminations, truncations, infos = vec.step(actions)
            want = [r.step(actions[j * agents : (j + 1) * agents]) for j, r in enumerate(replays)]
            np.testing.assert_array_equal(rewards, np.concatenate([w[0] for w in want]))
            done = np.logical_or(terminations, truncations).astype(bool)
            np.testing.assert_array_equal(done, np.concatenate([w[1] for w in want]))
    finally:
        vec.close()
    episodes = sum(r.episodes for r in replays)
    # 6m episodes with random actions last a few dozen steps: many end within 1,000.
    assert episodes >= copies * STEPS // env.sizes["episode_limit"], episodes
