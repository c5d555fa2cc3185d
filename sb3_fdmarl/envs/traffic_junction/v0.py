"""Traffic Junction (CommNet / IC3Net task) as a PettingZoo parallel environment.

Cars enter a grid of roads at entry points, each on a route fixed at arrival, and choose every step between
gas (0, advance one cell along the route) and brake (1). A car that steps past the last cell of its route
leaves the grid and its slot is recycled. Cars are never removed on collision: every car sharing a cell with
another one is fined -10 on every step the overlap lasts, and every car pays ``-0.01 * steps_on_road``
(the counter is 1 on the car's first action). Episodes last exactly ``max_steps`` steps; an episode is a
success when no collision happened in it.

Layouts (``difficulty``):

=========  ======  =====  =========  =======  ==============  ==================  =============
level      grid    cars   max steps  entries  routes (total)  roads               junctions
=========  ======  =====  =========  =======  ==============  ==================  =============
easy       7x7     5      20         2        1 (2)           one-way, 1 lane     1 (one cell)
medium     14x14   10     40         4        3 (12)          two-way, 2 lanes    1 (2x2)
hard       18x18   20     80         8        7 (56)          two-way, 2 lanes    4 (2x2 each)
=========  ======  =====  =========  =======  ==============  ==================  =============

Routes are built by rule: right-hand traffic, at each junction the car goes straight, turns right (one
junction cell) or turns left (three junction cells, onto the far lane); the first turn and, on hard, the
second turn are chosen from {straight, right, left}, later junctions are crossed straight, and a route ends
when it leaves the grid. Duplicates (a right turn that exits at once) are merged, which gives 7 routes per
entry on hard, of 9 to 27 cells.

Step order: every alive car acts (slot order; moves never interact); then, for each entry point, with
probability ``p`` a free slot (the lowest one) is revived at that entry on a uniformly random route of the
entry -- at most one car per entry per step, never more than N cars, and no arrival onto an entry cell that
an alive car occupies; then observations and rewards. IC3Net's ``_add_cars`` places a new car on its entry cell
even when it is occupied; :mod:`~sb3_fdmarl.envs.traffic_junction.v1` follows IC3Net (version 0 is kept to
reproduce earlier numbers).

Agents ``car_0 .. car_{N-1}`` stay in ``env.agents`` for the whole episode. A free (dead) slot observes
zeros, gets reward 0 and its action is ignored; an alive car without an action brakes. Every step's infos
give ``alive``, ``new_life`` (True on a car's first step: a slot freed by a car that left may be revived for a new
car in the same step), ``route_id`` (-1 when dead) and ``collision`` per car; the last step's infos also give
``success`` (1.0 / 0.0 for the episode) and ``is_success`` to every car.

Observation per car (flat float32): ``[last_action, route_id / (n_routes - 1)]`` followed, for each cell of
the ``(2 * vision + 1) ** 2`` window around the car (row-major), by a one-hot of the cell's location word
(one word per road cell plus one word for off-road / off-grid) and the number of alive cars in that cell.

Arrival-rate curriculum: ``p_arrive=(start, end)``; the rate starts at ``start``.

- ``env.unwrapped.set_training_progress(fraction)`` sets ``p = start + (end - start) * clip(fraction, 0, 1)``
  (fraction = share of training done; the learner calls it, e.g. from a callback);
- ``curriculum_steps=(s0, s1)`` lets the env drive the curriculum itself: at every reset the progress is
  ``(n - s0) / (s1 - s0)`` clipped to [0, 1], with ``n`` the number of ``step`` calls this env copy has
  made since construction (this overrides earlier ``set_training_progress`` calls);
- ``env.unwrapped.set_arrival_rate(p)`` sets the rate directly.

To evaluate at the final rate, build the env with ``p_arrive=(end, end)``.
"""

from __future__ import annotations

import colorsys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils import parallel_to_aec

from sb3_fdmarl.envs.traffic_junction.layouts import LAYOUTS, build_routes
from sb3_fdmarl.envs.traffic_junction.rules import BRAKE, COLLISION_PENALTY, GAS, TIME_PENALTY

if TYPE_CHECKING:
    from sb3_fdmarl.envs.batched import BatchedParallelEnv


def _validate_rate(p: float, name: str) -> float:
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"{name}={p!r} is not a probability: it must lie in [0, 1].")
    return float(p)


