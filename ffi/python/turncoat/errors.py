"""One exception class per non-OK ``turncoat_status``; numbers as in ``turncoat.h``."""

from __future__ import annotations


class TurncoatError(Exception):
    """A call into libturncoat returned a status other than OK."""

    #: The ``turncoat_status`` number (stable, see ``ffi/include/turncoat.h``).
    status: int = -1
    #: The header's name of the status, e.g. ``TURNCOAT_STATUS_INVALID_ACTION``.
    status_name: str = "TURNCOAT_STATUS_UNKNOWN"

    def __init__(self, message: str, status: int | None = None):
        super().__init__(message)
        if status is not None:
            self.status = status


def _error(name: str, number: int, doc: str, *bases: type) -> type:
    cls = type(name, (TurncoatError, *bases), {"__doc__": doc, "status": number})
    return cls


NullParameterError = _error("NullParameterError", 1, "A required pointer was NULL.", ValueError)
BufferTooSmallError = _error("BufferTooSmallError", 2, "An output buffer was too short.", ValueError)
WrongLengthError = _error("WrongLengthError", 3, "An input array had the wrong length.", ValueError)
InvalidActionError = _error(
    "InvalidActionError", 4, "An action is out of range or forbidden by its mask.", ValueError
)
EpisodeOverError = _error("EpisodeOverError", 5, "The episode has ended; reset first.", RuntimeError)
MalformedBlobError = _error("MalformedBlobError", 6, "A weight blob does not decode.", ValueError)
MalformedSnapshotError = _error(
    "MalformedSnapshotError", 7, "Snapshot bytes do not decode or do not fit.", ValueError
)
InvalidScenarioError = _error(
    "InvalidScenarioError", 8, "The scenario description is invalid.", ValueError
)
PanicError = _error("PanicError", 9, "The library panicked; the environment is unusable.", RuntimeError)
InvalidArgumentError = _error("InvalidArgumentError", 10, "Another argument is invalid.", ValueError)
BlobMismatchError = _error(
    "BlobMismatchError", 11, "A well-formed blob does not fit the scenario.", ValueError
)
MissingRndError = _error("MissingRndError", 12, "The call needs RND blobs.", ValueError)
KernelError = _error("KernelError", 13, "A kernel computation failed.", RuntimeError)

#: Exception class of each status number.
ERRORS_BY_STATUS: dict[int, type] = {
    cls.status: cls
    for cls in (
        NullParameterError,
        BufferTooSmallError,
        WrongLengthError,
        InvalidActionError,
        EpisodeOverError,
        MalformedBlobError,
        MalformedSnapshotError,
        InvalidScenarioError,
        PanicError,
        InvalidArgumentError,
        BlobMismatchError,
        MissingRndError,
        KernelError,
    )
}

#: Header name of each status number (OK included).
STATUS_NAMES: dict[int, str] = {
    0: "TURNCOAT_STATUS_OK",
    1: "TURNCOAT_STATUS_NULL_PARAMETER",
    2: "TURNCOAT_STATUS_BUFFER_TOO_SMALL",
    3: "TURNCOAT_STATUS_WRONG_LENGTH",
    4: "TURNCOAT_STATUS_INVALID_ACTION",
    5: "TURNCOAT_STATUS_EPISODE_OVER",
    6: "TURNCOAT_STATUS_MALFORMED_BLOB",
    7: "TURNCOAT_STATUS_MALFORMED_SNAPSHOT",
    8: "TURNCOAT_STATUS_INVALID_SCENARIO",
    9: "TURNCOAT_STATUS_PANIC",
    10: "TURNCOAT_STATUS_INVALID_ARGUMENT",
    11: "TURNCOAT_STATUS_BLOB_MISMATCH",
    12: "TURNCOAT_STATUS_MISSING_RND",
    13: "TURNCOAT_STATUS_KERNEL_ERROR",
}

for _number, _cls in ERRORS_BY_STATUS.items():
    _cls.status_name = STATUS_NAMES[_number]
