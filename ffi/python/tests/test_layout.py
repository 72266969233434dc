"""The ctypes mirrors of the C structs have the sizes the Rust side pins
(tests/tests/ffi_abi/stability.rs, struct_sizes_are_pinned)."""

import ctypes

from turncoat import _native


def test_struct_sizes_match_the_library():
    assert ctypes.sizeof(_native.Scenario) == 48
    assert _native.Scenario.seed.offset == 24
    assert _native.Scenario.victim_behaviour.offset == 40
    assert ctypes.sizeof(_native.Sizes) == 8 * ctypes.sizeof(ctypes.c_size_t)
    assert ctypes.sizeof(_native.TraitorStepResult) == 52
    assert ctypes.sizeof(_native.EnvStepResult) == 40
    assert ctypes.sizeof(_native.LayerShape) == 4


def test_default_scenario_round_trips():
    desc = _native.Scenario()
    _native.check(_native.lib().turncoat_scenario_default(ctypes.byref(desc)))
    assert (desc.victims, desc.traitors, desc.enemies, desc.seed) == (6, 2, 6, 0)
    assert abs(desc.beta - 10.0) < 1e-6 and abs(desc.gamma - 0.99) < 1e-6
    assert desc.map is None and desc.method == 0 and desc.victim_behaviour == 2
