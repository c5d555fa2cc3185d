"""Native batched stepping of :class:`~sb3_fdmarl.envs.traffic_junction.v0.TrafficJunctionEnv` copies.

The state of every copy lives in ``(n_envs, n_cars)`` arrays, and each copy's own state attributes (``alive``,
``route_id``, ``route_pos``, ...) are bound to its row, so ``copy.render()`` and the copy's methods see the
current state. The only per-copy Python work left per step is what has to be per copy: the arrival draws from
each copy's own generator (in the order the copy's ``step`` draws them), its arrival rate and its counters.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sb3_fdmarl.envs.batched import BatchedParallelEnv, BatchedReset, BatchedStep
from sb3_fdmarl.envs.traffic_junction.rules import COLLISION_PENALTY, GAS, TIME_PENALTY, TrafficJunctionCopy

_STATE = ("alive", "route_id", "route_pos", "steps_on_road", "last_action", "collided", "arrived")


class BatchedTrafficJunction(BatchedParallelEnv):
    """
    ``n_envs`` Traffic Junction copies stepped together; gives the trajectory of
    :class:`~sb3_fdmarl.envs.batched.ParallelEnvCopies` over the same copies.

    Each step reads every copy's ``arrival_rate`` and draws from its ``np_random``; it keeps ``t``, ``total_steps`` and
    ``had_collision`` of every copy up to date, and each reset goes through the copy's own curriculum update.
    Step the copies only through this object once it is reset (``copy.reset()`` would unbind its state).

    :param copies: Traffic Junction envs of one class, difficulty and vision (``max_steps`` may differ)
    :param occupied_entries_block: no arrival onto an entry cell that an alive car occupies (version 0);
        ``False`` for version 1, which places the new car there all the same
    """

    def __init__(self, copies: Sequence[TrafficJunctionCopy], occupied_entries_block: bool = True):
        super().__init__(copies)
        self.envs: list[TrafficJunctionCopy] = list(copies)
        self.occupied_entries_block = occupied_entries_block
        env = self.envs[0]
        for other in self.envs:
            same_layout = (other.difficulty, other.vision) == (env.difficulty, env.vision)
            if not isinstance(env, TrafficJunctionCopy) or type(other) is not type(env) or not same_layout:
                raise ValueError("batched Traffic Junction copies must share one env class, difficulty and vision")
        n_envs, n_cars = self.n_envs, env.n_cars
        self._route_cells, self._route_len = env.route_cells, env.route_len
        self._entry_cells = env.entry_cells
        self._single_route_entries = env.single_route_entries  # picks stay 0, as the copy's
        self._entry_routes = np.zeros((len(env.entry_routes), env.entry_n_routes.max()), dtype=np.int64)
        for entry, routes in enumerate(env.entry_routes):
            self._entry_routes[entry, : len(routes)] = routes
        self._route_scale = max(env.n_routes - 1, 1)
        self._max_steps = np.array([copy.max_steps for copy in self.envs])

        # observation tables: flat obs index of each window cell's word one-hot and car count, padded cell index
        v, size, stride = env.vision, env.size, env.n_words + 1
        self._obs_dim = 2 + env.window_size * stride
        self._onehot_idx = 2 + np.arange(env.window_size) * stride + env.window_words
        self._count_idx = 2 + np.arange(env.window_size) * stride + env.n_words
        rows, cols = np.divmod(np.arange(size * size), size)
        self._padded_cell = (rows + v) * env.padded_shape[1] + cols + v
        self._window_idx = env.window_idx
        self._padded_area = env.padded_shape[0] * env.padded_shape[1]

        self.alive = np.zeros((n_envs, n_cars), dtype=bool)
        self.route_id = np.full((n_envs, n_cars), -1, dtype=np.int64)
        self.route_pos = np.zeros((n_envs, n_cars), dtype=np.int64)
        self.steps_on_road = np.zeros((n_envs, n_cars), dtype=np.int64)
        self.last_action = np.zeros((n_envs, n_cars), dtype=np.int64)
        self.collided = np.zeros((n_envs, n_cars), dtype=bool)
        self.arrived = np.zeros((n_envs, n_cars), dtype=bool)
        self.had_collision = np.zeros(n_envs, dtype=bool)
        self.t = np.zeros(n_envs, dtype=np.int64)
        self._draws = np.zeros((n_envs, len(env.entry_routes)))
        self._picks = np.zeros((n_envs, len(env.entry_routes)), dtype=np.int64)
        self._rates = np.zeros(n_envs)

    def reset(self, seed: int | None = None) -> BatchedReset:
        for index, copy in enumerate(self.envs):
            for name in _STATE:
                setattr(copy, name, getattr(self, name)[index])
            self._start_episode(index, None if seed is None else seed + index)
        observations = np.zeros((len(self.possible_agents), self.n_envs, self._obs_dim), dtype=np.float32)
        return BatchedReset(self._per_agent(observations), self.alive.T.copy())

    def _start_episode(self, index: int, seed: int | None) -> None:
        """What ``copy.reset(seed)`` does, on the shared state (a new episode has no car on the grid)."""
        copy = self.envs[index]
        if seed is not None:
            copy.np_random = np.random.default_rng(seed)
        copy.update_curriculum()
        self.alive[index] = self.collided[index] = self.arrived[index] = False
        self.route_id[index] = -1
        self.route_pos[index] = self.steps_on_road[index] = self.last_action[index] = 0
        self.had_collision[index], self.t[index] = False, 0
        copy.had_collision, copy.t = False, 0
        copy.agents = copy.possible_agents[:]

    def step(self, actions: dict[str, np.ndarray]) -> BatchedStep:
        act = np.stack([np.asarray(actions[agent]).reshape(self.n_envs) for agent in self.possible_agents], axis=1)
        act = act.astype(np.int64)
        acting = self.alive.copy()
        np.copyto(self.last_action, act, where=acting)
        self.steps_on_road += acting
        gas = acting & (act == GAS)
        self.route_pos += gas
        left = gas & (self.route_pos >= self._route_len[np.maximum(self.route_id, 0)])
        self.alive[left] = False
        self.route_id[left], self.route_pos[left] = -1, 0
        self._draw_arrivals()
        self._arrive()

        env_index, slot = np.nonzero(self.alive)
        padded = self._padded_cell[self._car_cells()[env_index, slot]]
        counts = np.bincount(env_index * self._padded_area + padded, minlength=self.n_envs * self._padded_area)
        counts = counts.reshape(self.n_envs, self._padded_area)
        self.collided[:] = False
        self.collided[env_index, slot] = counts[env_index, padded] > 1
        new_collision = self.collided.any(axis=1) & ~self.had_collision
        self.had_collision |= new_collision
        for index in np.flatnonzero(new_collision):
            self.envs[index].had_collision = True
        rewards = np.where(self.alive, TIME_PENALTY * self.steps_on_road + COLLISION_PENALTY * self.collided, 0.0)

        self.t += 1
        done = self.t >= self._max_steps
        terminal = self._observe(env_index, slot, counts)
        shape = (len(self.possible_agents), self.n_envs)
        success = np.full(shape, np.nan)
        success[:, done] = np.where(self.had_collision[done], 0.0, 1.0)
        alive = self.alive.T.copy()
        step_present = alive & ~done
        new_life = self.arrived.T.copy()
        for index in np.flatnonzero(done):
            self._start_episode(int(index), None)
        observations = terminal.copy()
        observations[:, done] = 0.0
        return BatchedStep(
            observations=self._per_agent(observations),
            present=self.alive.T.copy(),
            rewards=rewards.T.astype(np.float32),
            terminated=np.zeros(shape, dtype=bool),
            truncated=np.broadcast_to(done, shape).copy(),
            step_present=step_present,
            observed_alive=alive,
            new_life=new_life,
            success=success,
            terminal_observations=self._per_agent(terminal),
            episode_ended=done,
        )

    def _draw_arrivals(self) -> None:
        """Each copy's arrival draws (as its own ``_arrive`` makes them), rate and step counters."""
        draws, picks, rates, t = self._draws, self._picks, self._rates, self.t.tolist()
        for index, copy in enumerate(self.envs):
            rng = copy.np_random
            rng.random(out=draws[index])
            if not self._single_route_entries:
                picks[index] = rng.integers(copy.entry_n_routes)
            rates[index] = copy.arrival_rate
            copy.t = t[index] + 1
            copy.total_steps += 1

    def _arrive(self) -> None:
        """The k-th entry (in entry order) that gets a car takes the k-th lowest free slot, while slots last."""
        want = self._draws < self._rates[:, None]
        if self.occupied_entries_block:
            on_entry = (self._car_cells()[:, :, None] == self._entry_cells) & self.alive[:, :, None]
            want &= ~on_entry.any(axis=1)
        rank = np.cumsum(want, axis=1) - 1
        take = want & (rank < (~self.alive).sum(axis=1, keepdims=True))
        env_index, entry = np.nonzero(take)
        free_first = np.argsort(self.alive, axis=1, kind="stable")
        slot = free_first[env_index, rank[env_index, entry]]
        self.arrived[:] = False
        self.arrived[env_index, slot] = self.alive[env_index, slot] = True
        self.route_id[env_index, slot] = self._entry_routes[entry, self._picks[env_index, entry]]
        self.route_pos[env_index, slot] = self.steps_on_road[env_index, slot] = self.last_action[env_index, slot] = 0

    def _car_cells(self) -> np.ndarray:
        return self._route_cells[np.maximum(self.route_id, 0), self.route_pos]

    def _observe(self, env_index: np.ndarray, slot: np.ndarray, counts: np.ndarray) -> np.ndarray:
        """``(n_cars, n_envs, obs_dim)`` observations of the alive cars ``(env_index, slot)``; zeros elsewhere."""
        obs = np.zeros((len(self.possible_agents), self.n_envs, self._obs_dim), dtype=np.float32)
        if slot.size:
            cells = self._car_cells()[env_index, slot]
            rows = (slot * self.n_envs + env_index)[:, None]
            flat = obs.reshape(-1, self._obs_dim)
            flat[rows, self._onehot_idx[cells]] = 1.0
            flat[rows, self._count_idx] = counts[env_index[:, None], self._window_idx[cells]]
            flat[rows[:, 0], 0] = self.last_action[env_index, slot]
            flat[rows[:, 0], 1] = self.route_id[env_index, slot] / self._route_scale
        return obs

    def _per_agent(self, stacked: np.ndarray) -> dict[str, np.ndarray]:
        return {agent: stacked[index] for index, agent in enumerate(self.possible_agents)}
