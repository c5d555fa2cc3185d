"""Native batched stepping of :class:`~sb3_fdmarl.envs.cleanup.v0.CleanupEnv` copies.

Every rule is vectorised over the copies: turns, moves (priority claims, then the fixpoint that stops agents
whose target stays occupied or who would swap), eating, beams, spawning and the egocentric RGB views. Two
parts keep a short Python loop:

- the random draws, which come from each copy's own generator in the order its ``step`` draws them (two
  permutations, then the spawn draws of the copies whose river is clean enough), one call per draw and copy;
- beams go shooter by shooter in the step's random order (a loop over agent ranks, vectorised over the
  copies), since a clean beam sees the waste that earlier beams left; each copy's ``beams`` list is rebuilt
  from the result so that ``copy.render()`` draws them.

Resets go through each copy's own ``reset`` (every ``max_cycles`` steps).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sb3_fdmarl.envs.batched import BatchedParallelEnv, BatchedReset, BatchedStep, batches_natively
from sb3_fdmarl.envs.cleanup.rules import (
    ACTION_NAMES,
    AGENT_COLOURS,
    APPLE_RESPAWN_PROB,
    APPLE_REWARD,
    BEAM_LENGTH,
    CLEAN,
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
    CleanupCopy,
)

# palette of the cell codes the views are drawn from; beyond the map is black, as the floor
FLOOR, WALL, RIVER, WASTE, APPLE, FINE_BEAM, CLEAN_BEAM, FIRST_AGENT = range(8)
PALETTE = np.array(
    [COLOURS[name] for name in ("floor", "wall", "river", "waste", "apple", "fine", "clean")] + list(AGENT_COLOURS),
    dtype=np.uint8,
)
_SIDE = 2 * VIEW_RADIUS + 1
# source (row, col) in the unrotated window of each pixel of a view turned k times counter-clockwise
_VIEW_ROWS = np.stack([np.rot90(np.repeat(np.arange(_SIDE)[:, None], _SIDE, axis=1), k) for k in range(4)])
_VIEW_COLS = np.stack([np.rot90(np.repeat(np.arange(_SIDE)[None, :], _SIDE, axis=0), k) for k in range(4)])
_VIEW_TURNS = np.array([[VIEW_TURNS[fixed][d] for d in range(4)] for fixed in (False, True)])
_MOVE_TURNS = np.array([MOVE_TURNS.get(action, -1) for action in range(len(ACTION_NAMES))])  # -1: no move
_STATE = ("agent_pos", "agent_dir", "waste", "apples", "episode_rewards")


def _beam_lanes(wall: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    The 3 lanes of ``BEAM_LENGTH`` cells of a beam fired from each cell in each orientation, indexed
    ``[flat cell, orientation, lane, step]``: flat cells, whether the cell comes before the lane's first wall, and
    ``(row, col)`` (cells past a wall are clipped to the map).
    """
    height, width = wall.shape
    origin = np.stack(np.divmod(np.arange(height * width), width), axis=1)[:, None, None, :]
    front, right = DIRECTIONS, DIRECTIONS[(np.arange(4) + 1) % 4]
    starts = origin + np.stack([front, right, -right], axis=1)
    cells = starts[..., None, :] + np.arange(BEAM_LENGTH)[:, None] * front[:, None, None, :]
    cells = np.clip(cells, 0, [height - 1, width - 1])
    before_wall = np.cumsum(wall[cells[..., 0], cells[..., 1]], axis=-1) == 0
    return cells[..., 0] * width + cells[..., 1], before_wall, cells


