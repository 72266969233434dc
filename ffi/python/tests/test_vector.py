"""The vector environments: ``n`` environments in one call give, for every thread count,
what ``n`` single environments give stepped one by one (with the documented seeds and
same-step reset); outputs are the same arrays every call; bad input is refused naming the
argument and moves nothing."""

import ctypes

import numpy as np
import pytest

from turncoat import InvalidActionError, TraitorEnv, TurncoatEnv, _native_vector
from turncoat.vector import VectorEnv, VectorTraitorEnv


OUTCOMES = ["running", "won", "lost", "draw", "truncated"]


def features(observation):
    return observation["observation"] if isinstance(observation, dict) else observation


def bits(array: np.ndarray) -> np.ndarray:
    """The array's bytes, so that equality is bit equality (-0.0 differs from 0.0)."""
    return np.ascontiguousarray(array).view(np.uint8)


def compare_with_singles(vector, singles, steps, rng):
    """Steps ``vector`` and ``singles`` with the same random valid actions and checks every
    output; returns the number of episodes that ended."""
    n = vector.num_envs
    seeds = [int(s) for s in vector.episode_seeds()]
    obs, infos = vector.reset()
    for k, single in enumerate(singles):
        single.reset(seed=seeds[k])
    ended = 0
    for _ in range(steps):
        actions = vector.sample_actions(rng)
        assert actions.dtype == np.uint8 and actions.shape == (n, vector.n_agents)
        # Every drawn action is in its mask (a dead agent's is no-op).
        chosen = np.take_along_axis(infos["action_mask"], actions[..., None].astype(np.intp), -1)
        assert (chosen == 1).all()
        obs, rewards, terminated, truncated, infos = vector.step(actions)
        for k, single in enumerate(singles):
            live = list(single.agents)
            step_obs, step_rewards, terms, truncs, _ = single.step(
                {a: int(actions[k, single.possible_agents.index(a)]) for a in live}
            )
            outcome = single.outcome
            assert rewards[k] == np.float32(step_rewards[live[0]])
            assert terminated[k] == (outcome in ("won", "lost", "draw"))
            assert truncated[k] == (outcome == "truncated")
            assert infos["_final_obs"][k] == (outcome != "running")
            assert infos["outcome"][k] == OUTCOMES.index(outcome)
            if outcome != "running":
                ended += 1
                for agent in live:
                    i = single.possible_agents.index(agent)
                    expected = features(step_obs[agent])
                    assert np.array_equal(bits(infos["final_obs"][k, i]), bits(expected))
                assert np.array_equal(bits(infos["final_state"][k]), bits(single.state()))
                seeds[k] += n
                step_obs, _ = single.reset(seed=seeds[k])
            assert vector.episode_seeds()[k] == seeds[k]
            assert vector.hashes()[k] == single.hash()
            assert np.array_equal(bits(infos["state"][k]), bits(single.state()))
            assert np.array_equal(infos["action_mask"][k], single.action_masks())
            for i, agent in enumerate(single.possible_agents):
                if agent in single.agents:
                    assert np.array_equal(bits(obs[k, i]), bits(features(step_obs[agent])))
                else:
                    # SMAC's convention: a dead agent stays, observing zeros, no-op only.
                    assert not obs[k, i].any()
                    assert infos["action_mask"][k, i].tolist() == [1] + [0] * (vector.n_actions - 1)
    return ended


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_plain_vector_equals_single_envs(threads):
    vector = VectorEnv(5, map="8m", seed=20, threads=threads)
    assert vector.threads == threads
    singles = [TurncoatEnv("8m", seed=20 + k) for k in range(5)]
    ended = compare_with_singles(vector, singles, 150, np.random.default_rng(threads))
    assert ended >= 5


def test_traitor_vector_equals_single_envs(blobs_6m):
    args = dict(map="6m", traitors=2, seed=3, method="cuda2", **blobs_6m)
    vector = VectorTraitorEnv(3, threads=2, **args)
    singles = [TraitorEnv(**{**args, "seed": 3 + k}) for k in range(3)]
    ended = compare_with_singles(vector, singles, 100, np.random.default_rng(7))
    assert ended >= 3


def test_every_thread_count_gives_the_same_bits():
    vectors = [VectorEnv(9, map="8m", seed=4, threads=t) for t in (1, 2, 4, 9, None)]
    rng = np.random.default_rng(0)
    for v in vectors:
        v.reset()
    for _ in range(60):
        actions = vectors[0].sample_actions(rng)
        results = [v.step(actions) for v in vectors]
        first = results[0]
        for other in results[1:]:
            for a, b in zip(first[:4], other[:4]):
                assert np.array_equal(bits(a), bits(b))
            for key in ("state", "action_mask", "final_obs", "final_state", "_final_obs"):
                assert np.array_equal(bits(first[4][key]), bits(other[4][key]))


