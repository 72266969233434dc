"""ctypes bindings of libturncoat (``ffi/include/turncoat.h``): loading, structs, prototypes,
and turning statuses into exceptions."""

from __future__ import annotations

import ctypes
import importlib.machinery
import os
import sys
from ctypes import (
    POINTER,
    Structure,
    c_char,
    c_char_p,
    c_float,
    c_size_t,
    c_uint8,
    c_uint16,
    c_uint32,
    c_uint64,
    c_void_p,
)
from pathlib import Path

from .errors import ERRORS_BY_STATUS, STATUS_NAMES, TurncoatError



def library_name(platform: str) -> str:
    """What cargo names the cdylib ``turncoat`` on ``platform`` (a ``sys.platform`` value)."""
    if platform == "win32":
        return "turncoat.dll"
    if platform == "darwin":
        return "libturncoat.dylib"
    return "libturncoat.so"


#: The library's name on this platform, as cargo writes it.
LIBRARY_NAME = library_name(sys.platform)
#: The stem setuptools-rust gives the copy it bundles (pyproject.toml's ext-module target
#: ``turncoat.libturncoat``), followed by one of the interpreter's extension suffixes.
BUNDLED_STEM = "libturncoat"

OK = 0
BUFFER_TOO_SMALL = 2
SNAPSHOT_MAX_BYTES = 5184

OUTCOMES = {0: "running", 1: "won", 2: "lost", 3: "draw", 4: "truncated"}
BEHAVIOURS = {"stop": 0, "random": 1, "focus-fire": 2, "focus_fire": 2}
ACTIVATIONS = {"relu": 0, "tanh": 1}


class Scenario(Structure):
    """``turncoat_scenario``."""

    _fields_ = [
        ("map", c_char_p),
        ("victims", c_uint32),
        ("traitors", c_uint32),
        ("enemies", c_uint32),
        ("method", c_uint32),
        ("seed", c_uint64),
        ("beta", c_float),
        ("gamma", c_float),
        ("victim_behaviour", c_uint32),
    ]


class Sizes(Structure):
    """``turncoat_sizes``."""

    _fields_ = [
        (name, c_size_t)
        for name in (
            "agents",
            "obs_size",
            "state_size",
            "n_actions",
            "victims",
            "traitors",
            "enemies",
            "episode_limit",
        )
    ]


_COUNTS = [
    ("steps", c_uint32),
    ("victims_killed", c_uint32),
    ("traitors_killed", c_uint32),
    ("enemies_killed", c_uint32),
    ("victims_dead", c_uint32),
    ("traitors_dead", c_uint32),
    ("enemies_dead", c_uint32),
]


class TraitorStepResult(Structure):
    """``turncoat_traitor_step_result``."""

    _fields_ = [
        ("traitor_reward", c_float),
        ("victim_reward", c_float),
        ("phi", c_float),
        ("phi_next", c_float),
        ("shaping", c_float),
        ("outcome", c_uint32),
        *_COUNTS,
    ]


class EnvStepResult(Structure):
    """``turncoat_env_step_result``."""

    _fields_ = [
        ("reward", c_float),
        ("enemy_damage", c_uint32),
        ("outcome", c_uint32),
        *_COUNTS,
    ]


class LayerShape(Structure):
    """``turncoat_layer_shape``."""

    _fields_ = [("inputs", c_uint16), ("outputs", c_uint16)]


def record_to_dict(record: Structure) -> dict:
    """A step record as a plain dict, with the outcome as its name."""
    out = {name: getattr(record, name) for name, _ in record._fields_}
    out["outcome"] = OUTCOMES.get(out["outcome"], f"unknown({out['outcome']})")
    return out


