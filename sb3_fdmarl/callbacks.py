"""Callbacks of the FD-MARL agents."""

from collections.abc import Callable

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_fdmarl.comm_a2c import CommA2C


class InfluenceRewardCallback(BaseCallback):
    """
    Add ``influence_coef * i_t`` to the communication rewards at rollout end and recompute the comm head's
    returns and advantages (SB3 does not recompute GAE after a callback). The env head's rewards, returns and
    advantages are left untouched.

    The influence is always estimated and logged (``comm/influence_mean``), also when the coefficient is 0,
    so the no-influence ablation reports how much its messages influence the partners.

    The team's stacked engine computes the influence of a whole group of agents in one call and hands each
    agent its own share through ``influence_source``.

    :param influence_source: returns the agent's precomputed influence rewards ``(n_steps, n_envs)``, or ``None``
        to let the agent compute them itself (:meth:`CommA2C.compute_influence_rewards`)
    :param verbose: SB3 verbosity
    """

    model: CommA2C

    def __init__(self, influence_source: Callable[[CommA2C], np.ndarray | None] | None = None, verbose: int = 0):
        super().__init__(verbose)
        self.influence_source = influence_source

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        if self.model.comm_dim == 0:
            return
        influence = self.influence_source(self.model) if self.influence_source is not None else None
        if influence is None:
            influence = self.model.compute_influence_rewards()
        self.model.apply_influence_rewards(influence)
