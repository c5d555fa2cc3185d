"""
Federated grid-world "meet" (FD-MARL paper Sec. V-D, after FedRL, Zhuo et al. 2019), version 0.

Two agents, ``alpha`` and ``beta``, start on random free cells of a ``size x size`` grid whose cells are
walls with probability ``wall_prob`` (resampled each reset; both agents are in one connected region and
start more than one cell apart). Actions: 0 stay, 1 north, 2 east, 3 south, 4 west. Each agent observes its
3x3 wall window (out of bounds counts as wall) and its own normalised (row, col): nothing about the partner.

Rewards per agent and step: -1; another -10 for bumping into a wall or the border (no move); +50 to both
when the Manhattan distance becomes <= 1, which ends the episode; with ``distance_reward=True`` also
``size / max(manhattan_distance, 1)``. With ``rewarded_agents="alpha"`` beta's env reward is always 0.
Episodes are truncated after ``4 * size`` steps.

Infos of the last step (for both agents): ``success`` (1.0 / 0.0), ``optimal_steps`` (the shortest meeting
time on this layout, by BFS) and, on success, ``trajectory_difference`` = steps taken - ``optimal_steps``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec

from sb3_fdmarl.argument_checks import check_choice
from sb3_fdmarl.envs.grid_meet.bitboard import cell_bit, reachable, to_bits, to_cells
from sb3_fdmarl.envs.grid_meet.rules import (
    AGENTS,
    ALLOWED_SIZES,
    BUMP_REWARD,
    MAX_LAYOUT_TRIES,
    MEET_REWARD,
    MOVES,
    REWARDED_AGENTS,
    STEP_REWARD,
    shortest_meeting_time,
)

if TYPE_CHECKING:
    from sb3_fdmarl.envs.batched import BatchedParallelEnv


class GridMeetEnv(ParallelEnv):
    """PettingZoo parallel env of the federated grid-world meeting task; see the module docstring."""

    metadata: dict[str, Any] = {
        "name": "grid_meet_v0",
        "render_modes": ["rgb_array", "ansi"],
        "is_parallelizable": True,
        "render_fps": 5,
    }
    batches_natively: ClassVar[bool] = True

    def __init__(
        self,
        size: int = 8,
        distance_reward: bool = False,
        rewarded_agents: str = "both",
        wall_prob: float = 0.1,
        render_mode: str | None = None,
    ):
        check_choice("size", size, ALLOWED_SIZES)
        check_choice("rewarded_agents", rewarded_agents, REWARDED_AGENTS)
        if not 0.0 <= wall_prob < 0.5:
            raise ValueError(f"wall_prob must be in [0, 0.5), got {wall_prob!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.size = size
        self.distance_reward = distance_reward
        self.rewarded_agents = rewarded_agents
        self.wall_prob = wall_prob
        self.render_mode = render_mode
        self.max_steps = 4 * size
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self._observation_space = spaces.Box(0.0, 1.0, (11,), dtype=np.float32)
        self._action_space: spaces.Discrete = spaces.Discrete(len(MOVES))
        self._rng = np.random.default_rng()
        self.free = np.ones((size, size), dtype=bool)
        self.positions = np.zeros((2, 2), dtype=np.int64)
        self.optimal_steps = 0
        self.steps = 0

    @classmethod
    def batched(cls, copies: Sequence[GridMeetEnv]) -> BatchedParallelEnv:
        """
        All ``copies`` stepped in one NumPy call (:class:`~sb3_fdmarl.envs.grid_meet.batched.BatchedGridMeet`) for
        v0, v1 and v2; a subclass may step differently, so its copies go through the per-copy loop (unless it sets
        ``batches_natively`` itself).

        :param copies: envs of this class and one size
        :return: their batched stepping
        """
        from sb3_fdmarl.envs.batched import ParallelEnvCopies, batches_natively
        from sb3_fdmarl.envs.grid_meet.batched import BatchedGridMeet

        return BatchedGridMeet(copies) if batches_natively(cls) else ParallelEnvCopies(copies)

    def shaping_scale(self) -> float:
        """Scale of a potential-based distance shaping (v0 has none: 0)."""
        return 0.0

    def observation_space(self, agent: str) -> spaces.Space:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_space

    def _sample_layout(self) -> None:
        for _ in range(MAX_LAYOUT_TRIES):
            free = self._rng.random((self.size, self.size)) >= self.wall_prob
            cells = np.argwhere(free)
            alpha = tuple(cells[self._rng.integers(len(cells))])
            region = reachable(to_bits(free), cell_bit(alpha, self.size), self.size, self.size)
            cells_in_region = np.argwhere(to_cells(region, self.size, self.size))
            far = cells_in_region[np.abs(cells_in_region - np.array(alpha)).sum(axis=1) > 1]
            if len(far) == 0:
                continue
            beta = tuple(far[self._rng.integers(len(far))])
            self.free = free
            self.positions = np.array([alpha, beta], dtype=np.int64)
            self.optimal_steps = shortest_meeting_time(free, alpha, beta)
            return
        raise RuntimeError(f"could not sample a connected layout in {MAX_LAYOUT_TRIES} tries (wall_prob={self.wall_prob})")

    @staticmethod
    def window_observations(walls: np.ndarray, positions: np.ndarray, size: int) -> np.ndarray:
        """
        Each agent's observation from its wall window and both agents' cells (one rule for this env and the batched
        stepping): here the wall window and the agent's own normalised (row, col).

        :param walls: ``(n, 2, 9)`` each agent's 3x3 wall window, row-major
        :param positions: ``(n, 2, 2)`` both agents' (row, col)
        :param size: side of the grid
        :return: ``(n, 2, 11)`` float32 observations
        """
        return np.concatenate([walls, positions / (size - 1)], axis=-1).astype(np.float32)

    def _observations(self) -> dict[str, np.ndarray]:
        padded = np.zeros((self.size + 2, self.size + 2), dtype=bool)
        padded[1:-1, 1:-1] = self.free
        walls = np.stack([~padded[row : row + 3, col : col + 3].ravel() for row, col in self.positions])
        observations = self.window_observations(walls[None], self.positions[None], self.size)[0]
        return {agent: observations[index] for index, agent in enumerate(AGENTS)}

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict[str, Any], dict[str, dict]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._sample_layout()
        self.agents = list(AGENTS)
        self.steps = 0
        return self._observations(), {agent: {} for agent in self.agents}

    def _manhattan(self) -> int:
        return int(np.abs(self.positions[0] - self.positions[1]).sum())

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        rewards = dict.fromkeys(AGENTS, STEP_REWARD)
        for index, agent in enumerate(AGENTS):
            action = int(actions[agent])
            if not 0 <= action < len(MOVES):
                raise ValueError(f"action of {agent!r} must be in 0..{len(MOVES) - 1}, got {action}")
            target = self.positions[index] + MOVES[action]
            inside = (target >= 0).all() and (target < self.size).all()
            if inside and self.free[tuple(target)]:
                self.positions[index] = target
            elif action != 0:
                rewards[agent] += BUMP_REWARD
        self.steps += 1
        distance = self._manhattan()
        met = distance <= 1
        for agent in AGENTS:
            if met:
                rewards[agent] += MEET_REWARD
            if self.distance_reward:
                rewards[agent] += self.size / max(distance, 1)
        if self.rewarded_agents == "alpha":
            rewards["beta"] = 0.0
        truncated = not met and self.steps >= self.max_steps
        terminations = dict.fromkeys(AGENTS, met)
        truncations = dict.fromkeys(AGENTS, truncated)
        infos: dict[str, dict] = {agent: {} for agent in AGENTS}
        if met or truncated:
            episode_info: dict[str, float] = {"success": float(met), "optimal_steps": float(self.optimal_steps)}
            if met:
                episode_info["trajectory_difference"] = float(self.steps - self.optimal_steps)
            infos = {agent: dict(episode_info) for agent in AGENTS}
            self.agents = []
        return self._observations(), rewards, terminations, truncations, infos

    def render(self) -> np.ndarray | str | None:
        if self.render_mode is None:
            return None
        if self.render_mode == "ansi":
            grid = np.where(self.free, ".", "#").astype("<U1")
            grid[tuple(self.positions[0])] = "A"
            grid[tuple(self.positions[1])] = "B"
            return "\n".join("".join(row) for row in grid)
        cell = 8
        image = np.where(self.free[..., None], 255, 40).astype(np.uint8) * np.ones(3, dtype=np.uint8)
        image[tuple(self.positions[0])] = (220, 50, 50)
        image[tuple(self.positions[1])] = (50, 90, 220)
        return np.kron(image, np.ones((cell, cell, 1), dtype=np.uint8))

    def close(self) -> None:
        pass


def parallel_env(
    size: int = 8,
    distance_reward: bool = False,
    rewarded_agents: str = "both",
    wall_prob: float = 0.1,
    render_mode: str | None = None,
) -> GridMeetEnv:
    """Grid-world meeting task as a PettingZoo ``ParallelEnv``; see the module docstring."""
    return GridMeetEnv(size, distance_reward, rewarded_agents, wall_prob, render_mode)


def env(**kwargs: Any):
    """AEC version of :func:`parallel_env`."""
    return parallel_to_aec(parallel_env(**kwargs))
