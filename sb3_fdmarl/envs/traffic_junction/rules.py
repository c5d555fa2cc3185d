"""
The rules of Traffic Junction that its per-copy envs (:mod:`~sb3_fdmarl.envs.traffic_junction.v0`,
:mod:`~sb3_fdmarl.envs.traffic_junction.v1`) and their batched stepping
(:mod:`~sb3_fdmarl.envs.traffic_junction.batched`) share: actions, rewards, and :class:`TrafficJunctionCopy`, what the
batched stepping reads and writes on an env copy. The layouts and routes are in
:mod:`~sb3_fdmarl.envs.traffic_junction.layouts`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

GAS, BRAKE = 0, 1
TIME_PENALTY = -0.01
COLLISION_PENALTY = -10.0


@runtime_checkable
class TrafficJunctionCopy(Protocol):
    """
    A Traffic Junction env copy as :class:`~sb3_fdmarl.envs.traffic_junction.batched.BatchedTrafficJunction` sees it
    (:class:`~sb3_fdmarl.envs.traffic_junction.v0.TrafficJunctionEnv` and its subclasses): its settings, its
    episode counters and the route and observation tables it builds at construction.
    """

    possible_agents: list[str]
    agents: list[str]
    difficulty: str
    vision: int
    size: int
    n_cars: int
    n_routes: int
    n_words: int
    max_steps: int
    arrival_rate: float
    had_collision: bool
    t: int
    total_steps: int
    np_random: np.random.Generator
    route_cells: np.ndarray
    route_len: np.ndarray
    entry_cells: np.ndarray
    entry_routes: list[np.ndarray]
    entry_n_routes: np.ndarray
    single_route_entries: bool
    window_size: int
    window_words: np.ndarray
    window_idx: np.ndarray
    padded_shape: tuple[int, int]

    def update_curriculum(self) -> None: ...
