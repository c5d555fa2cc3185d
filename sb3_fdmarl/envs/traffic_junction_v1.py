"""Traffic Junction version 1 under its versioned name: re-exports :mod:`sb3_fdmarl.envs.traffic_junction.v1`."""

from sb3_fdmarl.envs.traffic_junction.v0 import TrafficJunctionEnv
from sb3_fdmarl.envs.traffic_junction.v1 import TrafficJunctionV1Env, env, parallel_env

__all__ = ["TrafficJunctionEnv", "TrafficJunctionV1Env", "env", "parallel_env"]
