"""Frozen traitors from Python: ``TraitorEnv(traitor_blob=...)`` attaches a trained traitor
network, and ``traitor_actions()`` gives its greedy choices (the kernel's frozen policy, the
code that plays the victims), checked here against a numpy forward pass."""

import numpy as np
import pytest

from turncoat import BlobMismatchError, InvalidArgumentError, TraitorEnv, encode_mlp_blob


def traitor_mlp(inputs: int, n_actions: int, seed: int):
    """A ReLU MLP ``inputs -> 16 -> n_actions`` with random weights: its blob and weights."""
    rng = np.random.default_rng(seed)
    w1 = rng.uniform(-0.5, 0.5, (16, inputs)).astype(np.float32)
    b1 = rng.uniform(-0.5, 0.5, 16).astype(np.float32)
    w2 = rng.uniform(-0.5, 0.5, (n_actions, 16)).astype(np.float32)
    b2 = rng.uniform(-0.5, 0.5, n_actions).astype(np.float32)
    params = np.concatenate([w1.ravel(), b1, w2.ravel(), b2])
    blob = encode_mlp_blob([(inputs, 16), (16, n_actions)], params)
    return blob, (w1, b1, w2, b2)


def shapes(traitors: int = 2) -> tuple[int, int]:
    probe = TraitorEnv("6m", traitors)
    obs_size = probe.observation_space("traitor_0")["observation"].shape[0]
    n_actions = probe.action_space("traitor_0").n
    probe.close()
    return obs_size, n_actions


def test_frozen_traitors_play_their_networks_greedy_choice():
    obs_size, n_actions = shapes()
    blob, (w1, b1, w2, b2) = traitor_mlp(obs_size + 2, n_actions, 3)
    env = TraitorEnv("6m", 2, seed=1, traitor_blob=blob)
    compared, steps = 0, 0
    for seed in (4, 5):
        obs, _ = env.reset(seed=seed)
        while env.agents:
            actions = env.traitor_actions()
            assert env.traitor_actions() == actions, "asking twice changes nothing"
            assert set(actions) == set(env.agents)
            for agent, action in actions.items():
                k = env.possible_agents.index(agent)
                x = np.concatenate([obs[agent]["observation"], np.eye(2, dtype=np.float32)[k]])
                q = w2 @ np.maximum(w1 @ x + b1, 0.0) + b2
                mask = obs[agent]["action_mask"].astype(bool)
                assert mask[action], f"{agent} chose a masked action"
                ranked = np.sort(q[mask])
                # float32 sums in another order: compare only clear choices.
                if len(ranked) == 1 or ranked[-1] - ranked[-2] > 1e-4:
                    assert action == int(np.flatnonzero(mask)[np.argmax(q[mask])])
                    compared += 1
            obs, *_ = env.step(actions)
            steps += 1
    env.close()
    assert compared > 20, f"{compared} clear choices in {steps} steps"


def test_frozen_traitors_are_checked_and_required():
    obs_size, n_actions = shapes()
    victim_shaped, _ = traitor_mlp(obs_size, n_actions, 1)  # no traitor one-hot
    with pytest.raises(BlobMismatchError, match="traitor policy maps"):
        TraitorEnv("6m", 2, traitor_blob=victim_shaped)
    env = TraitorEnv("6m", 2)
    with pytest.raises(InvalidArgumentError, match="no frozen traitors"):
        env.traitor_actions()
    env.close()
