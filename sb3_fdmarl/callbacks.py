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

    The influence is estimated and logged (``comm/influence_mean``) when a loss uses it, and as a diagnostic on every
    ``influence_log_interval``-th update of an agent that does not use it (:meth:`CommA2C.influence_due`); on the
    other rollouts nothing is estimated and the comm returns are the env reward's.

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
        if self.model.comm_dim == 0 or not self.model.influence_due():
            return
        influence = self.influence_source(self.model) if self.influence_source is not None else None
        if influence is None:
            influence = self.model.compute_influence_rewards()
        self.model.apply_influence_rewards(influence)
