"""ctypes prototypes of libturncoat's vector environments (``turncoat_vector_env_*`` and
``turncoat_vector_traitor_env_*`` in ``ffi/include/turncoat.h``), declared on the library
that ``_native.lib()`` loads.

Every pointer argument is declared ``c_void_p`` so that a step passes plain integers
(numpy's ``array.ctypes.data``, a struct's address): ctypes converts those fastest.
"""

from __future__ import annotations

import ctypes
from ctypes import Structure, c_float, c_size_t, c_uint8, c_uint32, c_uint64, c_void_p

from . import _native

_F32P, _U8P = ctypes.POINTER(c_float), ctypes.POINTER(c_uint8)


class VectorBuffers(Structure):
    """``turncoat_vector_buffers``: where a vector call writes, one row per environment."""

    _fields_ = [
        ("observations", _F32P),
        ("observations_len", c_size_t),
        ("states", _F32P),
        ("states_len", c_size_t),
        ("masks", _U8P),
        ("masks_len", c_size_t),
        ("rewards", _F32P),
        ("rewards_len", c_size_t),
        ("terminated", _U8P),
        ("terminated_len", c_size_t),
        ("truncated", _U8P),
        ("truncated_len", c_size_t),
        ("outcomes", _U8P),
        ("outcomes_len", c_size_t),
        ("final_observations", _F32P),
        ("final_observations_len", c_size_t),
        ("final_states", _F32P),
        ("final_states_len", c_size_t),
    ]


class VectorSizes(Structure):
    """``turncoat_vector_sizes``."""

    _fields_ = [("n_envs", c_size_t), ("threads", c_size_t), ("env", _native.Sizes)]


def _declare(lib: ctypes.CDLL) -> None:
    status, ptr = c_uint32, c_void_p
    common = {
        "free": (None, [ptr]),
        "sizes": (status, [ptr, ptr]),
        "reset": (status, [ptr, ptr, c_size_t, ptr]),
        "step": (status, [ptr, ptr, c_size_t, ptr]),
        "hashes": (status, [ptr, ptr, c_size_t]),
        "seeds": (status, [ptr, ptr, c_size_t]),
    }
    prototypes = {}
    for prefix in ("turncoat_vector_env", "turncoat_vector_traitor_env"):
        for verb, signature in common.items():
            prototypes[f"{prefix}_{verb}"] = signature
    prototypes["turncoat_vector_env_new"] = (status, [ptr, c_size_t, ptr, c_size_t, c_size_t, ptr])
    prototypes["turncoat_vector_traitor_env_new"] = (
        status,
        [ptr, c_size_t, ptr, c_size_t, c_size_t, ptr, c_size_t, ptr, c_size_t, ptr, c_size_t, ptr],
    )
    for name, (restype, argtypes) in prototypes.items():
        function = getattr(lib, name)
        function.restype = restype
        function.argtypes = argtypes


_declared: ctypes.CDLL | None = None


def lib() -> ctypes.CDLL:
    """The library with the vector prototypes declared (once)."""
    global _declared
    loaded = _native.lib()
    if _declared is not loaded:
        _declare(loaded)
        _declared = loaded
    return loaded


def u64_array(values) -> tuple[ctypes.Array, int]:
    """A ``uint64_t`` array of ``values`` and its length."""
    values = list(values)
    return (c_uint64 * len(values))(*values), len(values)
