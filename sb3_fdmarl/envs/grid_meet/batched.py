"""Native batched stepping of grid_meet copies (:class:`~sb3_fdmarl.envs.grid_meet.v0.GridMeetEnv`,
:class:`~sb3_fdmarl.envs.grid_meet.v1.GridMeetV1Env` and :class:`~sb3_fdmarl.envs.grid_meet.v2.GridMeetV2Env`, whose
observations each version's ``window_observations`` builds: v1's deadline is each copy's ``max_steps``, its potential
shaping each copy's :meth:`~sb3_fdmarl.envs.grid_meet.v0.GridMeetEnv.shaping_scale`).

Steps are vectorised over the copies; a reset goes through the copy's own ``reset`` (its layout sampling, with
its own generator), whose layout and positions then join the shared arrays. Each copy's ``free`` and
``positions`` are bound to its rows, so ``copy.render()`` shows the current state.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sb3_fdmarl.envs.batched import BatchedParallelEnv, BatchedReset, BatchedStep, batches_natively
from sb3_fdmarl.envs.grid_meet.rules import BUMP_REWARD, MEET_REWARD, MOVES, STEP_REWARD, GridMeetCopy

_WINDOW = np.stack(np.divmod(np.arange(9), 3), axis=1)  # (d_row, d_col) of the 3x3 window, row-major


class BatchedGridMeet(BatchedParallelEnv):
    """
    ``n_envs`` grid_meet copies stepped together; gives the trajectory of
    :class:`~sb3_fdmarl.envs.batched.ParallelEnvCopies` over the same copies.

    Each step reads ``distance_reward``, ``rewarded_agents``, ``max_steps`` and ``shaping_scale()`` from every
    copy and keeps its ``steps`` counter up to date. Step the copies only through this object once it is reset.

    :param copies: grid_meet envs of one version and one size (of a class that sets ``batches_natively`` itself:
        ``GridMeetEnv``, ``GridMeetV1Env`` or ``GridMeetV2Env``, not a subclass of them)
    """

    def __init__(self, copies: Sequence[GridMeetCopy]):
        super().__init__(copies)
        self.envs: list[GridMeetCopy] = list(copies)
        self.size = self.envs[0].size
        version = type(self.envs[0])
        if not batches_natively(version) or any(type(env) is not version or env.size != self.size for env in self.envs):
            raise ValueError(
                "batched grid_meet copies must be of one of ['GridMeetEnv', 'GridMeetV1Env', 'GridMeetV2Env'] and share one "
                f"version and size, got {sorted({(type(env).__name__, env.size) for env in self.envs})}"
            )
        self.free = np.ones((self.n_envs, self.size, self.size), dtype=bool)
        self.walls = np.ones((self.n_envs, self.size + 2, self.size + 2), dtype=bool)  # padded with border walls
        self.positions = np.zeros((self.n_envs, 2, 2), dtype=np.int64)
        self.steps = np.zeros(self.n_envs, dtype=np.int64)

    def reset(self, seed: int | None = None) -> BatchedReset:
        width = self.envs[0].observation_space(self.possible_agents[0]).shape[0]
        observations = np.zeros((2, self.n_envs, width), dtype=np.float32)
        for index in range(self.n_envs):
            self._start_episode(index, None if seed is None else seed + index, observations)
        return BatchedReset(self._per_agent(observations), np.ones((2, self.n_envs), dtype=bool))

    def _start_episode(self, index: int, seed: int | None, observations: np.ndarray) -> None:
        copy = self.envs[index]
        first, _ = copy.reset(seed=seed)
        self.free[index], self.positions[index], self.steps[index] = copy.free, copy.positions, 0
        self.walls[index, 1:-1, 1:-1] = ~copy.free
        copy.free, copy.positions = self.free[index], self.positions[index]
        for slot, agent in enumerate(self.possible_agents):
            observations[slot, index] = first[agent]

    def step(self, actions: dict[str, np.ndarray]) -> BatchedStep:
        act = np.stack([np.asarray(actions[agent]).reshape(self.n_envs) for agent in self.possible_agents], axis=1)
        act = act.astype(np.int64)
        invalid = (act < 0) | (act >= len(MOVES))
        if invalid.any():
            env_index, slot = np.argwhere(invalid)[0]
            raise ValueError(
                f"action of {self.possible_agents[slot]!r} in env copy {env_index} must be in 0..{len(MOVES) - 1}, "
                f"got {act[env_index, slot]}"
            )
        distance_reward = np.array([copy.distance_reward for copy in self.envs])
        alpha_only = np.array([copy.rewarded_agents == "alpha" for copy in self.envs])
        max_steps = np.array([copy.max_steps for copy in self.envs])
        shaping_scale = np.array([copy.shaping_scale() for copy in self.envs])
        distance_before = np.abs(self.positions[:, 0] - self.positions[:, 1]).sum(axis=1)

        target = self.positions + MOVES[act]
        env_index = np.arange(self.n_envs)[:, None]
        moved = ~self.walls[env_index, target[..., 0] + 1, target[..., 1] + 1]
        self.positions[moved] = target[moved]
        rewards = np.full((self.n_envs, 2), STEP_REWARD)
        rewards += np.where(~moved & (act != 0), BUMP_REWARD, 0.0)
        self.steps += 1
        for copy, steps in zip(self.envs, self.steps.tolist(), strict=True):
            copy.steps = steps
        distance = np.abs(self.positions[:, 0] - self.positions[:, 1]).sum(axis=1)
        met = distance <= 1
        rewards += np.where(met, MEET_REWARD, 0.0)[:, None]
        rewards += np.where(distance_reward, self.size / np.maximum(distance, 1), 0.0)[:, None]
        rewards += (shaping_scale * (distance_before - distance))[:, None]
        rewards[alpha_only, 1] = 0.0
        truncated = ~met & (self.steps >= max_steps)
        ended = met | truncated

        terminal = self._observe()
        shape = (2, self.n_envs)
        success = np.full(shape, np.nan)
        success[:, ended] = met[ended]
        observations = terminal.copy()
        for index in np.flatnonzero(ended):
            self._start_episode(int(index), None, observations)
        return BatchedStep(
            observations=self._per_agent(observations),
            present=np.ones(shape, dtype=bool),
            rewards=rewards.T.astype(np.float32),
            terminated=np.broadcast_to(met, shape).copy(),
            truncated=np.broadcast_to(truncated, shape).copy(),
            step_present=np.broadcast_to(~ended, shape).copy(),
            observed_alive=np.ones(shape, dtype=bool),
            new_life=np.zeros(shape, dtype=bool),
            success=success,
            terminal_observations=self._per_agent(terminal),
            episode_ended=ended,
        )

    def _observe(self) -> np.ndarray:
        """``(2, n_envs, width)``: each agent's observation, by its version's ``window_observations``."""
        rows = self.positions[..., 0, None] + _WINDOW[:, 0]
        cols = self.positions[..., 1, None] + _WINDOW[:, 1]
        walls = self.walls[np.arange(self.n_envs)[:, None, None], rows, cols]
        obs = type(self.envs[0]).window_observations(walls, self.positions, self.size)
        return obs.transpose(1, 0, 2).copy()

    def _per_agent(self, stacked: np.ndarray) -> dict[str, np.ndarray]:
        return {agent: stacked[index] for index, agent in enumerate(self.possible_agents)}
