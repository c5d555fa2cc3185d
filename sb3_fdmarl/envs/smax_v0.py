"""SMAX version 0 under its versioned name: re-exports :mod:`sb3_fdmarl.envs.smax.v0` and :mod:`sb3_fdmarl.envs.smax.core`.

Needs the optional extra ``smax`` (``pip install "sb3_fdmarl[smax]"``: jaxmarl, jax).
"""

from sb3_fdmarl.envs.smax.core import NO_SMAX_COUNTERPART, PAPER_SCENARIOS, SmaxCore, prng_key, reset_slots, smax_core
from sb3_fdmarl.envs.smax.v0 import SmaxEnv, parallel_env

__all__ = [
    "NO_SMAX_COUNTERPART",
    "PAPER_SCENARIOS",
    "SmaxCore",
    "SmaxEnv",
    "parallel_env",
    "prng_key",
    "reset_slots",
    "smax_core",
]