class BatchedCleanup(BatchedParallelEnv):
    """
    ``n_envs`` Cleanup copies stepped together; gives the trajectory of
    :class:`~sb3_fdmarl.envs.batched.ParallelEnvCopies` over the same copies (see the module docstring).

    Each step reads ``max_cycles``, ``beams_visible`` and ``fixed_view_rotation`` from every copy and keeps its
    ``t``, ``beams`` and (bound to rows of the shared arrays) ``agent_pos``, ``agent_dir``, ``waste``, ``apples``
    and ``episode_rewards`` up to date. Step the copies only through this object once it is reset.

    :param copies: Cleanup envs with one number of agents (of ``CleanupEnv`` itself, not a subclass)
    """

    def __init__(self, copies: Sequence[CleanupCopy]):
        super().__init__(copies)
        self.envs: list[CleanupCopy] = list(copies)
        env = self.envs[0]
        native = (batches_natively(type(other)) and isinstance(other, CleanupCopy) for other in self.envs)
        if not all(native) or any(other.n_agents != env.n_agents for other in self.envs):
            raise ValueError("batched Cleanup copies must share one number of agents")
        n_envs, n_agents, height, width = self.n_envs, env.n_agents, env.height, env.width
        self.n_agents, self.height, self.width = n_agents, height, width
        self.wall, self.n_river_cells = env.wall, env.n_river_cells
        self._river_flat, self._apple_flat = env.river_flat, env.apple_flat
        river = np.any(env.background != 0, axis=2) & ~env.wall
        self._background = np.where(env.wall, WALL, np.where(river, RIVER, FLOOR)).astype(np.uint8)
        self.agent_pos = np.zeros((n_envs, n_agents, 2), dtype=np.int64)
        self.agent_dir = np.zeros((n_envs, n_agents), dtype=np.int64)
        self.waste = np.zeros((n_envs, height, width), dtype=bool)
        self.apples = np.zeros((n_envs, height, width), dtype=bool)
        self.episode_rewards = np.zeros((n_envs, n_agents))
        self.t = np.zeros(n_envs, dtype=np.int64)
        self._orders = np.zeros((n_envs, 2, n_agents), dtype=np.int64)  # move priority, shooting order
        self._apple_draws = np.zeros((n_envs, len(self._apple_flat)))
        self._waste_order = np.zeros((n_envs, len(self._river_flat)), dtype=np.int64)
        self._waste_draws = np.zeros((n_envs, len(self._river_flat)))
        self._env_index = np.arange(n_envs)
        self._lane_cells, self._lane_open, self._lane_rc = _beam_lanes(env.wall)
        self._view_offsets = _VIEW_ROWS * (width + 2 * VIEW_RADIUS) + _VIEW_COLS  # flat offsets in a padded map
        self._codes = np.full((n_envs, height + 2 * VIEW_RADIUS, width + 2 * VIEW_RADIUS), FLOOR, dtype=np.uint8)

    def reset(self, seed: int | None = None) -> BatchedReset:
        observations = np.zeros((self.n_agents, self.n_envs, _SIDE, _SIDE, 3), dtype=np.uint8)
        for index in range(self.n_envs):
            self._start_episode(index, None if seed is None else seed + index, observations)
        return BatchedReset(self._per_agent(observations), np.ones((self.n_agents, self.n_envs), dtype=bool))

    def _start_episode(self, index: int, seed: int | None, observations: np.ndarray) -> None:
        copy = self.envs[index]
        first, _ = copy.reset(seed=seed)
        for name in _STATE:
            getattr(self, name)[index] = getattr(copy, name)
            setattr(copy, name, getattr(self, name)[index])
        self.t[index] = 0
        for slot, agent in enumerate(self.possible_agents):
            observations[slot, index] = first[agent]

    def step(self, actions: dict[str, np.ndarray]) -> BatchedStep:
        act = np.stack([np.asarray(actions[agent]).reshape(self.n_envs) for agent in self.possible_agents], axis=1)
        act = act.astype(np.int64)
        for index, copy in enumerate(self.envs):
            rng = copy.np_random
            self._orders[index, 0] = rng.permutation(self.n_agents)
            self._orders[index, 1] = rng.permutation(self.n_agents)
            copy.t += 1
        turned = np.where(act == TURN_CW, (self.agent_dir + 1) % 4, self.agent_dir)
        self.agent_dir[:] = np.where(act == TURN_CCW, (self.agent_dir + 3) % 4, turned)
        self._move(act)

        env_index = self._env_index[:, None]
        rows, cols = self.agent_pos[..., 0], self.agent_pos[..., 1]
        eaten = self.apples[env_index, rows, cols].astype(np.int64)
        self.apples[env_index, rows, cols] = False
        rewards = np.zeros((self.n_envs, self.n_agents))
        rewards += APPLE_REWARD * eaten
        rewards += np.where(act == FINE, FINE_COST, 0.0)
        received, beams = self._fire(act)
        rewards += FINE_PENALTY * received
        self._spawn()

        self.t += 1
        self.episode_rewards += rewards
        done = self.t >= np.array([copy.max_cycles for copy in self.envs])
        terminal = self._observe(beams)
        observations = terminal.copy()
        for ended in np.flatnonzero(done):
            self._start_episode(int(ended), None, observations)
        shape = (self.n_agents, self.n_envs)
        return BatchedStep(
            observations=self._per_agent(observations),
            present=np.ones(shape, dtype=bool),
            rewards=rewards.T.astype(np.float32),
            terminated=np.zeros(shape, dtype=bool),
            truncated=np.broadcast_to(done, shape).copy(),
            step_present=np.broadcast_to(~done, shape).copy(),
            observed_alive=np.ones(shape, dtype=bool),
            new_life=np.zeros(shape, dtype=bool),
            success=np.full(shape, np.nan),
            terminal_observations=self._per_agent(terminal),
            episode_ended=done,
        )

    def _move(self, act: np.ndarray) -> None:
        """Strafe / forward / backward moves with the conflict rules of :meth:`CleanupEnv._move`."""
        turns = _MOVE_TURNS[np.where((act >= 0) & (act < len(_MOVE_TURNS)), act, STAY)]
        is_move = turns >= 0
        target = self.agent_pos + is_move[..., None] * DIRECTIONS[(self.agent_dir + turns) % 4]
        blocked = self.wall[target[..., 0], target[..., 1]]
        target[blocked] = self.agent_pos[blocked]
        here = self.agent_pos[..., 0] * self.width + self.agent_pos[..., 1]
        there = target[..., 0] * self.width + target[..., 1]
        moving = there != here

        # of the moving agents that want one cell, only the first in the step's priority order may take it
        priority = np.argsort(self._orders[:, 0], axis=1)
        rivals = moving[:, None, :] & (there[:, :, None] == there[:, None, :]) & (priority[:, None, :] < priority[:, :, None])
        moving &= ~rivals.any(axis=2)

        # stop agents whose target's occupant stays or would swap with them, until nothing changes
        occupied = there[:, :, None] == here[:, None, :]
        has_occupant, occupant = occupied.any(axis=2), occupied.argmax(axis=2)
        env_index = self._env_index[:, None]
        swaps = there[env_index, occupant] == here
        while True:
            stop = moving & has_occupant & (~moving[env_index, occupant] | swaps)
            if not stop.any():
                break
            moving &= ~stop
        self.agent_pos[moving] = target[moving]

    def _fire(self, act: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fire the beams shooter by shooter; return the fines received per agent and the beam drawn on each cell."""
        env_index, lane_env = self._env_index, self._env_index[:, None, None]
        here = self.agent_pos[..., 0] * self.width + self.agent_pos[..., 1]
        occupant = np.full((self.n_envs, self.height * self.width), -1, dtype=np.int64)
        occupant[env_index[:, None], here] = np.arange(self.n_agents)
        waste = self.waste.reshape(self.n_envs, -1)
        received = np.zeros((self.n_envs, self.n_agents), dtype=np.int64)
        beams = np.zeros((self.n_envs, self.height * self.width), dtype=np.uint8)
        copy_beams: list[list[tuple[np.ndarray, int]]] = [[] for _ in range(self.n_envs)]
        for rank in range(self.n_agents):
            shooter = self._orders[:, 1, rank]
            kind = act[env_index, shooter]
            fines, cleans = kind == FINE, kind == CLEAN
            if not (fines | cleans).any():
                continue
            origin, direction = here[env_index, shooter], self.agent_dir[env_index, shooter]
            cells = self._lane_cells[origin, direction]
            hit_agent = occupant[lane_env, cells]
            hit_waste = waste[lane_env, cells] & cleans[:, None, None]
            stops = (hit_agent >= 0) | hit_waste
            covered = self._lane_open[origin, direction] & (np.cumsum(stops, axis=2) - stops == 0)
            covered &= (fines | cleans)[:, None, None]
            fined = np.nonzero(covered & (hit_agent >= 0) & fines[:, None, None])
            np.add.at(received, (fined[0], hit_agent[fined]), 1)
            cleaned = np.nonzero(covered & hit_waste)
            waste[cleaned[0], cells[cleaned]] = False
            drawn = np.nonzero(covered)
            beams[drawn[0], cells[drawn]] = np.where(fines, FINE_BEAM, CLEAN_BEAM)[drawn[0]]
            lane_rc = self._lane_rc[origin, direction]
            for index in np.flatnonzero(fines | cleans):
                copy_beams[index].append((lane_rc[index][covered[index]], FINE if fines[index] else CLEAN))
        for copy, fired in zip(self.envs, copy_beams, strict=True):
            copy.beams = fired
        return received, beams.reshape(self.waste.shape)

    def _spawn(self) -> None:
        """Apple and waste spawning of :meth:`CleanupEnv._spawn`, with each copy's own draws."""
        env_index = self._env_index[:, None]
        density = self.waste.sum(axis=(1, 2)) / self.n_river_cells
        free = np.ones((self.n_envs, self.height * self.width), dtype=bool)
        free[env_index, self.agent_pos[..., 0] * self.width + self.agent_pos[..., 1]] = False
        candidate = ~self.apples.reshape(self.n_envs, -1)[:, self._apple_flat] & free[:, self._apple_flat]
        clean = ~self.waste.reshape(self.n_envs, -1)[:, self._river_flat]
        n_candidates, n_clean = candidate.sum(axis=1).tolist(), clean.sum(axis=1).tolist()
        spawning = density < DEPLETION_THRESHOLD
        for index in np.flatnonzero(spawning):
            rng = self.envs[index].np_random
            rng.random(out=self._apple_draws[index, : n_candidates[index]])
            self._waste_order[index, : n_clean[index]] = rng.permutation(n_clean[index])
            rng.random(out=self._waste_draws[index, : n_clean[index]])

        p_apple = APPLE_RESPAWN_PROB * (1.0 - density / DEPLETION_THRESHOLD)
        draw_index = np.cumsum(candidate, axis=1) - 1
        grown = candidate & (self._apple_draws[env_index, draw_index] < p_apple[:, None]) & spawning[:, None]
        self.apples.reshape(self.n_envs, -1)[np.nonzero(grown)[0], self._apple_flat[np.nonzero(grown)[1]]] = True

        # the first clean cell, in the drawn order, whose draw turns it into waste
        clean_cells = self._river_flat[np.argsort(~clean, axis=1, kind="stable")]
        turns = (self._waste_draws < WASTE_SPAWN_PROB) & (np.arange(clean.shape[1]) < np.array(n_clean)[:, None])
        turning = spawning & turns.any(axis=1)
        first = turns.argmax(axis=1)
        cell = clean_cells[self._env_index, self._waste_order[self._env_index, first]]
        self.waste.reshape(self.n_envs, -1)[turning, cell[turning]] = True

    def _observe(self, beams: np.ndarray) -> np.ndarray:
        """``(n_agents, n_envs, 15, 15, 3)`` egocentric views, drawn as :meth:`CleanupEnv._observations` draws them."""
        env_index = self._env_index[:, None]
        codes = self._codes[:, VIEW_RADIUS:-VIEW_RADIUS, VIEW_RADIUS:-VIEW_RADIUS]
        codes[:] = self._background
        codes[self.waste] = WASTE
        codes[self.apples] = APPLE
        codes[env_index, self.agent_pos[..., 0], self.agent_pos[..., 1]] = FIRST_AGENT + np.arange(self.n_agents)
        visible = np.array([copy.beams_visible for copy in self.envs])
        np.copyto(codes, beams, where=(beams > 0) & visible[:, None, None])
        fixed = np.array([copy.fixed_view_rotation for copy in self.envs], dtype=np.int64)
        turns = _VIEW_TURNS[fixed[:, None], self.agent_dir].T  # (n_agents, n_envs)
        padded_height, padded_width = self._codes.shape[1:]
        corner = (self._env_index * padded_height + self.agent_pos[..., 0].T) * padded_width + self.agent_pos[..., 1].T
        window = corner[..., None, None] + self._view_offsets[turns]
        return PALETTE.take(self._codes.reshape(-1).take(window), axis=0)

    def _per_agent(self, stacked: np.ndarray) -> dict[str, np.ndarray]:
        return {agent: stacked[index] for index, agent in enumerate(self.possible_agents)}
