"""
Federated grid-world "meet", version 2: the paper's protocol (FD-MARL Sec. V-D, Table V).

Same layouts, actions, rewards, distance reward, ``rewarded_agents`` and truncation after ``4 * size`` steps as
:mod:`~sb3_fdmarl.envs.grid_meet.v0` (this module subclasses it; v0 and v1 stay as they are), with the paper's
observation: "the observation is 3x3 grid centered on agents' positions", and nothing else.

Observation: 18 values in {0, 1}, the agent's 3x3 window (row-major, the agent in the middle) twice: first the walls
(out of bounds counts as wall), then the partner (1 on the partner's cell when it is inside the window). No absolute
position: an agent knows where it is only through what it has seen and done, and where its partner is only through
its messages.

What the paper leaves open and what this version chooses:

- how the window shows the partner: a second channel of the window (the paper draws one grid);
- FedRL's rewards (Zhuo et al. 2019): v0's -1 per step, -10 for bumping into a wall or the border (no move), +50 to
  both on meeting, and with ``distance_reward=True`` ``size / max(d, 1)`` per step (the paper's ``r_d = c / md``
  with ``c = size``), ``d`` the Manhattan distance;
- the meeting rule (Manhattan distance <= 1 ends the episode with success), so the partner appears in the window
  only on its four diagonal cells, the one position at distance 2 an agent can see;
- the episode length: ``4 * size`` steps;
- the layouts: cells are walls with probability ``wall_prob`` (0.1), resampled at each reset, both agents in one
  connected region and more than one cell apart.

Infos of the last step as v0's: ``success``, ``optimal_steps`` (the shortest meeting time, by BFS) and, on success,
``trajectory_difference`` = steps taken - ``optimal_steps``.
"""

from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo.utils import parallel_to_aec

from sb3_fdmarl.argument_checks import check_flag
from sb3_fdmarl.envs.grid_meet.v0 import GridMeetEnv

WINDOW_CELLS = 9


class GridMeetV2Env(GridMeetEnv):
    """
    Grid-world meeting task at the paper's protocol (a 3x3 window, no position); see the module docstring.

    :param size: side of the grid (8, 16 or 32)
    :param distance_reward: add ``size / max(d, 1)`` to each rewarded agent's reward at every step
    :param rewarded_agents: ``"both"`` or ``"alpha"`` (beta's env reward is always 0)
    :param wall_prob: probability that a cell is a wall, in [0, 0.5)
    :param render_mode: ``None``, ``"rgb_array"`` or ``"ansi"``
    """

    metadata: dict[str, Any] = {**GridMeetEnv.metadata, "name": "grid_meet_v2"}
    batches_natively: ClassVar[bool] = True

    def __init__(
        self,
        size: int = 8,
        distance_reward: bool = False,
        rewarded_agents: str = "both",
        wall_prob: float = 0.1,
        render_mode: str | None = None,
    ):
        super().__init__(size, check_flag("distance_reward", distance_reward), rewarded_agents, wall_prob, render_mode)
        self._observation_space = spaces.Box(0.0, 1.0, (2 * WINDOW_CELLS,), dtype=np.float32)

    @staticmethod
    def window_observations(walls: np.ndarray, positions: np.ndarray, size: int) -> np.ndarray:
        """
        Each agent's wall window and partner window.

        :param walls: ``(n, 2, 9)`` each agent's 3x3 wall window, row-major
        :param positions: ``(n, 2, 2)`` both agents' (row, col)
        :param size: side of the grid
        :return: ``(n, 2, 18)`` float32 observations
        """
        offset = positions[:, ::-1] - positions + 1  # the partner's cell in each agent's window, (0, 0) top left
        visible = ((offset >= 0) & (offset <= 2)).all(axis=-1)
        partner = np.zeros(walls.shape, dtype=np.float32)
        cell = np.where(visible, offset[..., 0] * 3 + offset[..., 1], 0)
        np.put_along_axis(partner, cell[..., None], visible[..., None].astype(np.float32), axis=-1)
        return np.concatenate([walls, partner], axis=-1).astype(np.float32)


def parallel_env(
    size: int = 8,
    distance_reward: bool = False,
    rewarded_agents: str = "both",
    wall_prob: float = 0.1,
    render_mode: str | None = None,
) -> GridMeetV2Env:
    """Grid-world meeting task at the paper's protocol, as a PettingZoo ``ParallelEnv``; see the module docstring."""
    return GridMeetV2Env(size, distance_reward, rewarded_agents, wall_prob, render_mode)


def env(**kwargs: Any):
    """AEC version of :func:`parallel_env`."""
    return parallel_to_aec(parallel_env(**kwargs))