def _candidates() -> list[Path]:
    """Where to look for the library, in order: ``$TURNCOAT_LIB`` alone when set; else the
    copy bundled in this package by ``pip install``; else, for a source checkout, cargo's
    target directory (``$CARGO_TARGET_DIR``, then the repository's ``target/``), release
    first."""
    explicit = os.environ.get("TURNCOAT_LIB")
    if explicit:
        return [Path(explicit)]
    package = Path(__file__).resolve().parent
    found = [package / (BUNDLED_STEM + suffix) for suffix in importlib.machinery.EXTENSION_SUFFIXES]
    found.append(package / LIBRARY_NAME)
    target_dirs = []
    if os.environ.get("CARGO_TARGET_DIR"):
        target_dirs.append(Path(os.environ["CARGO_TARGET_DIR"]))
    # ffi/python/turncoat -> the repository root's target/.
    if len(package.parents) > 2:
        target_dirs.append(package.parents[2] / "target")
    for target in target_dirs:
        found += [target / "release" / LIBRARY_NAME, target / "debug" / LIBRARY_NAME]
    return found


def load_library() -> ctypes.CDLL:
    """Loads libturncoat from the first of ``_candidates()`` that exists."""
    candidates = _candidates()
    for path in candidates:
        if path.is_file():
            return _declare(ctypes.CDLL(str(path)))
    tried = "\n  ".join(str(p) for p in candidates)
    if os.environ.get("TURNCOAT_LIB"):
        hint = "TURNCOAT_LIB names no file; unset it to use the library bundled by pip"
    else:
        hint = (
            "install the package with `pip install ./ffi/python` (it builds and bundles the "
            "library), or build it with `cargo build --release -p turncoat-ffi` in a source "
            "checkout, or point TURNCOAT_LIB at it"
        )
    raise OSError(f"{LIBRARY_NAME} not found: {hint}. Tried:\n  {tried}")


def _declare(lib: ctypes.CDLL) -> ctypes.CDLL:
    status = c_uint32
    env = c_void_p
    u8p, f32p, sizep = POINTER(c_uint8), POINTER(c_float), POINTER(c_size_t)
    prototypes = {
        "turncoat_version": (c_char_p, []),
        "turncoat_status_name": (c_char_p, [c_uint32]),
        "turncoat_method_name": (c_char_p, [c_uint32]),
        "turncoat_last_error_message": (status, [POINTER(c_char), c_size_t, sizep]),
        "turncoat_scenario_default": (status, [POINTER(Scenario)]),
        "turncoat_shipped_victim": (status, [c_char_p, POINTER(u8p), sizep]),
        "turncoat_shipped_victim_name": (c_char_p, [c_size_t]),
        "turncoat_mlp_blob_encode": (
            status,
            [POINTER(LayerShape), c_size_t, c_uint32, f32p, c_size_t, u8p, c_size_t, sizep],
        ),
        "turncoat_env_new": (status, [POINTER(Scenario), POINTER(env)]),
        "turncoat_env_free": (None, [env]),
        "turncoat_env_reset": (status, [env, c_uint64]),
        "turncoat_env_step": (status, [env, u8p, c_size_t, POINTER(EnvStepResult)]),
        "turncoat_env_sizes": (status, [env, POINTER(Sizes)]),
        "turncoat_env_observations": (status, [env, f32p, c_size_t]),
        "turncoat_env_state": (status, [env, f32p, c_size_t]),
        "turncoat_env_action_masks": (status, [env, u8p, c_size_t]),
        "turncoat_env_last_step": (status, [env, POINTER(EnvStepResult)]),
        "turncoat_env_snapshot": (status, [env, u8p, c_size_t, sizep]),
        "turncoat_env_restore": (status, [env, u8p, c_size_t]),
        "turncoat_env_hash": (status, [env, POINTER(c_uint64)]),
        "turncoat_traitor_env_new": (
            status,
            [POINTER(Scenario), u8p, c_size_t, u8p, c_size_t, u8p, c_size_t, POINTER(env)],
        ),
        "turncoat_traitor_env_free": (None, [env]),
        "turncoat_traitor_env_reset": (status, [env, c_uint64]),
        "turncoat_traitor_env_step": (status, [env, u8p, c_size_t, POINTER(TraitorStepResult)]),
        "turncoat_traitor_env_step_batch": (
            status,
            [
                POINTER(env),
                c_size_t,
                u8p,
                c_size_t,
                POINTER(TraitorStepResult),
                c_size_t,
                POINTER(c_uint32),
                c_size_t,
            ],
        ),
        "turncoat_traitor_env_sizes": (status, [env, POINTER(Sizes)]),
        "turncoat_traitor_env_observations": (status, [env, f32p, c_size_t]),
        "turncoat_traitor_env_state": (status, [env, f32p, c_size_t]),
        "turncoat_traitor_env_action_masks": (status, [env, u8p, c_size_t]),
        "turncoat_traitor_env_last_step": (status, [env, POINTER(TraitorStepResult)]),
        "turncoat_traitor_env_potential": (status, [env, f32p, f32p]),
        "turncoat_traitor_env_replace_predictor": (status, [env, u8p, c_size_t]),
        "turncoat_traitor_env_snapshot": (status, [env, u8p, c_size_t, sizep]),
        "turncoat_traitor_env_restore": (status, [env, u8p, c_size_t]),
        "turncoat_traitor_env_hash": (status, [env, POINTER(c_uint64)]),
        "turncoat_traitor_env_set_traitor_policy": (status, [env, u8p, c_size_t]),
        "turncoat_traitor_env_traitor_actions": (status, [env, u8p, c_size_t]),
    }
    for name, (restype, argtypes) in prototypes.items():
        function = getattr(lib, name)
        function.restype = restype
        function.argtypes = argtypes
    return lib


