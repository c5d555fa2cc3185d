"""
The rules of Cleanup that its per-copy env (:mod:`~sb3_fdmarl.envs.cleanup.v0`) and its batched stepping
(:mod:`~sb3_fdmarl.envs.cleanup.batched`) share: the map, actions, orientations, beams, rewards, spawn rates, colours
and view rotations, and :class:`CleanupCopy`, what the batched stepping reads and writes on an env copy.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

CLEANUP_MAP = (
    "@@@@@@@@@@@@@@@@@@",
    "@RRRRRR     BBBBB@",
    "@HHHHHH      BBBB@",
    "@RRRRRR     BBBBB@",
    "@RRRRR  P    BBBB@",
    "@RRRRR    P BBBBB@",
    "@HHHHH       BBBB@",
    "@RRRRR      BBBBB@",
    "@HHHHHHSSSSSSBBBB@",
    "@HHHHHHSSSSSSBBBB@",
    "@RRRRR   P P BBBB@",
    "@HHHHH   P  BBBBB@",
    "@RRRRRR    P BBBB@",
    "@HHHHHH P   BBBBB@",
    "@RRRRR       BBBB@",
    "@HHHH    P  BBBBB@",
    "@RRRRR       BBBB@",
    "@HHHHH  P P BBBBB@",
    "@RRRRR       BBBB@",
    "@HHHH       BBBBB@",
    "@RRRRR       BBBB@",
    "@HHHHH      BBBBB@",
    "@RRRRR       BBBB@",
    "@HHHH       BBBBB@",
    "@@@@@@@@@@@@@@@@@@",
)
"""'@' wall, 'H' river starting as waste, 'R' clean river, 'S' stream, 'B' apple cell, 'P' spawn cell, ' ' floor."""

STRAFE_LEFT, STRAFE_RIGHT, FORWARD, BACKWARD, STAY, TURN_CW, TURN_CCW, FINE, CLEAN = range(9)
ACTION_NAMES = ("strafe_left", "strafe_right", "forward", "backward", "stay", "turn_cw", "turn_ccw", "fine", "clean")
UP, RIGHT, DOWN, LEFT = range(4)  # orientations, clockwise
DIRECTIONS = np.array([[-1, 0], [0, 1], [1, 0], [0, -1]])
MOVE_TURNS = {STRAFE_LEFT: 3, STRAFE_RIGHT: 1, FORWARD: 0, BACKWARD: 2}  # clockwise quarter turns from the front

VIEW_RADIUS = 7
BEAM_LENGTH = 5
APPLE_REWARD = 1.0
FINE_COST = -1.0
FINE_PENALTY = -50.0
DEPLETION_THRESHOLD = 0.4
APPLE_RESPAWN_PROB = 0.05
WASTE_SPAWN_PROB = 0.5

COLOURS = {
    "floor": (0, 0, 0),
    "wall": (180, 180, 180),
    "apple": (0, 255, 0),
    "river": (99, 156, 194),
    "waste": (113, 75, 24),
    "fine": (255, 255, 0),
    "clean": (100, 255, 255),
}
AGENT_COLOURS = np.array(
    [
        (0, 0, 255),
        (2, 81, 154),
        (204, 0, 204),
        (216, 30, 54),
        (254, 151, 0),
        (255, 255, 255),
        (99, 99, 255),
        (250, 204, 255),
        (0, 128, 128),
    ],
    dtype=np.uint8,
)
# number of counter-clockwise quarter turns (np.rot90) that bring each orientation's front to the top
VIEW_TURNS = {True: {UP: 0, RIGHT: 1, DOWN: 2, LEFT: 3}, False: {UP: 0, RIGHT: 3, DOWN: 2, LEFT: 1}}


@runtime_checkable
class CleanupCopy(Protocol):
    """
    A Cleanup env copy as :class:`~sb3_fdmarl.envs.cleanup.batched.BatchedCleanup` sees it
    (:class:`~sb3_fdmarl.envs.cleanup.v0.CleanupEnv`): its settings, the map tables it builds at construction and
    its episode state.
    """

    possible_agents: list[str]
    n_agents: int
    max_cycles: int
    fixed_view_rotation: bool
    beams_visible: bool
    height: int
    width: int
    wall: np.ndarray
    n_river_cells: int
    beams: list[tuple[np.ndarray, int]]
    t: int
    np_random: np.random.Generator
    river_flat: np.ndarray
    apple_flat: np.ndarray
    background: np.ndarray

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]: ...
