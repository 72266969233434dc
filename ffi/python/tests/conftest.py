"""Shared fixtures: fixed weight blobs encoded by the library itself."""

import numpy as np
import pytest

import turncoat

RND_HIDDEN, RND_EMBEDDING = 128, 64


def mlp(layers, rng, scale):
    n = sum(i * o + o for i, o in layers)
    return rng.uniform(-scale, scale, size=n).astype(np.float32)


def victim_blob(victims: int, enemies: int) -> bytes:
    """An EPyMARL-shaped victim network (obs + id -> 64 -> 64 -> actions) whose output
    biases favour attacking, then moving east, so that the battles end."""
    obs = 4 + 5 * enemies + 5 * (victims - 1) + 1
    n_actions = 6 + enemies
    layers = [(obs + victims, 64), (64, 64), (64, n_actions)]
    params = mlp(layers, np.random.RandomState(1), 0.3)
    biases = params[-n_actions:]
    biases[4] = 5.0
    biases[6:] = 10.0
    return turncoat.encode_mlp_blob(layers, params)


def rnd_blobs(victims: int) -> tuple[bytes, bytes]:
    layers = [(2 * victims, RND_HIDDEN), (RND_HIDDEN, RND_HIDDEN), (RND_HIDDEN, RND_EMBEDDING)]
    target = turncoat.encode_mlp_blob(layers, mlp(layers, np.random.RandomState(2), 0.2))
    predictor = turncoat.encode_mlp_blob(layers, mlp(layers, np.random.RandomState(3), 0.2))
    return target, predictor


@pytest.fixture(scope="session")
def blobs_6m():
    target, predictor = rnd_blobs(6)
    return {"victim_policy": victim_blob(6, 6), "rnd_target": target, "rnd_predictor": predictor}


def sample_masked(rng: np.random.Generator, mask) -> int:
    return int(rng.choice(np.flatnonzero(mask)))
