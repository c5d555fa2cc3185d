"""grid_meet version 1 under its versioned name: re-exports :mod:`sb3_fdmarl.envs.grid_meet.v1`."""

from sb3_fdmarl.envs.grid_meet.rules import AGENTS, bfs_distances, shortest_meeting_time
from sb3_fdmarl.envs.grid_meet.v0 import GridMeetEnv
from sb3_fdmarl.envs.grid_meet.v1 import DEFAULT_SLACK, DISTANCE_REWARDS, GridMeetV1Env, env, parallel_env

__all__ = [
    "AGENTS",
    "DEFAULT_SLACK",
    "DISTANCE_REWARDS",
    "GridMeetEnv",
    "GridMeetV1Env",
    "bfs_distances",
    "env",
    "parallel_env",
    "shortest_meeting_time",
]
