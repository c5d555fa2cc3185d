"""Traffic Junction, version 1: arrivals as in IC3Net's ``_add_cars``.

Everything is as in :mod:`~sb3_fdmarl.envs.traffic_junction.v0` (layouts, routes, rewards, observations,
curriculum) except one arrival rule. In IC3Net a new car is placed on its entry cell even when an alive car
occupies that cell. Version 1 does the same, and the two cars then collide at once (``-10`` each while they
overlap). Version 0 skips an arrival onto an occupied entry cell.

The draws are the same as in version 0: per step one uniform number per entry and one route pick per entry.
Arrivals still take the lowest free slot, at most one car per entry and step, never more than N cars.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from pettingzoo import AECEnv
from pettingzoo.utils import parallel_to_aec

from sb3_fdmarl.envs.traffic_junction.v0 import TrafficJunctionEnv

if TYPE_CHECKING:
    from sb3_fdmarl.envs.batched import BatchedParallelEnv


class TrafficJunctionV1Env(TrafficJunctionEnv):
    """Traffic Junction whose arrivals ignore cars on the entry cell (see the module docstring).

    Takes the keyword arguments of :class:`~sb3_fdmarl.envs.traffic_junction.v0.TrafficJunctionEnv`.
    """

    metadata: dict[str, Any] = {**TrafficJunctionEnv.metadata, "name": "traffic_junction_v1"}

    @classmethod
    def batched(cls, copies: Sequence[TrafficJunctionEnv]) -> BatchedParallelEnv:
        """
        All ``copies`` stepped in one NumPy call (:class:`~sb3_fdmarl.envs.traffic_junction.batched.BatchedTrafficJunction`).

        :param copies: envs of this class, one difficulty and one vision
        :return: their batched stepping
        """
        from sb3_fdmarl.envs.traffic_junction.batched import BatchedTrafficJunction

        return BatchedTrafficJunction(copies, occupied_entries_block=False)

    def _arrive(self) -> None:
        """Revive at most one free slot per entry, with probability ``arrival_rate`` each, occupied entry or not."""
        self.arrived = np.zeros(self.n_cars, dtype=bool)
        draws = self.np_random.random(len(self.entry_routes))
        picks = self.np_random.integers(self.entry_n_routes)
        free = list(np.flatnonzero(~self.alive))
        for entry in np.flatnonzero(draws < self.arrival_rate):
            if not free:
                return
            slot = free.pop(0)
            self.arrived[slot] = True
            self.alive[slot], self.route_id[slot] = True, self.entry_routes[entry][picks[entry]]
            self.route_pos[slot] = self.steps_on_road[slot] = self.last_action[slot] = 0


parallel_env = TrafficJunctionV1Env


def env(**kwargs: Any) -> AECEnv:
    """AEC version of :class:`TrafficJunctionV1Env` (same keyword arguments)."""
    return parallel_to_aec(TrafficJunctionV1Env(**kwargs))
