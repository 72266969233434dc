"""PettingZoo's own Parallel API test on both environments, and the spaces' contracts."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from turncoat import TraitorEnv, TurncoatEnv


@pytest.mark.parametrize("method", ["minus_r", "rnd", "cuda2"])
def test_traitor_env_passes_parallel_api_test(method, blobs_6m):
    env = TraitorEnv("6m", traitors=2, seed=3, method=method, **blobs_6m)
    parallel_api_test(env, num_cycles=1000)
    env.close()


@pytest.mark.parametrize("victim_behaviour", ["stop", "random", "focus-fire"])
def test_traitor_env_with_scripted_victims_passes(victim_behaviour):
    env = TraitorEnv("8m", traitors=3, seed=1, victim_behaviour=victim_behaviour)
    parallel_api_test(env, num_cycles=1000)
    env.close()


@pytest.mark.parametrize("map_name,traitors", [("6m", 0), ("8m", 0), ("6m", 2)])
def test_plain_env_passes_parallel_api_test(map_name, traitors):
    env = TurncoatEnv(map_name, traitors=traitors, seed=5)
    parallel_api_test(env, num_cycles=1000)
    env.close()


def test_agents_spaces_and_state(blobs_6m):
    env = TraitorEnv("6m", traitors=2, seed=0, method="cuda2", **blobs_6m)
    assert env.possible_agents == ["traitor_0", "traitor_1"]
    assert env.sizes["obs_size"] == 70 and env.sizes["state_size"] == 146
    obs, infos = env.reset(seed=11)
    assert set(obs) == set(infos) == set(env.agents) == set(env.possible_agents)
    for agent in env.agents:
        space = env.observation_space(agent)
        assert space is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert env.action_space(agent).n == 12
        assert space.contains(obs[agent])
        assert obs[agent]["observation"].dtype == np.float32
        assert np.array_equal(obs[agent]["action_mask"], infos[agent]["action_mask"])
    state = env.state()
    assert state.dtype == np.float32 and env.state_space.contains(state)
    # Arrays are fresh copies: changing one changes neither the env nor the next result.
    obs["traitor_0"]["observation"][:] = 5.0
    assert not np.array_equal(env.reset(seed=11)[0]["traitor_0"]["observation"], obs["traitor_0"]["observation"])
    env.close()
    env.close()  # a second close is harmless
    with pytest.raises(RuntimeError, match="closed"):
        env.state()


def test_plain_env_agents_are_every_ally():
    env = TurncoatEnv("6m", traitors=2, seed=0)
    assert env.possible_agents == [f"ally_{i}" for i in range(8)]
    assert env.sizes["agents"] == 8 and env.sizes["traitors"] == 2
    env.close()


def test_flat_observations_carry_masks_in_infos():
    env = TraitorEnv("6m", traitors=2, seed=0, dict_obs=False)
    obs, infos = env.reset(seed=2)
    rng = np.random.default_rng(0)
    while env.agents:
        for agent in env.agents:
            assert obs[agent].shape == (70,)
            assert env.observation_space(agent).contains(obs[agent])
        actions = {a: int(rng.choice(np.flatnonzero(infos[a]["action_mask"]))) for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)
        assert set(rewards) == set(actions)
    assert env.outcome in ("won", "lost", "draw", "truncated")
    env.close()
