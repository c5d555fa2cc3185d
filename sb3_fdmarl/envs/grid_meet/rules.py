"""
The rules of grid_meet that its per-copy envs (:mod:`~sb3_fdmarl.envs.grid_meet.v0`,
:mod:`~sb3_fdmarl.envs.grid_meet.v1`) and their batched stepping (:mod:`~sb3_fdmarl.envs.grid_meet.batched`) share:
agents, moves, rewards, shortest meeting times, and :class:`GridMeetCopy`, what the batched stepping reads and writes
on an env copy.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from sb3_fdmarl.envs.grid_meet.bitboard import cell_bit, meeting_time, to_bits

AGENTS = ("alpha", "beta")
MOVES = np.array([[0, 0], [-1, 0], [0, 1], [1, 0], [0, -1]], dtype=np.int64)
ALLOWED_SIZES = (8, 16, 32)
REWARDED_AGENTS = ("both", "alpha")
STEP_REWARD, BUMP_REWARD, MEET_REWARD = -1.0, -10.0, 50.0
MAX_LAYOUT_TRIES = 1000


def bfs_distances(free: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Shortest path length from ``start`` to every free cell (-1 where unreachable)."""
    rows, cols = free.shape
    is_free = free.ravel().tolist()  # plain Python lists: this runs at every reset
    distances = [-1] * (rows * cols)
    first = int(start[0]) * cols + int(start[1])
    distances[first] = 0
    frontier, distance = [first], 0
    while frontier:
        distance += 1
        next_frontier = []
        for cell in frontier:
            row, col = divmod(cell, cols)
            for neighbour, inside in (
                (cell - cols, row > 0),
                (cell + 1, col < cols - 1),
                (cell + cols, row < rows - 1),
                (cell - 1, col > 0),
            ):
                if inside and is_free[neighbour] and distances[neighbour] < 0:
                    distances[neighbour] = distance
                    next_frontier.append(neighbour)
        frontier = next_frontier
    return np.array(distances, dtype=np.int64).reshape(rows, cols)


def shortest_meeting_time(free: np.ndarray, alpha: tuple[int, int], beta: tuple[int, int]) -> int:
    """
    Fewest simultaneous steps after which the agents are at Manhattan distance <= 1 (staying is allowed):
    the minimum over cell pairs ``(x, y)`` with ``|x - y|_1 <= 1`` of ``max(d_alpha(x), d_beta(y))``.
    """
    rows, cols = free.shape
    steps = meeting_time(to_bits(free), cell_bit(alpha, cols), cell_bit(beta, cols), rows, cols)
    if steps == float("inf"):
        raise ValueError(f"the agents on {alpha} and {beta} are not in one connected region of free cells")
    return int(steps)


class GridMeetCopy(Protocol):
    """
    A grid_meet env copy as :class:`~sb3_fdmarl.envs.grid_meet.batched.BatchedGridMeet` sees it
    (:class:`~sb3_fdmarl.envs.grid_meet.v0.GridMeetEnv`, :class:`~sb3_fdmarl.envs.grid_meet.v1.GridMeetV1Env`).
    """

    possible_agents: list[str]
    size: int
    distance_reward: bool
    rewarded_agents: str
    max_steps: int
    free: np.ndarray
    positions: np.ndarray
    steps: int

    def shaping_scale(self) -> float: ...

    def observation_space(self, agent: str) -> Any: ...

    @staticmethod
    def window_observations(walls: np.ndarray, positions: np.ndarray, size: int) -> np.ndarray: ...

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict[str, Any], dict[str, dict]]: ...
