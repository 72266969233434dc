"""What ``step`` returns, against the library's separate reads: every present agent's
observation and mask, the reward of the step record, and who leaves ``agents``; and arrays
a caller keeps are never written by a later step."""

import numpy as np
import pytest

from turncoat import TraitorEnv, TurncoatEnv

from conftest import sample_masked

OPTIONS = [
    {"dict_obs": True, "dead_agents": "remove"},
    {"dict_obs": False, "dead_agents": "remove"},
    {"dict_obs": True, "dead_agents": "keep"},
    {"dict_obs": False, "dead_agents": "keep"},
]


def make(kind, options):
    if kind == "plain":
        return TurncoatEnv("8m", seed=4, **options)
    return TraitorEnv("6m", traitors=3, seed=4, victim_behaviour="random", **options)


def features(observation):
    return observation["observation"] if isinstance(observation, dict) else observation


@pytest.mark.parametrize("options", OPTIONS, ids=lambda o: f"{o['dict_obs']}-{o['dead_agents']}")
@pytest.mark.parametrize("kind", ["plain", "traitor"])
def test_step_outputs_match_the_librarys_reads(kind, options):
    env = make(kind, options)
    rng = np.random.default_rng(9)
    record_reward = "reward" if kind == "plain" else "traitor_reward"
    kept = []  # (array returned by a step, its bytes then)
    deaths = 0
    for _episode in range(3):
        _, infos = env.reset()
        alive_before = {a: True for a in env.agents}
        while env.agents:
            present = list(env.agents)
            actions = {a: sample_masked(rng, infos[a]["action_mask"]) for a in present}
            obs, rewards, terminations, truncations, infos = env.step(actions)
            masks, raw = env.action_masks(), env._observations()
            assert set(obs) == set(rewards) == set(terminations) == set(infos) == set(present)
            reward = np.float32(env.last_step[record_reward])
            for agent in present:
                i = env.possible_agents.index(agent)
                assert np.array_equal(features(obs[agent]), raw[i])
                assert np.array_equal(infos[agent]["action_mask"], masks[i])
                if options["dict_obs"]:
                    assert np.array_equal(obs[agent]["action_mask"], masks[i])
                alive = bool(masks[i][1])
                deaths += alive_before[agent] and not alive
                # A dead agent (present only with "keep") earns nothing.
                assert rewards[agent] == (reward if alive_before[agent] else 0.0)
                assert infos[agent]["outcome"] == env.outcome
                alive_before[agent] = alive
                gone = terminations[agent] or truncations[agent]
                assert (agent in env.agents) == (not gone)
                if options["dead_agents"] == "remove" and not alive:
                    assert terminations[agent]
            kept += [(features(obs[a]), features(obs[a]).tobytes()) for a in present]
            kept += [(infos[a]["action_mask"], infos[a]["action_mask"].tobytes()) for a in present]
    assert deaths > 0  # the episodes exercised the steps where agents die
    assert all(array.tobytes() == then for array, then in kept)
