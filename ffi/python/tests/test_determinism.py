"""Seeds go through to the kernel: same seed and actions, same episode, bit for bit."""

import numpy as np
import pytest

from turncoat import TraitorEnv, TurncoatEnv

from conftest import sample_masked


def run_episode(env, seed, action_seed):
    """Every observation, state, reward and hash of one episode with seeded random actions."""
    rng = np.random.default_rng(action_seed)
    obs, infos = env.reset(seed=seed)
    trace = []
    while env.agents:
        actions = {a: sample_masked(rng, infos[a]["action_mask"]) for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)
        trace.append(
            (
                {a: o["observation"].tobytes() for a, o in obs.items()},
                env.state().tobytes(),
                rewards,
                terminations,
                truncations,
                env.hash(),
            )
        )
    return trace


def make(kind, blobs):
    if kind == "traitor":
        return TraitorEnv("6m", traitors=2, seed=0, method="cuda2", **blobs)
    return TurncoatEnv("6m", traitors=1, seed=0)


@pytest.mark.parametrize("kind", ["traitor", "plain"])
def test_two_envs_same_seed_same_episode(kind, blobs_6m):
    a, b = make(kind, blobs_6m), make(kind, blobs_6m)
    trace_a = run_episode(a, seed=123, action_seed=9)
    trace_b = run_episode(b, seed=123, action_seed=9)
    assert len(trace_a) > 5
    assert trace_a == trace_b
    # Another seed gives another episode; the same env replays its first one.
    assert run_episode(b, seed=124, action_seed=9) != trace_a
    assert run_episode(b, seed=123, action_seed=9) == trace_a


def test_reset_without_seed_continues_deterministically():
    a = TraitorEnv("6m", traitors=2, seed=40)
    b = TraitorEnv("6m", traitors=2, seed=40)
    hashes_a = [a.reset() and a.hash() for _ in range(3)]
    hashes_b = [b.reset() and b.hash() for _ in range(3)]
    assert hashes_a == hashes_b
    assert len(set(hashes_a)) == 3
    # reset() continues from the last explicit seed.
    a.reset(seed=7)
    after = a.reset() and a.hash()
    b.reset(seed=8)
    assert after == b.hash()


def test_snapshot_restore_replays(blobs_6m):
    env = TraitorEnv("6m", traitors=2, seed=0, method="cuda2", **blobs_6m)
    rng = np.random.default_rng(3)
    obs, infos = env.reset(seed=5)
    for _ in range(4):
        obs, _, _, _, infos = env.step({a: sample_masked(rng, infos[a]["action_mask"]) for a in env.agents})
    snapshot, agents, at = env.snapshot(), list(env.agents), env.hash()
    plan, hashes = [], []
    for _ in range(6):
        if not env.agents:
            break
        actions = {a: sample_masked(rng, infos[a]["action_mask"]) for a in env.agents}
        obs, _, _, _, infos = env.step(actions)
        plan.append(actions)
        hashes.append(env.hash())
    env.restore(snapshot)
    assert env.hash() == at and env.agents == agents
    assert [env.step(actions) and env.hash() for actions in plan] == hashes
