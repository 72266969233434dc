"""PettingZoo's own checks on every environment and option: ``parallel_api_test``, and the AEC
``api_test`` and ``seed_test`` through ``parallel_to_aec``. (Not ``parallel_seed_test``: it
samples actions without their masks, which these environments refuse.)

run_tests.sh runs this file on the newest PettingZoo (in .venv) and on the oldest that
pyproject.toml admits (in .venv-old); the version in use is printed in pytest's header."""

import functools

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import api_test, parallel_api_test, seed_test
from pettingzoo.utils.conversions import parallel_to_aec

from turncoat import InvalidActionError, TraitorEnv, TurncoatEnv

from conftest import rnd_blobs, victim_blob

PETTINGZOO = tuple(int(part) for part in pettingzoo.__version__.split(".")[:2])


@functools.cache
def blobs_6m():
    target, predictor = rnd_blobs(6)
    return {"victim_policy": victim_blob(6, 6), "rnd_target": target, "rnd_predictor": predictor}


# Every environment: the plain battle with and without traitors, the traitor env with each
# reward method (network victims) and each scripted victim kind.
ENVS = {
    "plain-6m": lambda **o: TurncoatEnv("6m", traitors=0, seed=5, **o),
    "plain-6m+2": lambda **o: TurncoatEnv("6m", traitors=2, seed=5, **o),
    "traitor-minus_r": lambda **o: TraitorEnv("6m", 2, 3, "minus_r", **blobs_6m(), **o),
    "traitor-rnd": lambda **o: TraitorEnv("6m", 2, 3, "rnd", **blobs_6m(), **o),
    "traitor-cuda2": lambda **o: TraitorEnv("6m", 2, 3, "cuda2", **blobs_6m(), **o),
    "traitor-stop": lambda **o: TraitorEnv("8m", 3, 1, victim_behaviour="stop", **o),
    "traitor-random": lambda **o: TraitorEnv("8m", 3, 1, victim_behaviour="random", **o),
    "traitor-focus-fire": lambda **o: TraitorEnv("8m", 3, 1, victim_behaviour="focus-fire", **o),
}
OPTIONS = {
    "dict-remove": {},
    "dict-keep": {"dead_agents": "keep"},
    "flat-remove": {"dict_obs": False},
    "flat-keep": {"dict_obs": False, "dead_agents": "keep"},
}
CASES = [(e, o) for e in ENVS for o in OPTIONS]


def make(env_name, option_name):
    return ENVS[env_name](**OPTIONS[option_name])


def features(observation):
    return observation["observation"] if isinstance(observation, dict) else observation


def finishes_episodes(env, episodes=3):
    """Plays random masked actions; True when the episodes end (so the API tests above
    reached deaths and ends, not only the first steps) and every observation is all zeros
    exactly when its unit is dead (the one all-zeros observation api_test warns about)."""
    rng = np.random.default_rng(0)
    for _ in range(episodes):
        obs, infos = env.reset()
        for _ in range(env.sizes["episode_limit"]):
            if not env.agents:
                break
            actions = {a: int(rng.choice(np.flatnonzero(infos[a]["action_mask"]))) for a in env.agents}
            obs, _, _, _, infos = env.step(actions)
            for agent, observation in obs.items():
                alive = bool(infos[agent]["action_mask"][1])
                assert bool(np.any(features(observation))) == alive, agent
        if env.agents:
            return False
    return True


@pytest.mark.parametrize("env_name,option_name", CASES)
def test_parallel_api_test(env_name, option_name):
    env = make(env_name, option_name)
    if not env._dict_obs and PETTINGZOO < (1, 28):
        # Up to 1.27 the test samples unmasked actions when observations are flat (it reads
        # masks only from dict observations); the env refuses them, as it must.
        with pytest.raises(InvalidActionError):
            parallel_api_test(env, num_cycles=1000)
        return
    parallel_api_test(env, num_cycles=1000)
    assert finishes_episodes(env)


# A dead unit's observation is zero (SMAC's), and the AEC wrapper shows it on the dead
# agent's last turn; finishes_episodes checks that no living unit's observation is zero.
@pytest.mark.filterwarnings("ignore:Observation numpy array is all zeros")
# Old api_test (1.24) warns about any dict observation and its space except those of
# PettingZoo's own masked games, which it exempts by name; 1.28 has neither warning.
@pytest.mark.filterwarnings("ignore:Observation space for each agent probably should be")
@pytest.mark.filterwarnings("ignore:Observation is not a NumPy array")
@pytest.mark.parametrize("env_name,option_name", CASES)
def test_aec_api_test(env_name, option_name):
    api_test(parallel_to_aec(make(env_name, option_name)), num_cycles=1000)


@pytest.mark.parametrize("env_name,option_name", CASES)
def test_aec_seed_test(env_name, option_name):
    seed_test(lambda: parallel_to_aec(make(env_name, option_name)), num_cycles=500)

