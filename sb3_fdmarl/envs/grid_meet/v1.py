"""
Federated grid-world "meet", version 1: a deadline at the shortest meeting time plus a slack.

Same layouts, observations, actions and rewards as :mod:`~sb3_fdmarl.envs.grid_meet.v0` (this module
subclasses it; v0 stays the paper's protocol), with two changes:

- **Deadline.** Each episode is truncated after ``optimal_steps + slack`` steps, where ``optimal_steps`` is the
  shortest meeting time of the layout (BFS, :func:`~sb3_fdmarl.envs.grid_meet.rules.shortest_meeting_time`). v0's
  ``4 * size`` steps leave time to meet by a fixed convention (both walk to the centre); with a tight deadline an
  agent must know where its partner is, and only a message can tell it.
- **Distance reward.** ``distance_reward="potential"`` adds ``distance_scale * (d_t - d_{t+1})`` to each rewarded
  agent at every step, with ``d`` the Manhattan distance between the agents: potential-based shaping
  (Ng, Harada and Russell 1999, "Policy invariance under reward transformations", with potential
  ``-distance_scale * d`` and no discount), which sums to ``distance_scale * (d_0 - d_T)`` over an episode and
  does not pay for hovering next to the partner. ``"paper"`` (or ``True``) is v0's ``size / max(d, 1)``;
  ``None`` (or ``False``, the default) adds nothing.

Default slack: ``DEFAULT_SLACK = 2``, chosen from the scripted references of ``benchmarks/references/grid_meet_references.py``
(``benchmarks/results/grid_meet_references.json``; success rate in %, 1000 layouts per cell, seeds 0..999, the
same layouts for every slack). "Informed" agents walk towards the partner's position known one step late (what a
perfect channel carries) and see walls only through their own 3x3 window, without or with a memory of the walls
they saw; go-to-centre agents walk to the centre cell without messages; the map-known row sees the whole map and
bounds any meet-at-the-centre convention from above.

==================================  =====  =====  =====  =====  =====
8x8, slack                              0      1      2      3      4
==================================  =====  =====  =====  =====  =====
informed, greedy (memoryless)        50.2   87.5   93.7   95.3   95.9
informed, walls remembered           51.1   88.7   96.3   98.2   98.5
go-to-centre (no messages)           29.1   51.1   71.4   82.2   88.1
go-to-centre, map known (bound)      29.6   52.8   75.2   88.1   95.4
uniform random                        3.7    7.3    9.4   12.1   13.5
==================================  =====  =====  =====  =====  =====

==================================  =====  =====  =====  =====  =====
16x16, slack                            0      1      2      3      4
==================================  =====  =====  =====  =====  =====
informed, greedy (memoryless)        48.1   83.8   90.7   92.3   93.0
informed, walls remembered           48.8   85.7   95.1   96.4   97.6
go-to-centre (no messages)           12.5   24.6   36.0   47.9   57.5
go-to-centre, map known (bound)      15.0   28.6   41.5   54.2   65.4
uniform random                        1.2    1.7    3.5    3.4    3.3
==================================  =====  =====  =====  =====  =====

Slack 2 is the smallest slack at which an informed reference (with wall memory) succeeds in >= 95 % on both sizes
(96.3 and 95.1; the memoryless one 93.7 and 90.7), while go-to-centre falls to 71.4 and 36.0 (map-known bound
75.2 and 41.5). At slack 0 or 1 even the informed agents stay below 89 %; at slack 3 and 4 go-to-centre comes
within 16 and 10 points of the informed reference on 8x8.

A fixed layout can be given at reset: ``env.reset(options={"layout": (free, alpha, beta)})`` with ``free`` a
``(size, size)`` boolean array of free cells and ``alpha`` / ``beta`` the start cells (free, connected, more than
one cell apart). Infos of the last step add ``deadline`` (``optimal_steps + slack``) to v0's.
"""

from typing import Any, ClassVar

import numpy as np
from pettingzoo.utils import parallel_to_aec

from sb3_fdmarl.envs.grid_meet.rules import AGENTS, bfs_distances, shortest_meeting_time
from sb3_fdmarl.envs.grid_meet.v0 import GridMeetEnv

DEFAULT_SLACK = 2
DISTANCE_REWARDS = (None, "paper", "potential")


def _distance_reward_mode(distance_reward: Any) -> str | None:
    if distance_reward is True:
        return "paper"
    if distance_reward is False or distance_reward is None:
        return None
    if isinstance(distance_reward, str) and distance_reward in DISTANCE_REWARDS:
        return distance_reward
    raise ValueError(f"distance_reward must be one of None, False, True, 'paper', 'potential', got {distance_reward!r}")


