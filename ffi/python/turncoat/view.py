"""The episode player from Python: ``turncoat view`` run through a subprocess.

    from IPython.display import HTML
    import turncoat
    HTML(turncoat.view_html("cuda2.tcrp"))

The page is the one ``turncoat view`` writes (one self-contained HTML file, verified and
re-simulated from the replay). The binary is found in this order: the ``binary`` argument,
``$TURNCOAT_BIN``, then ``turncoat`` on ``PATH`` (``cargo install --path host-cli``, or
``cargo build --release -p turncoat-host`` and ``TURNCOAT_BIN=target/release/turncoat``); the C
library this package bundles does not hold the command line.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path


class ViewError(RuntimeError):
    """``turncoat view`` refused the replay (its message is the command's error)."""


def find_binary(binary: str | os.PathLike | None = None) -> str:
    """The ``turncoat`` binary: ``binary``, else ``$TURNCOAT_BIN``, else ``turncoat`` on PATH."""
    found = binary or os.environ.get("TURNCOAT_BIN") or shutil.which("turncoat")
    if not found or not Path(found).is_file():
        raise FileNotFoundError(
            f"no turncoat binary at {str(found) if found else 'PATH'}: pass binary=..., set "
            "TURNCOAT_BIN, or put turncoat on PATH (cargo install --path host-cli; or "
            "cargo build --release -p turncoat-host and TURNCOAT_BIN=target/release/turncoat)"
        )
    return str(found)


def view_html(
    path: str | os.PathLike,
    *,
    episode: int | None = None,
    all_episodes: bool = False,
    rnd: str | os.PathLike | None = None,
    method: str | None = None,
    states: str | os.PathLike | None = None,
    binary: str | os.PathLike | None = None,
) -> str:
    """The HTML player of replay ``path`` (episode 0, ``episode``, or every episode).

    ``rnd`` (a pretrain-rnd folder) adds Phi and the shaping; ``method`` picks the traitor
    reward shown (minus_r, rnd, cuda2); ``states`` also writes every unit's state as JSON.
    Raises ``ViewError`` with the command's message when the replay is refused.
    """
    args = [find_binary(binary), "view", os.fspath(path)]
    if episode is not None:
        args += ["--episode", str(episode)]
    if all_episodes:
        args.append("--all")
    if rnd is not None:
        args += ["--rnd", os.fspath(rnd)]
    if method is not None:
        args += ["--method", method]
    if states is not None:
        args += ["--states", os.fspath(states)]
    with tempfile.TemporaryDirectory(prefix="turncoat-view-") as scratch:
        out = Path(scratch) / "episode.html"
        result = subprocess.run(
            [*args, "--out", str(out)], stdin=subprocess.DEVNULL, capture_output=True, text=True
        )
        if result.returncode != 0:
            message = result.stderr.strip() or f"turncoat view exited with {result.returncode}"
            raise ViewError(message.removeprefix("error: "))
        return out.read_text(encoding="utf-8")
