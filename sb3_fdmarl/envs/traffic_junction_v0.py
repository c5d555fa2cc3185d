"""Traffic Junction version 0 under its versioned name: re-exports :mod:`sb3_fdmarl.envs.traffic_junction.v0`."""

from sb3_fdmarl.envs.traffic_junction.layouts import LAYOUTS, build_routes
from sb3_fdmarl.envs.traffic_junction.rules import BRAKE, COLLISION_PENALTY, GAS, TIME_PENALTY
from sb3_fdmarl.envs.traffic_junction.v0 import TrafficJunctionEnv, env, parallel_env

__all__ = [
    "BRAKE",
    "COLLISION_PENALTY",
    "GAS",
    "LAYOUTS",
    "TIME_PENALTY",
    "TrafficJunctionEnv",
    "build_routes",
    "env",
    "parallel_env",
]