class GridMeetV1Env(GridMeetEnv):
    """
    Grid-world meeting task with a deadline of ``optimal_steps + slack`` steps; see the module docstring.

    :param size: side of the grid (8, 16 or 32)
    :param distance_reward: ``None`` / ``False`` (no distance reward), ``"paper"`` / ``True`` (v0's
        ``size / max(d, 1)``) or ``"potential"`` (``distance_scale * (d_t - d_{t+1})``)
    :param rewarded_agents: ``"both"`` or ``"alpha"`` (beta's env reward, shaping included, is always 0)
    :param wall_prob: probability that a cell is a wall
    :param slack: steps allowed beyond the shortest meeting time (``>= 0``)
    :param distance_scale: scale of the ``"potential"`` shaping (``>= 0``)
    :param render_mode: ``None``, ``"rgb_array"`` or ``"ansi"``
    """

    metadata: dict[str, Any] = {**GridMeetEnv.metadata, "name": "grid_meet_v1"}
    batches_natively: ClassVar[bool] = True

    def __init__(
        self,
        size: int = 8,
        distance_reward: str | bool | None = None,
        rewarded_agents: str = "both",
        wall_prob: float = 0.1,
        slack: int = DEFAULT_SLACK,
        distance_scale: float = 1.0,
        render_mode: str | None = None,
    ):
        mode = _distance_reward_mode(distance_reward)
        if isinstance(slack, bool) or not isinstance(slack, (int, np.integer)) or slack < 0:
            raise ValueError(f"slack must be an integer >= 0, got {slack!r}")
        if isinstance(distance_scale, bool) or not isinstance(distance_scale, (int, float)) or not distance_scale >= 0:
            raise ValueError(f"distance_scale must be a number >= 0, got {distance_scale!r}")
        # v0's step adds size / d whenever its ``distance_reward`` flag is set: only in the "paper" mode
        super().__init__(size, mode == "paper", rewarded_agents, wall_prob, render_mode)
        self.distance_reward_mode = mode
        self.slack = int(slack)
        self.distance_scale = float(distance_scale)
        self._layout_option: tuple[np.ndarray, tuple[int, int], tuple[int, int]] | None = None

    def shaping_scale(self) -> float:
        """``distance_scale`` in the ``"potential"`` mode, else 0."""
        return self.distance_scale if self.distance_reward_mode == "potential" else 0.0

    def _sample_layout(self) -> None:
        if self._layout_option is None:
            super()._sample_layout()
            return
        free, alpha, beta = self._layout_option
        reachable = bfs_distances(free, alpha)[beta] >= 0
        if not (free[alpha] and free[beta] and reachable and abs(alpha[0] - beta[0]) + abs(alpha[1] - beta[1]) > 1):
            raise ValueError(f"layout: alpha {alpha} and beta {beta} must be free, connected and more than one cell apart")
        self.free = free.copy()
        self.positions = np.array([alpha, beta], dtype=np.int64)
        self.optimal_steps = shortest_meeting_time(self.free, alpha, beta)

    def _read_layout_option(self, options: dict | None) -> None:
        self._layout_option = None
        if options is None or options.get("layout") is None:
            return
        free, alpha, beta = options["layout"]
        free = np.asarray(free, dtype=bool)
        if free.shape != (self.size, self.size):
            raise ValueError(f"layout: free must have shape {(self.size, self.size)}, got {free.shape}")
        cells = []
        for name, cell in (("alpha", alpha), ("beta", beta)):
            row, col = (int(value) for value in cell)
            if not (0 <= row < self.size and 0 <= col < self.size):
                raise ValueError(f"layout: {name} {tuple(cell)} is outside the {self.size}x{self.size} grid")
            cells.append((row, col))
        self._layout_option = (free, cells[0], cells[1])

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict[str, Any], dict[str, dict]]:
        self._read_layout_option(options)
        observations, infos = super().reset(seed=seed, options=options)
        self.max_steps = self.optimal_steps + self.slack
        return observations, infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        distance_before = self._manhattan()
        observations, rewards, terminations, truncations, infos = super().step(actions)
        if scale := self.shaping_scale():  # one rule for this step and the batched one
            shaping = scale * (distance_before - self._manhattan())
            for agent in AGENTS:
                if self.rewarded_agents == "both" or agent == "alpha":
                    rewards[agent] += shaping
        if not self.agents:
            for agent in AGENTS:
                infos[agent]["deadline"] = float(self.max_steps)
        return observations, rewards, terminations, truncations, infos


def parallel_env(
    size: int = 8,
    distance_reward: str | bool | None = None,
    rewarded_agents: str = "both",
    wall_prob: float = 0.1,
    slack: int = DEFAULT_SLACK,
    distance_scale: float = 1.0,
    render_mode: str | None = None,
) -> GridMeetV1Env:
    """Grid-world meeting task with a deadline, as a PettingZoo ``ParallelEnv``; see the module docstring."""
    return GridMeetV1Env(size, distance_reward, rewarded_agents, wall_prob, slack, distance_scale, render_mode)


def env(**kwargs: Any):
    """AEC version of :func:`parallel_env`."""
    return parallel_to_aec(parallel_env(**kwargs))
