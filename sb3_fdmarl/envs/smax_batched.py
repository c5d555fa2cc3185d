"""SMAX's native batched stepping: re-exports :mod:`sb3_fdmarl.envs.smax.batched` (needs the extra ``smax``)."""

from sb3_fdmarl.envs.smax.batched import SmaxBatched

__all__ = ["SmaxBatched"]
