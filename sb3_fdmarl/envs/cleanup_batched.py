"""Cleanup's native batched stepping: re-exports :mod:`sb3_fdmarl.envs.cleanup.batched`."""

from sb3_fdmarl.envs.cleanup.batched import (
    APPLE,
    CLEAN_BEAM,
    FINE_BEAM,
    FIRST_AGENT,
    FLOOR,
    PALETTE,
    RIVER,
    WALL,
    WASTE,
    BatchedCleanup,
)

__all__ = ["APPLE", "CLEAN_BEAM", "FINE_BEAM", "FIRST_AGENT", "FLOOR", "PALETTE", "RIVER", "WALL", "WASTE", "BatchedCleanup"]
