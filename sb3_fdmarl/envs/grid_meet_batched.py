"""grid_meet's native batched stepping: re-exports :mod:`sb3_fdmarl.envs.grid_meet.batched`."""

from sb3_fdmarl.envs.grid_meet.batched import BatchedGridMeet
from sb3_fdmarl.envs.grid_meet.v0 import GridMeetEnv
from sb3_fdmarl.envs.grid_meet.v1 import GridMeetV1Env

NATIVE_TYPES = (GridMeetEnv, GridMeetV1Env)
"""The classes :class:`BatchedGridMeet` steps: those that set ``batches_natively`` themselves."""

__all__ = ["NATIVE_TYPES", "BatchedGridMeet"]
