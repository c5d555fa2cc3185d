"""Cleanup (sequential social dilemma) as a PettingZoo parallel environment.

Re-implementation of the Cleanup game of eugenevinitsky/sequential_social_dilemma_games
(``social_dilemmas/envs/cleanup.py``, ``map_env.py``, ``agent.py``, ``maps.py``). Agents eat apples (+1) in an
orchard whose regrowth depends on how clean a river is: with waste density ``d = waste cells / 119``, nothing
spawns while ``d >= 0.4``; otherwise each empty apple cell grows an apple with probability
``0.05 * (1 - d / 0.4)`` and one clean river cell turns to waste (a shuffled scan of the clean river cells,
each turning with probability 0.5, stopping at the first). The river starts at ``d = 56 / 119 = 0.47``.

Actions (Discrete(9)), relative to the agent's orientation: 0 strafe left, 1 strafe right, 2 forward,
3 backward, 4 stay, 5 turn clockwise, 6 turn counter-clockwise, 7 fine beam, 8 clean beam.

Beams are 3 lanes wide: the front lane covers the 5 cells ahead of the agent, the side lanes start beside
the agent and cover 5 cells each, so the front lane reaches one cell further. A lane stops at a wall and at
the first agent in it. A fine costs the shooter -1 and each agent hit -50. A clean beam turns the first
waste cell of each lane back into clean river and stops there.

Step order (as in the reference): turns; moves, with conflicts resolved by a random priority each step (of
several agents wanting one cell only the first in priority may take it, agents never swap places, an agent
cannot enter a cell whose occupant stays, chains and cycles of three or more agents move together);
apples under agents are eaten; beams, in a random order of the shooters; apple and waste spawning;
observations.

Observations are 15x15x3 uint8 RGB windows centred on the agent (view radius 7, black beyond the map),
rotated so that the agent faces up. Two quirks of the reference can be reproduced with flags:

- ``fixed_view_rotation=True`` (default) rotates LEFT- and RIGHT-facing views so that the agent's front is up;
  ``False`` keeps the reference's rotation, which shows those two orientations upside down.
- ``beams_visible=True`` (default) draws the beams fired this step into the observations (over agents);
  ``False`` reproduces the reference, whose observations never show beams.

Infos per step and agent: ``apples`` (eaten this step), ``fines_given`` (agents this agent's fine hit),
``fines_received``, ``cleaned`` (waste cells this agent cleaned) and ``waste_density`` (after spawning). The
last step's infos also give ``collective_return``, the sum over agents of the episode's rewards.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils import parallel_to_aec

from sb3_fdmarl.envs.cleanup.rules import (
    ACTION_NAMES,
    AGENT_COLOURS,
    APPLE_RESPAWN_PROB,
    APPLE_REWARD,
    BEAM_LENGTH,
    CLEAN,
    CLEANUP_MAP,
    COLOURS,
    DEPLETION_THRESHOLD,
    DIRECTIONS,
    FINE,
    FINE_COST,
    FINE_PENALTY,
    MOVE_TURNS,
    STAY,
    TURN_CCW,
    TURN_CW,
    VIEW_RADIUS,
    VIEW_TURNS,
    WASTE_SPAWN_PROB,
)

if TYPE_CHECKING:
    from sb3_fdmarl.envs.batched import BatchedParallelEnv


class CleanupEnv(ParallelEnv):
    """Cleanup with egocentric RGB observations (see the module docstring for the rules).

    :param n_agents: number of agents, 2 to 9 (the map has 10 spawn cells and 9 agent colours).
    :param max_cycles: episode length in steps.
    :param fixed_view_rotation: rotate every view so that the agent's front is up (``False``: reference quirk).
    :param beams_visible: draw this step's beams into the observations (``False``: reference quirk).
    :param render_mode: ``None`` or ``"rgb_array"``.
    """

    metadata: dict[str, Any] = {"name": "cleanup_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}
    batches_natively: ClassVar[bool] = True
    cell_pixels = 8

    def __init__(
        self,
        n_agents: int = 5,
        max_cycles: int = 1000,
        fixed_view_rotation: bool = True,
        beams_visible: bool = True,
        render_mode: str | None = None,
    ) -> None:
        if not isinstance(n_agents, (int, np.integer)) or not 2 <= n_agents <= len(AGENT_COLOURS):
            raise ValueError(f"n_agents={n_agents!r} is not allowed: use an integer from 2 to {len(AGENT_COLOURS)}.")
        if max_cycles < 1:
            raise ValueError(f"max_cycles={max_cycles!r} must be a positive integer.")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is not supported: use None or one of {self.metadata['render_modes']}."
            )
        self.n_agents, self.max_cycles = int(n_agents), int(max_cycles)
        self.fixed_view_rotation, self.beams_visible = fixed_view_rotation, beams_visible
        self.render_mode = render_mode

        grid = np.array([list(row) for row in CLEANUP_MAP])
        self.height, self.width = grid.shape
        self.wall = grid == "@"
        self.river_cells = np.isin(grid, ["H", "R"])
        self.initial_waste = grid == "H"
        self.apple_cells = grid == "B"
        self.spawn_cells = np.argwhere(grid == "P")
        self.n_river_cells = int(self.river_cells.sum())
        self.river_flat = np.flatnonzero(self.river_cells)
        self.apple_flat = np.flatnonzero(self.apple_cells)
        self.background = np.zeros((self.height, self.width, 3), dtype=np.uint8)
        self.background[self.wall] = COLOURS["wall"]
        self.background[self.river_cells | (grid == "S")] = COLOURS["river"]

        self.possible_agents = [f"agent_{i}" for i in range(self.n_agents)]
        self.agents: list[str] = []
        side = 2 * VIEW_RADIUS + 1
        self.observation_spaces = {
            agent: spaces.Box(low=0, high=255, shape=(side, side, 3), dtype=np.uint8) for agent in self.possible_agents
        }
        self.action_spaces: dict[str, spaces.Discrete] = {
            agent: spaces.Discrete(len(ACTION_NAMES)) for agent in self.possible_agents
        }
        self.np_random = np.random.default_rng()
        self._reset_state()

    def _reset_state(self) -> None:
        spawn = self.np_random.choice(len(self.spawn_cells), size=self.n_agents, replace=False)
        self.agent_pos = self.spawn_cells[spawn].copy()
        self.agent_dir = self.np_random.integers(4, size=self.n_agents)
        self.waste = self.initial_waste.copy()
        self.apples = np.zeros_like(self.apple_cells)
        self.beams: list[tuple[np.ndarray, int]] = []
        self.episode_rewards = np.zeros(self.n_agents)
        self.t = 0

    @classmethod
    def batched(cls, copies: Sequence[CleanupEnv]) -> BatchedParallelEnv:
        """
        All ``copies`` stepped in one NumPy call (:class:`~sb3_fdmarl.envs.cleanup.batched.BatchedCleanup`).

        :param copies: envs of this class with one number of agents
        :return: their batched stepping
        """
        from sb3_fdmarl.envs.cleanup.batched import BatchedCleanup

        return BatchedCleanup(copies)

    @property
    def waste_density(self) -> float:
        """Share of the river cells covered by waste."""
        return float(self.waste.sum()) / self.n_river_cells

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self.action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        self._reset_state()
        self.agents = self.possible_agents[:]
        zeros = np.zeros(self.n_agents, dtype=np.int64)
        return self._observations(), self._infos(zeros, zeros, zeros, zeros)

    def step(
        self, actions: dict[str, int]
    ) -> tuple[dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict[str, Any]]]:
        act = np.array([int(actions.get(agent, STAY)) for agent in self.possible_agents])
        rewards = np.zeros(self.n_agents)
        self.agent_dir = np.where(act == TURN_CW, (self.agent_dir + 1) % 4, self.agent_dir)
        self.agent_dir = np.where(act == TURN_CCW, (self.agent_dir + 3) % 4, self.agent_dir)
        self._move(act)

        rows, cols = self.agent_pos.T
        eaten = self.apples[rows, cols].astype(np.int64)
        self.apples[rows, cols] = False
        rewards += APPLE_REWARD * eaten

        given, received, cleaned = (np.zeros(self.n_agents, dtype=np.int64) for _ in range(3))
        self.beams = []
        for shooter in self.np_random.permutation(self.n_agents):
            if act[shooter] == FINE:
                rewards[shooter] += FINE_COST
                hits = self._fire(shooter, FINE)
                given[shooter] += len(hits)
                np.add.at(received, hits, 1)
            elif act[shooter] == CLEAN:
                cleaned[shooter] += len(self._fire(shooter, CLEAN))
        rewards += FINE_PENALTY * received
        self._spawn()

        self.t += 1
        self.episode_rewards += rewards
        done = self.t >= self.max_cycles
        infos = self._infos(eaten, given, received, cleaned)
        if done:
            for info in infos.values():
                info["collective_return"] = float(self.episode_rewards.sum())
        observations = self._observations()
        reward_dict = {agent: float(r) for agent, r in zip(self.possible_agents, rewards, strict=True)}
        terminations = dict.fromkeys(self.agents, False)
        truncations = dict.fromkeys(self.agents, done)
        if done:
            self.agents = []
        return observations, reward_dict, terminations, truncations, infos

    def _move(self, act: np.ndarray) -> None:
        """Apply strafe / forward / backward moves with the reference's conflict rules."""
        is_move = np.isin(act, list(MOVE_TURNS))
        turns = np.array([MOVE_TURNS.get(int(a), 0) for a in act])
        target = self.agent_pos + is_move[:, None] * DIRECTIONS[(self.agent_dir + turns) % 4]
        target[self.wall[target[:, 0], target[:, 1]]] = self.agent_pos[self.wall[target[:, 0], target[:, 1]]]
        here = self.agent_pos[:, 0] * self.width + self.agent_pos[:, 1]
        there = target[:, 0] * self.width + target[:, 1]
        moving = there != here

        claimed: set[int] = set()
        for agent in self.np_random.permutation(self.n_agents):
            if moving[agent]:
                moving[agent] = there[agent] not in claimed
                claimed.add(int(there[agent]))

        occupant = {int(cell): agent for agent, cell in enumerate(here)}
        changed = True
        while changed:
            changed = False
            for agent in np.flatnonzero(moving):
                other = occupant.get(int(there[agent]))
                if other is None:
                    continue
                if not moving[other]:
                    moving[agent], changed = False, True
                elif there[other] == here[agent]:
                    moving[agent] = moving[other] = False
                    changed = True
        self.agent_pos[moving] = target[moving]

    def _fire(self, shooter: int, kind: int) -> list[Any]:
        """Fire a fine or clean beam; return the agents hit (fine) or the cells cleaned (clean)."""
        front = DIRECTIONS[self.agent_dir[shooter]]
        right = DIRECTIONS[(self.agent_dir[shooter] + 1) % 4]
        pos = self.agent_pos[shooter]
        occupant = {(int(r), int(c)): agent for agent, (r, c) in enumerate(self.agent_pos)}
        beam: list[tuple[int, ...]] = []
        affected: list[Any] = []
        for start in (pos + front, pos + right, pos - right):
            for step in range(BEAM_LENGTH):
                cell = tuple(int(x) for x in start + step * front)
                if self.wall[cell]:
                    break
                beam.append(cell)
                if kind == CLEAN and self.waste[cell]:
                    self.waste[cell] = False
                    affected.append(cell)
                    break
                if cell in occupant:
                    if kind == FINE:
                        affected.append(occupant[cell])
                    break
        self.beams.append((np.array(beam, dtype=np.int64).reshape(-1, 2), kind))
        return affected

    def _spawn(self) -> None:
        density = self.waste_density
        if density >= DEPLETION_THRESHOLD:
            return
        free = np.ones(self.height * self.width, dtype=bool)
        free[self.agent_pos[:, 0] * self.width + self.agent_pos[:, 1]] = False
        candidates = self.apple_flat[~self.apples.ravel()[self.apple_flat] & free[self.apple_flat]]
        p_apple = APPLE_RESPAWN_PROB * (1.0 - density / DEPLETION_THRESHOLD)
        grown = candidates[self.np_random.random(candidates.size) < p_apple]
        self.apples.flat[grown] = True
        clean = self.np_random.permutation(self.river_flat[~self.waste.ravel()[self.river_flat]])
        turned = np.flatnonzero(self.np_random.random(clean.size) < WASTE_SPAWN_PROB)
        if turned.size:
            self.waste.flat[clean[turned[0]]] = True

    def _world_image(self, with_beams: bool) -> np.ndarray:
        image = self.background.copy()
        image[self.waste] = COLOURS["waste"]
        image[self.apples] = COLOURS["apple"]
        image[self.agent_pos[:, 0], self.agent_pos[:, 1]] = AGENT_COLOURS[: self.n_agents]
        if with_beams:
            for cells, kind in self.beams:
                image[cells[:, 0], cells[:, 1]] = COLOURS["fine" if kind == FINE else "clean"]
        return image

    def _observations(self) -> dict[str, np.ndarray]:
        padded = np.pad(
            self._world_image(self.beams_visible), ((VIEW_RADIUS, VIEW_RADIUS), (VIEW_RADIUS, VIEW_RADIUS), (0, 0))
        )
        side, turns = 2 * VIEW_RADIUS + 1, VIEW_TURNS[self.fixed_view_rotation]
        return {
            agent: np.rot90(padded[r : r + side, c : c + side], k=turns[int(d)]).copy()
            for agent, (r, c), d in zip(self.possible_agents, self.agent_pos, self.agent_dir, strict=True)
        }

    def _infos(
        self, eaten: np.ndarray, given: np.ndarray, received: np.ndarray, cleaned: np.ndarray
    ) -> dict[str, dict[str, Any]]:
        density = self.waste_density
        return {
            agent: {
                "apples": int(eaten[i]),
                "fines_given": int(given[i]),
                "fines_received": int(received[i]),
                "cleaned": int(cleaned[i]),
                "waste_density": density,
            }
            for i, agent in enumerate(self.possible_agents)
        }

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'.")
            return None
        image = self._world_image(with_beams=True)
        return np.repeat(np.repeat(image, self.cell_pixels, axis=0), self.cell_pixels, axis=1)


parallel_env = CleanupEnv


def env(**kwargs: Any) -> AECEnv:
    """AEC version of :class:`CleanupEnv` (same keyword arguments)."""
    return parallel_to_aec(CleanupEnv(**kwargs))
