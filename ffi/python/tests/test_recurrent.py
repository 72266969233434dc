"""Recurrent (GRU) victims through the unchanged constructor: a weight blob of format 2,
written here byte by byte from the table in ``kernel/src/nn/blob.rs``, plays, and the
snapshot (which carries the victims' hidden states) restores mid-episode."""

from pathlib import Path

import numpy as np
import pytest

from turncoat import MalformedBlobError, MalformedSnapshotError, TraitorEnv, _native

from conftest import rnd_blobs, sample_masked

HEADER = Path(__file__).resolve().parents[2] / "include" / "turncoat.h"


def varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def gru_blob(inputs: int, hidden: int, outputs: int, params: np.ndarray) -> bytes:
    """Magic, version 2, kind 1 (GRU), the three widths, the parameter count, then the
    parameters (PyTorch's state-dict order) as little-endian f32."""
    head = b"TCMLP\0\0\0" + varint(2) + varint(1)
    head += varint(inputs) + varint(hidden) + varint(outputs) + varint(len(params))
    return head + params.astype("<f4").tobytes()


def gru_victims_6m(seed: int = 5) -> bytes:
    """6m victims: obs 60 + id 6 -> fc1 64 -> GRU 64 -> 12, fc2 biases favouring attack."""
    i, h, o = 66, 64, 12
    count = (h * i + h) + 2 * (3 * h * h + 3 * h) + (o * h + o)
    params = np.random.RandomState(seed).uniform(-0.3, 0.3, size=count).astype(np.float32)
    params[-o + 4] = 5.0
    params[-o + 6 :] = 10.0
    return gru_blob(i, h, o, params)


def test_the_snapshot_bound_is_the_headers():
    assert f"#define TURNCOAT_SNAPSHOT_MAX_BYTES {_native.SNAPSHOT_MAX_BYTES}\n" in HEADER.read_text()


def test_gru_victims_play_and_restore_mid_episode():
    target, predictor = rnd_blobs(6)
    blobs = {"victim_policy": gru_victims_6m(), "rnd_target": target, "rnd_predictor": predictor}
    env = TraitorEnv("6m", traitors=2, seed=3, method="cuda2", **blobs)
    rng = np.random.default_rng(4)
    obs, infos = env.reset(seed=3)
    for _ in range(5):
        actions = {a: sample_masked(rng, infos[a]["action_mask"]) for a in env.agents}
        obs, _, _, _, infos = env.step(actions)
    snapshot = env.snapshot()
    # 6 victims x 64 hidden floats of 4 bytes are in it.
    assert 6 * 64 * 4 < len(snapshot) <= _native.SNAPSHOT_MAX_BYTES
    trace = []
    for _ in range(8):
        if not env.agents:
            break
        actions = {a: sample_masked(rng, infos[a]["action_mask"]) for a in env.agents}
        obs, _, _, _, infos = env.step(actions)
        trace.append((actions, env.hash()))
    assert len(trace) == 8
    other = TraitorEnv("6m", traitors=2, seed=99, method="cuda2", **blobs)
    other.restore(snapshot)
    for actions, expected in trace:
        other.step(actions)
        assert other.hash() == expected
    # The snapshot of scripted victims has no hidden states for these victims.
    scripted = TraitorEnv(
        "6m", traitors=2, seed=3, method="cuda2", rnd_target=target, rnd_predictor=predictor
    )
    before = other.hash()
    with pytest.raises(MalformedSnapshotError, match="hidden states of width 0"):
        other.restore(scripted.snapshot())
    assert other.hash() == before


def test_a_gru_blob_with_a_wrong_parameter_count_is_refused():
    blob = gru_victims_6m()
    # Claim one parameter fewer in the count varint (30,028 needs three bytes, after a
    # 13-byte header) and drop one.
    assert blob[13:16] == varint(30_028)
    short = blob[:13] + varint(30_028 - 1) + blob[16:-4]
    with pytest.raises(MalformedBlobError, match="GRU 66 -> 64 -> 12 needs 30028 parameters"):
        TraitorEnv("6m", traitors=2, victim_policy=short)
