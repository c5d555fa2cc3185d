"""grid_meet version 2 (the paper's protocol) under its versioned name: re-exports :mod:`sb3_fdmarl.envs.grid_meet.v2`."""

from sb3_fdmarl.envs.grid_meet.rules import AGENTS, bfs_distances, shortest_meeting_time
from sb3_fdmarl.envs.grid_meet.v2 import GridMeetV2Env, env, parallel_env

__all__ = ["AGENTS", "GridMeetV2Env", "bfs_distances", "env", "parallel_env", "shortest_meeting_time"]
