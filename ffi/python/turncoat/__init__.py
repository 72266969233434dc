"""turncoat: PettingZoo environments of the turncoat kernel (SMAC marine battles with
traitor agents, the CuDA2 study) over its C ABI, through ctypes.

    from turncoat import TraitorEnv
    env = TraitorEnv("6m", traitors=2, seed=0, method="minus_r", victim_policy="qmix-6m")
    obs, infos = env.reset(seed=1)

``shipped_victims()`` names the trained victims the library carries (``qmix-6m``, ...).

``pip install ./ffi/python`` compiles the C library with cargo (through setuptools-rust) and
bundles it in the package; ``$TURNCOAT_LIB`` overrides it (``_native._candidates`` has the
order). ``view_html(replay)`` returns an episode's HTML player (through the ``turncoat``
binary; ``view`` says how it is found).
"""

from ._shipped import shipped_victim, shipped_victims
from .env import TraitorEnv, TurncoatEnv, encode_mlp_blob, version
from .errors import *  # noqa: F403 (one exception per status)
from .errors import ERRORS_BY_STATUS, STATUS_NAMES, TurncoatError
from .view import ViewError, view_html

__all__ = [
    "TraitorEnv",
    "TurncoatEnv",
    "encode_mlp_blob",
    "shipped_victim",
    "shipped_victims",
    "version",
    "TurncoatError",
    "ERRORS_BY_STATUS",
    "STATUS_NAMES",
    "ViewError",
    "view_html",
    *(cls.__name__ for cls in ERRORS_BY_STATUS.values()),
]
