"""What both the single and the vectorised environments build their C scenarios from: the
scenario descriptor, the seed check and the bounds of the kernel's features."""

from __future__ import annotations

import operator
from ctypes import byref

import numpy as np

from . import _native
from ._native import check, lib

# Bounds of the kernel's features: observations lie in [-1, 1]; the state's cooldown
# feature reaches 16 / 15 (SC2's cooldown with its largest jitter over SMAC's normaliser).
OBS_LOW, OBS_HIGH = np.float32(-1.0), np.float32(1.0)
STATE_HIGH = np.float32(16.0) / np.float32(15.0)


def scenario(map, victims, traitors, enemies, seed, method, beta, gamma, victim_behaviour):
    desc = _native.Scenario()
    check(lib().turncoat_scenario_default(byref(desc)))
    if map is not None:
        desc.map = map.encode("utf-8")
        desc.victims = victims or 0
        desc.enemies = enemies or 0
    else:
        if victims is None or enemies is None:
            raise ValueError("give a map name or both victims and enemies")
        desc.victims, desc.enemies = victims, enemies
    desc.traitors = traitors
    desc.seed = checked_seed(seed)
    methods = _native.methods()
    if method not in methods:
        raise ValueError(f"method must be one of {sorted(methods)}, got {method!r}")
    desc.method = methods[method]
    desc.beta, desc.gamma = beta, gamma
    if victim_behaviour not in _native.BEHAVIOURS:
        raise ValueError(
            f"victim_behaviour must be one of stop, random, focus-fire, got {victim_behaviour!r}"
        )
    desc.victim_behaviour = _native.BEHAVIOURS[victim_behaviour]
    return desc


def checked_seed(seed) -> int:
    try:
        seed = operator.index(seed)
    except TypeError:
        raise TypeError(f"seed must be an integer, got {seed!r}") from None
    if not 0 <= seed < 2**64:
        raise ValueError(f"seed must be in [0, 2**64), got {seed}")
    return seed