class TrafficJunctionEnv(ParallelEnv):
    """Traffic Junction with recycled car slots (see the module docstring for the rules).

    :param difficulty: ``"easy"``, ``"medium"`` or ``"hard"``.
    :param vision: radius of the observed window around a car (0 sees only its own cell; at most the grid size).
    :param p_arrive: ``(start, end)`` arrival probability per entry and step; ``None`` takes the level's default.
    :param curriculum_steps: ``(s0, s1)`` span, in this env copy's own ``step`` calls, over which the arrival rate
        rises from start to end (updated at every reset); ``None`` leaves the rate to ``set_training_progress``.
    :param max_steps: episode length; ``None`` takes the level's default.
    :param render_mode: ``None``, ``"ansi"`` or ``"rgb_array"``.
    """

    metadata: dict[str, Any] = {
        "name": "traffic_junction_v0",
        "render_modes": ["ansi", "rgb_array"],
        "is_parallelizable": True,
    }
    cell_pixels = 8

    def __init__(
        self,
        difficulty: str = "easy",
        vision: int = 0,
        p_arrive: tuple[float, float] | None = None,
        curriculum_steps: tuple[int, int] | None = None,
        max_steps: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        if difficulty not in LAYOUTS:
            raise ValueError(f"Unknown difficulty {difficulty!r}: allowed values are {sorted(LAYOUTS)}.")
        max_vision = LAYOUTS[difficulty].size  # a wider window sees nothing more, and its observation grows as vision**2
        if isinstance(vision, bool) or not isinstance(vision, (int, np.integer)) or not 0 <= vision <= max_vision:
            raise ValueError(f"vision={vision!r} must be an integer in [0, {max_vision}] (the grid size of {difficulty!r}).")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is not supported: use None or one of {self.metadata['render_modes']}."
            )
        layout = LAYOUTS[difficulty]
        start, end = layout.p_arrive if p_arrive is None else p_arrive
        self.p_start, self.p_end = _validate_rate(start, "p_arrive start"), _validate_rate(end, "p_arrive end")
        if self.p_start > self.p_end:
            raise ValueError(f"p_arrive={p_arrive!r}: the start rate must not exceed the end rate.")
        if curriculum_steps is not None and not 0 <= curriculum_steps[0] <= curriculum_steps[1]:
            raise ValueError(f"curriculum_steps={curriculum_steps!r} must be (s0, s1) with 0 <= s0 <= s1.")
        self.max_steps = layout.max_steps if max_steps is None else int(max_steps)
        if self.max_steps < 1:
            raise ValueError(f"max_steps={max_steps!r} must be a positive integer.")

        self.difficulty, self.vision, self.layout = difficulty, int(vision), layout
        self.curriculum_steps = curriculum_steps
        self.render_mode = render_mode
        self.size = layout.size
        self.n_cars = layout.n_cars
        self.arrival_rate = self.p_start
        self.total_steps = 0

        self.routes, route_entry = build_routes(layout)
        self.n_routes = len(self.routes)
        self.route_entry = np.array(route_entry)
        self.entry_routes = [np.flatnonzero(self.route_entry == e) for e in range(len(layout.entries))]
        self.entry_n_routes = np.array([len(routes) for routes in self.entry_routes])
        self.single_route_entries = bool((self.entry_n_routes == 1).all())
        self.entry_cells = np.array([r * self.size + c for (r, c), _ in layout.entries])
        self.route_len = np.array([len(r) for r in self.routes])
        self.route_cells = np.zeros((self.n_routes, self.route_len.max()), dtype=np.int64)
        for i, route in enumerate(self.routes):
            self.route_cells[i, : len(route)] = route[:, 0] * self.size + route[:, 1]
        self._build_observation_tables()

        self.possible_agents = [f"car_{i}" for i in range(self.n_cars)]
        self.agents: list[str] = []
        obs_dim = 2 + self.window_size * (self.n_words + 1)
        high = np.ones((self.window_size, self.n_words + 1), dtype=np.float32)
        high[:, -1] = self.n_cars
        high = np.concatenate([np.ones(2, dtype=np.float32), high.ravel()])
        self.observation_spaces = {
            agent: spaces.Box(low=0.0, high=high, shape=(obs_dim,), dtype=np.float32) for agent in self.possible_agents
        }
        self.action_spaces: dict[str, spaces.Discrete] = {agent: spaces.Discrete(2) for agent in self.possible_agents}
        self.np_random = np.random.default_rng()
        self._reset_state()

    def _build_observation_tables(self) -> None:
        """Location words of every cell and, per grid cell, the padded-grid indices of its vision window."""
        road = np.zeros((self.size, self.size), dtype=bool)
        road[list(self.layout.lane_rows), :] = True
        road[:, list(self.layout.lane_cols)] = True
        self.road = road
        self.n_words = int(road.sum()) + 1  # one word per road cell, the last word for off-road / off-grid
        words = np.full((self.size, self.size), self.n_words - 1, dtype=np.int64)
        words[road] = np.arange(self.n_words - 1)
        v = self.vision
        padded = np.pad(words, v, constant_values=self.n_words - 1)
        width = self.size + 2 * v
        rows, cols = np.divmod(np.arange(self.size * self.size), self.size)
        d_row, d_col = np.divmod(np.arange((2 * v + 1) ** 2), 2 * v + 1)
        self.window_idx = (rows[:, None] + d_row[None, :]) * width + cols[:, None] + d_col[None, :]
        self.window_words = padded.ravel()[self.window_idx]
        self.window_size = (2 * v + 1) ** 2
        self.padded_shape = (width, width)

    def _reset_state(self) -> None:
        self.alive = np.zeros(self.n_cars, dtype=bool)
        self.route_id = np.full(self.n_cars, -1, dtype=np.int64)
        self.route_pos = np.zeros(self.n_cars, dtype=np.int64)
        self.steps_on_road = np.zeros(self.n_cars, dtype=np.int64)
        self.last_action = np.zeros(self.n_cars, dtype=np.int64)
        self.collided = np.zeros(self.n_cars, dtype=bool)
        self.arrived = np.zeros(self.n_cars, dtype=bool)
        self.had_collision = False
        self.t = 0

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self.action_spaces[agent]

    def set_arrival_rate(self, p: float) -> None:
        """Set the arrival probability per entry and step.

        :param p: New probability, in [0, 1].
        """
        self.arrival_rate = _validate_rate(p, "p")

    def set_training_progress(self, fraction: float) -> None:
        """Move the arrival rate along the curriculum: ``start + (end - start) * clip(fraction, 0, 1)``.

        :param fraction: Share of training done (0 at the start, 1 at the end).
        """
        self.arrival_rate = self.p_start + (self.p_end - self.p_start) * float(np.clip(fraction, 0.0, 1.0))

    def update_curriculum(self) -> None:
        """With ``curriculum_steps``, set the rate from the number of steps this copy has made (called at reset)."""
        if self.curriculum_steps is not None:
            s0, s1 = self.curriculum_steps
            self.set_training_progress(1.0 if s1 == s0 else (self.total_steps - s0) / (s1 - s0))

    @classmethod
    def batched(cls, copies: Sequence[TrafficJunctionEnv]) -> BatchedParallelEnv:
        """
        All ``copies`` stepped in one NumPy call (:class:`~sb3_fdmarl.envs.traffic_junction.batched.BatchedTrafficJunction`).

        :param copies: envs of this class, one difficulty and one vision
        :return: their batched stepping
        """
        from sb3_fdmarl.envs.traffic_junction.batched import BatchedTrafficJunction

        return BatchedTrafficJunction(copies)

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        self.update_curriculum()
        self._reset_state()
        self.agents = self.possible_agents[:]
        return self._observations(), self._infos()

    def step(
        self, actions: dict[str, int]
    ) -> tuple[dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict[str, Any]]]:
        act = np.array([int(actions.get(agent, BRAKE)) for agent in self.possible_agents])
        acting = self.alive.copy()
        self.last_action[acting] = act[acting]
        self.steps_on_road[acting] += 1
        gas = acting & (act == GAS)
        self.route_pos[gas] += 1
        left = gas & (self.route_pos >= self.route_len[np.maximum(self.route_id, 0)])
        self.alive[left] = False
        self.route_id[left], self.route_pos[left] = -1, 0
        self._arrive()

        cells = self._car_cells()
        counts = np.bincount(cells[self.alive], minlength=self.size * self.size)
        self.collided = self.alive & (counts[cells] > 1)
        self.had_collision |= bool(self.collided.any())
        rewards = np.where(self.alive, TIME_PENALTY * self.steps_on_road + COLLISION_PENALTY * self.collided, 0.0)

        self.t += 1
        self.total_steps += 1
        done = self.t >= self.max_steps
        observations, infos = self._observations(), self._infos()
        if done:
            success = 0.0 if self.had_collision else 1.0
            for info in infos.values():
                info["success"], info["is_success"] = success, not self.had_collision
        reward_dict = {agent: float(r) for agent, r in zip(self.possible_agents, rewards, strict=True)}
        terminations = dict.fromkeys(self.agents, False)
        truncations = dict.fromkeys(self.agents, done)
        if done:
            self.agents = []
        return observations, reward_dict, terminations, truncations, infos

    def _arrive(self) -> None:
        """Revive at most one free slot per entry, with probability ``arrival_rate`` each."""
        self.arrived = np.zeros(self.n_cars, dtype=bool)
        draws = self.np_random.random(len(self.entry_routes))
        picks = self._pick_routes()
        occupied = np.isin(self.entry_cells, self._car_cells()[self.alive])
        free = list(np.flatnonzero(~self.alive))
        for entry in np.flatnonzero((draws < self.arrival_rate) & ~occupied):
            if not free:
                return
            slot = free.pop(0)
            self.arrived[slot] = True
            self.alive[slot], self.route_id[slot] = True, self.entry_routes[entry][picks[entry]]
            self.route_pos[slot] = self.steps_on_road[slot] = self.last_action[slot] = 0

    def _pick_routes(self) -> np.ndarray:
        """Each entry's route draw; where every entry has one route, the zeros an ``integers`` call would return."""
        if self.single_route_entries:
            return np.zeros(len(self.entry_routes), dtype=np.int64)  # integers(1) consumes no random bits either
        return self.np_random.integers(self.entry_n_routes)

    def _car_cells(self) -> np.ndarray:
        """Flat grid index of every slot's cell (meaningless for dead slots)."""
        return self.route_cells[np.maximum(self.route_id, 0), self.route_pos]

    def _observations(self) -> dict[str, np.ndarray]:
        obs = np.zeros((self.n_cars, self.observation_spaces[self.possible_agents[0]].shape[0]), dtype=np.float32)
        idx = np.flatnonzero(self.alive)
        if idx.size:
            cells = self._car_cells()
            padded_rows, padded_cols = np.divmod(cells[self.alive], self.size)
            padded_counts = np.bincount(
                (padded_rows + self.vision) * self.padded_shape[1] + padded_cols + self.vision,
                minlength=self.padded_shape[0] * self.padded_shape[1],
            )
            window = np.zeros((idx.size, self.window_size, self.n_words + 1), dtype=np.float32)
            words = self.window_words[cells[idx]]
            np.put_along_axis(window, words[..., None], 1.0, axis=2)
            window[..., -1] = padded_counts[self.window_idx[cells[idx]]]
            obs[idx, 0] = self.last_action[idx]
            obs[idx, 1] = self.route_id[idx] / max(self.n_routes - 1, 1)
            obs[idx, 2:] = window.reshape(idx.size, -1)
        return {agent: obs[i] for i, agent in enumerate(self.possible_agents)}

    def _infos(self) -> dict[str, dict[str, Any]]:
        return {
            agent: {
                "alive": bool(self.alive[i]),
                "new_life": bool(self.arrived[i]),
                "route_id": int(self.route_id[i]),
                "collision": bool(self.collided[i]),
            }
            for i, agent in enumerate(self.possible_agents)
        }

    def render(self) -> np.ndarray | str | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='ansi' or 'rgb_array'.")
            return None
        if self.render_mode == "ansi":
            return self._render_ansi()
        return self._render_rgb()

    def _render_ansi(self) -> str:
        grid = np.where(self.road, ".", " ").astype("<U1")
        cells = self._car_cells()
        for slot in np.flatnonzero(self.alive):
            row, col = divmod(int(cells[slot]), self.size)
            grid[row, col] = "X" if self.collided[slot] else np.base_repr(int(slot), 36).lower()
        header = f"t={self.t}/{self.max_steps} cars={int(self.alive.sum())} p={self.arrival_rate:.3f}"
        return "\n".join([header, *("".join(row) for row in grid)])

    def _render_rgb(self) -> np.ndarray:
        image = np.where(self.road[..., None], 200, 40).astype(np.uint8) * np.ones(3, dtype=np.uint8)
        image = np.repeat(np.repeat(image, self.cell_pixels, axis=0), self.cell_pixels, axis=1)
        cells, px, inset = self._car_cells(), self.cell_pixels, self.cell_pixels // 4
        for slot in np.flatnonzero(self.alive):
            row, col = divmod(int(cells[slot]), self.size)
            block = image[row * px : (row + 1) * px, col * px : (col + 1) * px]
            if self.collided[slot]:
                block[:] = (255, 0, 0)
            block[inset:-inset, inset:-inset] = self._route_colour(int(self.route_id[slot]))
        return image

    def _route_colour(self, route: int) -> np.ndarray:
        rgb = colorsys.hsv_to_rgb(route / self.n_routes, 0.8, 0.9)
        return (np.array(rgb) * 255).astype(np.uint8)


parallel_env = TrafficJunctionEnv


def env(**kwargs: Any) -> AECEnv:
    """AEC version of :class:`TrafficJunctionEnv` (same keyword arguments)."""
    return parallel_to_aec(TrafficJunctionEnv(**kwargs))
