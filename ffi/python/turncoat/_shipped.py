"""The shipped victims (trained victim networks embedded in libturncoat, so the installed
package attacks them without the repository) and the ``victim_policy`` argument that names
one, as the CLI's ``--victim-policy`` does."""

from __future__ import annotations

import ctypes
import os
from ctypes import POINTER, byref, c_size_t, c_uint8
from pathlib import Path

from ._native import check, lib

_names: list[str] | None = None


def shipped_victims() -> list[str]:
    """The names of the shipped victims (``qmix-6m``, ...), in the library's order. Each
    name ends with its map (``-6m``, ``-8m``); ``assets/victims/<name>.md`` in the
    repository says how it was trained."""
    global _names
    if _names is None:
        found = []
        while (name := lib().turncoat_shipped_victim_name(len(found))) is not None:
            found.append(name.decode("utf-8"))
        _names = found
    return list(_names)


def shipped_victim(name: str) -> bytes:
    """The weight blob of the shipped victim ``name``; an unknown name raises
    ``InvalidArgumentError`` (a ``ValueError``) listing the shipped names."""
    if not isinstance(name, str):
        raise TypeError(f"a shipped victim's name is a str, got {type(name).__name__}")
    blob, length = POINTER(c_uint8)(), c_size_t(0)
    check(lib().turncoat_shipped_victim(name.encode("utf-8"), byref(blob), byref(length)))
    return ctypes.string_at(blob, length.value)


def victim_policy_blob(victim_policy) -> bytes | None:
    """The victim network's blob that ``victim_policy`` gives: ``None`` (scripted victims)
    stays ``None``; bytes (or any buffer) are the blob; a str or path is a blob file when one
    exists there, else a shipped victim's name. An existing file wins over a shipped name,
    as on the command line."""
    if victim_policy is None:
        return None
    if isinstance(victim_policy, (str, os.PathLike)):
        path = Path(victim_policy)
        if path.is_file():
            return path.read_bytes()
        name = os.fspath(victim_policy)
        if isinstance(name, str) and name in shipped_victims():
            return shipped_victim(name)
        raise ValueError(
            f"victim_policy {name!r} is neither a file nor a shipped victim "
            f"(shipped victims: {', '.join(shipped_victims())})"
        )
    try:
        if isinstance(victim_policy, int):  # bytes(3) would be three zero bytes
            raise TypeError
        return bytes(victim_policy)
    except TypeError:
        raise TypeError(
            "victim_policy must be a weight blob (bytes), a shipped victim's name or a path, "
            f"got {type(victim_policy).__name__}"
        ) from None


__all__ = ["shipped_victims", "shipped_victim"]
