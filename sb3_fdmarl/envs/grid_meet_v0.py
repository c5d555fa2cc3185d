"""grid_meet version 0 under its versioned name: re-exports :mod:`sb3_fdmarl.envs.grid_meet.v0` and its rules."""

from sb3_fdmarl.envs.grid_meet.rules import (
    AGENTS,
    ALLOWED_SIZES,
    BUMP_REWARD,
    MAX_LAYOUT_TRIES,
    MEET_REWARD,
    MOVES,
    REWARDED_AGENTS,
    STEP_REWARD,
    bfs_distances,
    shortest_meeting_time,
)
from sb3_fdmarl.envs.grid_meet.v0 import GridMeetEnv, env, parallel_env

__all__ = [
    "AGENTS",
    "ALLOWED_SIZES",
    "BUMP_REWARD",
    "MAX_LAYOUT_TRIES",
    "MEET_REWARD",
    "MOVES",
    "REWARDED_AGENTS",
    "STEP_REWARD",
    "GridMeetEnv",
    "bfs_distances",
    "env",
    "parallel_env",
    "shortest_meeting_time",
]
