"""Every non-OK status is an exception, and a refused step changes nothing."""

import re
from pathlib import Path

import numpy as np
import pytest

import turncoat
from turncoat import (
    BlobMismatchError,
    InvalidActionError,
    InvalidScenarioError,
    MalformedBlobError,
    MalformedSnapshotError,
    MissingRndError,
    TraitorEnv,
    TurncoatEnv,
    TurncoatError,
)

from conftest import sample_masked

HEADER = Path(__file__).resolve().parents[2] / "include" / "turncoat.h"


def fingerprint(env):
    obs = env._observations().tobytes()
    return env.hash(), env.snapshot(), obs, env.state().tobytes(), list(env.agents), env.last_step


def test_invalid_action_raises_and_changes_nothing(blobs_6m):
    env = TraitorEnv("6m", traitors=2, seed=0, method="cuda2", **blobs_6m)
    obs, infos = env.reset(seed=2)
    before = fingerprint(env)
    mask = infos["traitor_1"]["action_mask"]
    forbidden = int(np.flatnonzero(mask == 0)[-1])  # an attack on an enemy out of range
    with pytest.raises(InvalidActionError, match="agent 1: action") as caught:
        env.step({"traitor_0": 1, "traitor_1": forbidden})
    assert caught.value.status == 4 and caught.value.status_name == "TURNCOAT_STATUS_INVALID_ACTION"
    assert isinstance(caught.value, ValueError) and isinstance(caught.value, TurncoatError)
    with pytest.raises(InvalidActionError):
        env.step({"traitor_0": 0, "traitor_1": 1})  # no-op while alive
    with pytest.raises(InvalidActionError, match="outside"):
        env.step({"traitor_0": 1, "traitor_1": 12})
    with pytest.raises(InvalidActionError):
        env.step({"traitor_0": -1, "traitor_1": 1})
    with pytest.raises(ValueError, match="no action"):
        env.step({"traitor_0": 1})
    with pytest.raises(KeyError):
        env.step({"traitor_0": 1, "traitor_1": 1, "traitor_9": 1})
    assert fingerprint(env) == before
    # The env still steps normally afterwards.
    env.step({"traitor_0": 1, "traitor_1": 1})
    assert env.last_step["steps"] == 1


def test_construction_errors(blobs_6m):
    with pytest.raises(InvalidScenarioError, match="at least one traitor"):
        TraitorEnv("6m", traitors=0)
    with pytest.raises(InvalidScenarioError):
        TraitorEnv("6m", traitors=4)
    with pytest.raises(InvalidScenarioError, match="unknown map"):
        TurncoatEnv("3s5z")
    with pytest.raises(InvalidScenarioError):
        TraitorEnv("6m", beta=-1.0)
    with pytest.raises(MissingRndError):
        TraitorEnv("6m", method="cuda2")
    with pytest.raises(MalformedBlobError):
        TraitorEnv("6m", victim_policy=b"definitely not a blob")
    with pytest.raises(BlobMismatchError):
        TraitorEnv("8m", victim_policy=blobs_6m["victim_policy"])
    with pytest.raises(turncoat.InvalidArgumentError):
        TraitorEnv("6m", method="cuda2", rnd_target=blobs_6m["rnd_target"])
    with pytest.raises(ValueError):
        TraitorEnv("6m", method="CuDA2")


def test_bad_snapshot_and_predictor_change_nothing(blobs_6m):
    env = TraitorEnv("6m", traitors=2, seed=0, method="cuda2", **blobs_6m)
    env.reset(seed=1)
    before = fingerprint(env), env.potential()
    with pytest.raises(MalformedSnapshotError):
        env.restore(b"\x00" * 30)
    with pytest.raises(MalformedSnapshotError):
        env.restore(TraitorEnv("6m", traitors=1).snapshot())
    with pytest.raises(MalformedBlobError):
        env.replace_predictor(b"junk")
    with pytest.raises(BlobMismatchError):
        env.replace_predictor(blobs_6m["victim_policy"])
    assert (fingerprint(env), env.potential()) == before
    env.replace_predictor(blobs_6m["rnd_target"])
    assert env.potential() == (before[1][0], 0.0)


def test_status_numbers_match_the_header():
    header = HEADER.read_text()
    numbers = {int(n): f"TURNCOAT_STATUS_{name}" for name, n in re.findall(r"TURNCOAT_STATUS_(\w+) = (\d+),", header)}
    assert numbers == turncoat.STATUS_NAMES
    for number, cls in turncoat.ERRORS_BY_STATUS.items():
        assert cls.status == number and cls.status_name == numbers[number]
    assert set(turncoat.ERRORS_BY_STATUS) == set(numbers) - {0}
    lib = turncoat._native.lib()
    for number, name in numbers.items():
        assert lib.turncoat_status_name(number).decode() == name


def test_method_numbers_match_the_header():
    header = HEADER.read_text()
    numbers = {name.lower(): int(n) for name, n in re.findall(r"TURNCOAT_METHOD_(\w+) = (\d+),", header)}
    assert numbers == {"minus_r": 0, "rnd": 1, "cuda2": 2}
    assert turncoat._native.methods() == numbers
    with pytest.raises(ValueError, match="method must be one of"):
        turncoat.TraitorEnv("6m", traitors=2, method="CuDA2")
