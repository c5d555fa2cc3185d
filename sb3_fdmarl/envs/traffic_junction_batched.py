"""Traffic Junction's native batched stepping: re-exports :mod:`sb3_fdmarl.envs.traffic_junction.batched`."""

from sb3_fdmarl.envs.traffic_junction.batched import BatchedTrafficJunction

__all__ = ["BatchedTrafficJunction"]
