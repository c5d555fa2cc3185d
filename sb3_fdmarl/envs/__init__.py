"""PettingZoo parallel environments shipped with sb3_fdmarl."""

from sb3_fdmarl.envs.registry import make, register, registered_ids

__all__ = ["make", "register", "registered_ids"]
