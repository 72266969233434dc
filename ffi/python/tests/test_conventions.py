"""The conventions third-party code relies on: pickling, stepping after the end, actions for
absent agents, and SMAC's dead agents (``dead_agents="keep"``)."""

import copy
import pickle

import numpy as np
import pytest

from turncoat import InvalidActionError, TraitorEnv, TurncoatEnv

from conftest import sample_masked

NO_OP_ONLY = np.eye(1, 12, 0, dtype=np.int8)[0]  # 6m: 6 + 6 actions, only action 0 allowed


def features(observation):
    return observation["observation"] if isinstance(observation, dict) else observation


def fingerprint(env):
    return env.hash(), env.snapshot(), env.state().tobytes(), list(env.agents), env.last_step


def random_actions(env, infos, rng):
    return {a: sample_masked(rng, infos[a]["action_mask"]) for a in env.agents}


def comparable(step_result):
    obs, rewards, terminations, truncations, infos = step_result
    obs = {a: features(o).tobytes() for a, o in obs.items()}
    masks = {a: i["action_mask"].tobytes() for a, i in infos.items()}
    return obs, rewards, terminations, truncations, masks


def make(kind, blobs):
    if kind == "plain":
        return TurncoatEnv("6m", traitors=1, seed=2)
    if kind == "traitor-cuda2":
        return TraitorEnv("6m", traitors=2, seed=2, method="cuda2", **blobs)
    return TraitorEnv("6m", traitors=2, seed=2, dict_obs=False, dead_agents="keep")


@pytest.mark.parametrize("kind", ["plain", "traitor-cuda2", "traitor-flat-keep"])
def test_a_pickled_env_continues_the_episode_identically(kind, blobs_6m):
    env = make(kind, blobs_6m)
    rng = np.random.default_rng(7)
    obs, infos = env.reset(seed=21)
    for _ in range(6):
        obs, _, _, _, infos = env.step(random_actions(env, infos, rng))
    assert env.agents and env.outcome == "running"
    twin = pickle.loads(pickle.dumps(env))
    assert type(twin) is type(env) and twin.possible_agents == env.possible_agents
    assert fingerprint(twin) == fingerprint(env)
    steps = 0
    while env.agents:
        actions = random_actions(env, infos, rng)
        result = env.step(actions)
        assert comparable(twin.step(actions)) == comparable(result)
        assert twin.hash() == env.hash()
        infos = result[4]
        steps += 1
    assert steps > 3 and twin.agents == [] and twin.outcome == env.outcome
    # The seed of the next unseeded reset travels too.
    env.reset()
    twin.reset()
    assert twin.hash() == env.hash()


def test_a_pickled_env_keeps_a_replaced_predictor(blobs_6m):
    env = TraitorEnv("6m", traitors=2, seed=0, method="rnd", **blobs_6m)
    env.reset(seed=4)
    env.replace_predictor(blobs_6m["rnd_target"])  # current Phi is then 0
    twin = pickle.loads(pickle.dumps(env))
    assert twin.potential() == env.potential() and env.potential()[1] == 0.0


def test_deepcopy_is_independent_and_a_closed_env_does_not_pickle():
    env = TurncoatEnv("6m", seed=1)
    obs, infos = env.reset(seed=3)
    before = fingerprint(env)
    twin = copy.deepcopy(env)
    twin.step(random_actions(twin, infos, np.random.default_rng(0)))
    assert fingerprint(env) == before and twin.hash() != env.hash()
    env.close()
    with pytest.raises(TypeError, match="closed"):
        pickle.dumps(env)


def play_until_a_death(env, rng):
    """Steps random actions until a unit dies with the episode still running; the infos."""
    obs, infos = env.reset(seed=11)
    while True:
        obs, _, terminations, _, infos = env.step(random_actions(env, infos, rng))
        assert env.outcome == "running", "the episode ended before any death"
        if not all(m[1] for m in env.action_masks()):
            return infos


def test_actions_for_agents_not_present_are_ignored():
    env = TurncoatEnv("6m", seed=1)
    rng = np.random.default_rng(0)
    infos = play_until_a_death(env, rng)
    dead = [a for a in env.possible_agents if a not in env.agents]
    assert dead
    twin = copy.deepcopy(env)
    actions = random_actions(env, infos, rng)
    # Out-of-range, masked-out and non-integer actions alike: ignored, as PettingZoo's envs do.
    junk = {agent: value for agent, value in zip(dead, [99, 5, "attack", None, -1, 7.5])}
    assert comparable(env.step({**actions, **junk})) == comparable(twin.step(actions))
    assert env.hash() == twin.hash()


def test_step_after_the_episode_returns_empty_dicts():
    env = TraitorEnv("6m", traitors=2, seed=1)
    rng = np.random.default_rng(0)
    obs, infos = env.reset(seed=5)
    while env.agents:
        obs, _, _, _, infos = env.step(random_actions(env, infos, rng))
    before = fingerprint(env)
    assert env.step({}) == ({}, {}, {}, {}, {})
    assert env.step({a: 3 for a in env.possible_agents}) == ({}, {}, {}, {}, {})
    assert fingerprint(env) == before