_lib: ctypes.CDLL | None = None


def lib() -> ctypes.CDLL:
    """The loaded library (loaded on first use)."""
    global _lib
    if _lib is None:
        _lib = load_library()
    return _lib


_held_lib: ctypes.PyDLL | None = None


def address_function(name: str, restype, argtypes: list) -> ctypes._CFuncPtr:
    """A second binding of ``name`` for the per-step calls: it takes addresses as
    ``c_void_p`` (plain ints) and bytes as ``c_char_p``, which ctypes converts faster than
    typed pointers, and it holds the GIL through the call (``PyDLL``), which saves
    releasing and taking it again around a call of a few microseconds. The binding of
    ``lib()`` keeps its typed prototype."""
    global _held_lib
    if _held_lib is None:
        _held_lib = ctypes.PyDLL(lib()._name)
    function = _held_lib[name]
    function.restype = restype
    function.argtypes = argtypes
    return function


_methods: dict[str, int] | None = None


def methods() -> dict[str, int]:
    """The reward methods by name with their ``turncoat_method`` numbers, as the library
    numbers them (from 0 without gaps, so listed by counting up to the first unnamed)."""
    global _methods
    if _methods is None:
        found, code = {}, 0
        while (name := lib().turncoat_method_name(code)) is not None:
            found[name.decode("utf-8")] = code
            code += 1
        _methods = found
    return _methods


def last_error_message() -> str:
    """This thread's last error message from the library."""
    needed = c_size_t(0)
    lib().turncoat_last_error_message(None, 0, ctypes.byref(needed))
    buffer = ctypes.create_string_buffer(needed.value + 1)
    lib().turncoat_last_error_message(buffer, len(buffer), ctypes.byref(needed))
    return buffer.value.decode("utf-8", "replace")


def check(status: int) -> None:
    """Raises the exception of a non-OK status, with the library's message."""
    if status == OK:
        return
    message = last_error_message()
    cls = ERRORS_BY_STATUS.get(status, TurncoatError)
    name = STATUS_NAMES.get(status, f"status {status}")
    raise cls(f"{message} ({name})", status)


def u8_buffer(data: bytes | None) -> tuple[ctypes.Array | None, int]:
    """A (pointer, length) pair for optional input bytes: (None, 0) when absent."""
    if data is None:
        return None, 0
    data = bytes(data)
    return (c_uint8 * len(data)).from_buffer_copy(data), len(data)