def test_outputs_are_the_same_arrays_every_call():
    env = VectorEnv(4, map="6m", seed=1, threads=2)
    obs, infos = env.reset()
    addresses = (obs.ctypes.data, infos["state"].ctypes.data, infos["action_mask"].ctypes.data)
    rng = np.random.default_rng(1)
    for _ in range(3):
        out, rewards, terminated, truncated, step_infos = env.step(env.sample_actions(rng))
        assert out is obs and step_infos is infos and rewards is env.rewards
        now = (out.ctypes.data, infos["state"].ctypes.data, infos["action_mask"].ctypes.data)
        assert now == addresses
    assert obs.shape == (4, 6, env.obs_size) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert env.action_space.contains(env.sample_actions(rng).astype(np.int64))
    assert str(env.metadata["autoreset_mode"].value) == "SameStep"
    assert terminated.dtype == np.bool_ and infos["action_mask"].dtype == np.int8


def test_reset_seeds():
    env = VectorEnv(3, map="6m", seed=10)
    assert env.episode_seeds().tolist() == [10, 11, 12]
    fresh = [TurncoatEnv("6m", seed=s).hash() for s in (10, 11, 12)]
    assert env.hashes().tolist() == fresh
    env.step(env.sample_actions(np.random.default_rng(0)))
    # The first reset() restarts from the construction seeds, later ones from the next seeds.
    env.reset()
    assert env.hashes().tolist() == fresh
    env.reset()
    assert env.episode_seeds().tolist() == [13, 14, 15]
    env.reset(seed=100)
    assert env.hashes().tolist() == [TurncoatEnv("6m", seed=100 + k).hash() for k in range(3)]
    env.reset(seed=[7, 8, 9])
    assert env.episode_seeds().tolist() == [7, 8, 9]
    before = env.hashes().tolist()
    with pytest.raises(ValueError, match="seed must hold 3 seeds"):
        env.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="seed must be in"):
        env.reset(seed=-1)
    assert env.hashes().tolist() == before
    explicit = VectorEnv(2, map="6m", seeds=[5, 500])
    assert explicit.hashes().tolist() == [TurncoatEnv("6m", seed=s).hash() for s in (5, 500)]


def test_the_ctypes_structs_match_the_abi():
    # Pinned in tests/tests/ffi_abi/vector.rs for the Rust structs.
    assert ctypes.sizeof(_native_vector.VectorBuffers) == 18 * 8
    assert ctypes.sizeof(_native_vector.VectorSizes) == 10 * 8


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        (dict(n=0), ValueError, "n must be at least 1, got 0"),
        (dict(n=2.5), TypeError, "n must be an integer"),
        (dict(n=1 << 17), ValueError, "n_envs is 131072, more than TURNCOAT_VECTOR_MAX_ENVS"),
        (dict(n=2, threads=0), ValueError, "threads must be at least 1, got 0"),
        (dict(n=2, threads=-1), ValueError, "threads must be at least 1"),
        (dict(n=2, seeds=[1]), ValueError, "seeds must hold 2 seeds"),
        (dict(n=2, seeds=[1, -1]), ValueError, "seeds: seed must be in"),
        (dict(n=2, seed=-3), ValueError, "seed must be in"),
    ],
)
def test_bad_construction_arguments(kwargs, error, message):
    with pytest.raises(error, match=message):
        VectorEnv(map="6m", **kwargs)


def test_a_huge_thread_count_is_clamped():
    # 2**40 threads aborted the interpreter at the first reset (an allocation failure).
    env = VectorEnv(2, map="8m", seed=1, threads=2**40)
    assert env.threads == 2
    obs, infos = env.reset()
    env.step(env.sample_actions(np.random.default_rng(0)))
    assert VectorEnv(300, map="6m", threads=1000).threads == 64


def test_bad_actions_move_nothing():
    env = VectorEnv(4, map="6m", seed=2, threads=2)
    obs, infos = env.reset()
    rng = np.random.default_rng(5)
    good = env.sample_actions(rng)
    hashes = env.hashes().copy()
    kept = [a.copy() for a in (obs, infos["state"], infos["action_mask"], env.rewards)]

    def refused(actions, error, message):
        with pytest.raises(error, match=message):
            env.step(actions)
        assert env.hashes().tolist() == hashes.tolist()
        for before, now in zip(kept, (obs, infos["state"], infos["action_mask"], env.rewards)):
            assert np.array_equal(before, now)

    refused(good[:3], ValueError, r"actions must have shape \(4, 6\)")
    refused(good.ravel(), ValueError, r"actions must have shape \(4, 6\)")
    refused(good.astype(np.float32), TypeError, "actions must be integers, got dtype float32")
    wide = good.astype(np.int64)
    wide[2, 4] = 12
    refused(wide, InvalidActionError, r"envs\[2\]: agent 4: action 12 is outside 0..11")
    wide[2, 4] = -1
    refused(wide, InvalidActionError, r"envs\[2\]: agent 4: action -1 is outside")
    # A value in range that the mask forbids (no-op for a live agent) is the library's check.
    masked = good.copy()
    masked[3, 1] = 0
    refused(masked, InvalidActionError, r"envs\[3\]: agent 1: action 0 is not available")
    env.step(good)
    assert env.hashes().tolist() != hashes.tolist()


def test_closed_vector_raises():
    env = VectorEnv(2, map="6m")
    env.close()
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.ones((2, 6), dtype=np.uint8))