def test_keep_mode_holds_dead_agents_until_the_end():
    keep = TurncoatEnv("6m", seed=1, dead_agents="keep")
    remove = TurncoatEnv("6m", seed=1)
    rng = np.random.default_rng(0)
    obs_k, infos_k = keep.reset(seed=11)
    obs_r, infos_r = remove.reset(seed=11)
    dead_before, deaths_seen = set(), 0
    while keep.agents:
        assert keep.agents == keep.possible_agents  # nobody leaves mid-episode
        actions = random_actions(remove, infos_r, rng)
        full = {a: actions.get(a, 0) for a in keep.possible_agents}  # the dead send no-op
        obs_k, rew_k, term_k, trunc_k, infos_k = keep.step(full)
        obs_r, rew_r, term_r, trunc_r, infos_r = remove.step(actions)
        assert keep.hash() == remove.hash()  # the same battle underneath
        over = keep.outcome != "running"
        for agent in keep.possible_agents:
            if agent in dead_before:
                # Dead before this step: zero observation, no-op only, reward 0.
                assert not np.any(obs_k[agent]["observation"])
                assert np.array_equal(obs_k[agent]["action_mask"], NO_OP_ONLY)
                assert np.array_equal(infos_k[agent]["action_mask"], NO_OP_ONLY)
                assert rew_k[agent] == 0.0
                assert term_k[agent] == over and not trunc_k[agent]
            else:
                # Alive at the step's start: the same as the remove-mode env reports.
                assert rew_k[agent] == rew_r[agent]
                died = term_r[agent] and not over
                assert term_k[agent] == (term_r[agent] if over else False)
                assert trunc_k[agent] == trunc_r[agent]
                if died:
                    dead_before.add(agent)
                    deaths_seen += 1
    assert deaths_seen >= 1 and remove.agents == [] and keep.outcome == remove.outcome
    assert all(term_k[a] or trunc_k[a] for a in keep.possible_agents)


def test_keep_mode_still_refuses_a_dead_agents_real_action():
    env = TurncoatEnv("6m", seed=1, dead_agents="keep")
    rng = np.random.default_rng(0)
    infos = play_until_a_death(env, rng)
    dead = next(a for a in env.possible_agents if not infos[a]["action_mask"][1])
    actions = {a: int(np.flatnonzero(infos[a]["action_mask"])[-1]) for a in env.agents}
    actions[dead] = 1
    before = fingerprint(env)
    index = env.possible_agents.index(dead)
    with pytest.raises(InvalidActionError, match=f"agent {index}: action 1"):
        env.step(actions)
    assert fingerprint(env) == before


def test_bad_options_and_actions_are_named():
    with pytest.raises(ValueError, match="dead_agents"):
        TurncoatEnv("6m", dead_agents="smac")
    with pytest.raises(TypeError, match="dict_obs"):
        TraitorEnv("6m", dict_obs="yes")
    env = TraitorEnv("6m", traitors=2, seed=0)
    env.reset(seed=2)
    before = fingerprint(env)
    with pytest.raises(InvalidActionError, match="traitor_1: action 1.5 is not an integer"):
        env.step({"traitor_0": 1, "traitor_1": 1.5})
    assert fingerprint(env) == before
    env.step({"traitor_0": np.int64(1), "traitor_1": np.uint8(1)})  # numpy integers are fine
    assert env.last_step["steps"] == 1


def hashes_after(env, plan):
    """Steps ``plan`` (a list of action dicts); the hash after each step."""
    return [env.step(actions) and env.hash() for actions in plan]


def test_a_pickled_env_continues_in_another_process(blobs_6m):
    import multiprocessing

    env = TraitorEnv("6m", traitors=2, seed=0, method="cuda2", dead_agents="keep", **blobs_6m)
    rng = np.random.default_rng(1)
    obs, infos = env.reset(seed=9)
    for _ in range(3):
        obs, _, _, _, infos = env.step(random_actions(env, infos, rng))
    twin = copy.deepcopy(env)
    plan = []
    while twin.agents and len(plan) < 10:
        actions = random_actions(twin, infos, rng)
        infos = twin.step(actions)[4]
        plan.append(actions)
    # A fresh interpreter (spawn): the library is loaded anew, nothing is shared but bytes.
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        remote = pool.apply(hashes_after, (env, plan))
    assert len(plan) == 10 and remote == hashes_after(env, plan)


def test_seeds_must_be_integers():
    with pytest.raises(TypeError, match="seed must be an integer"):
        TurncoatEnv("6m", seed=1.5)
    env = TurncoatEnv("6m", seed=np.uint64(3))
    before = fingerprint(env)
    with pytest.raises(TypeError, match="seed must be an integer"):
        env.reset(seed="7")
    with pytest.raises(ValueError, match="seed must be in"):
        env.reset(seed=-1)
    assert fingerprint(env) == before
