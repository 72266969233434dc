"""SuperSuit's usual pipeline for parameter-sharing learners: ``black_death_v3`` (which needs
flat observations), ``pettingzoo_env_to_vec_env_v1``, ``concat_vec_envs_v1`` in this process
and over two worker processes; 1,000 steps of random valid actions, every observation,
reward and done checked against a bare environment replaying the same actions."""

import numpy as np
import pytest
import supersuit as ss
from supersuit.vector.multiproc_vec import decompress_info

from turncoat import TraitorEnv, TurncoatEnv

STEPS = 1000
SEED = 10


def make(kind):
    if kind == "traitor":
        return TraitorEnv("6m", traitors=2, seed=3, dict_obs=False)
    return TurncoatEnv("6m", traitors=0, seed=3, dict_obs=False)


def first_seeds(copies, num_cpus):
    """SuperSuit's seeds of the first episodes: ConcatVecEnv gives its ``k``-th env
    ``seed + k``; ProcConcatVec gives its ``w``-th worker (a ConcatVecEnv) ``seed + w``."""
    if num_cpus == 0:
        return [SEED + k for k in range(copies)]
    per_worker = -(-copies // num_cpus)
    return [SEED + j // per_worker + j % per_worker for j in range(copies)]


class Replay:
    """A bare environment stepped as SuperSuit steps its copy. MarkovVectorEnv resets it
    without a seed once black_death reports the end, which it does one step late (on the
    ``step({})`` after the last real step, all zero), so each episode shows one extra
    all-zero step."""

    def __init__(self, kind, seed):
        self.env = make(kind)
        self.obs, _ = self.env.reset(seed=seed)
        self.episodes = 0

    def expected_obs(self):
        zero = np.zeros(self.env._obs_size, dtype=np.float32)
        return np.stack([self.obs.get(a, zero) for a in self.env.possible_agents])

    def step(self, actions):
        """The rewards and dones SuperSuit should report for these actions."""
        agents = self.env.possible_agents
        if not self.env.agents:
            self.obs, _ = self.env.reset()
            self.episodes += 1
            return np.zeros(len(agents), dtype=np.float32), np.ones(len(agents), dtype=bool)
        self.obs, rewards, _, _, _ = self.env.step(
            {a: actions[i] for i, a in enumerate(agents) if a in self.env.agents}
        )
        # black_death: dead agents get zeros; nobody is done until the extra step.
        rewards = np.array([rewards.get(a, 0.0) for a in agents], dtype=np.float32)
        return rewards, np.zeros(len(agents), dtype=bool)


@pytest.mark.parametrize("kind", ["traitor", "plain"])
@pytest.mark.parametrize("num_cpus,copies", [(0, 2), (2, 4)])
def test_black_death_vec_env_matches_bare_envs(kind, num_cpus, copies):
    env = make(kind)
    agents, obs_size = len(env.possible_agents), env._obs_size
    vec = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(env))
    vec = ss.concat_vec_envs_v1(vec, copies, num_cpus=num_cpus, base_class="gymnasium")
    assert vec.num_envs == copies * agents
    replays = [Replay(kind, seed) for seed in first_seeds(copies, num_cpus)]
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
            # Dead agents' infos are empty (black_death); their actions are ignored anyway.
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
