"""Callbacks of the FD-MARL agents."""

from stable_baselines3.common.callbacks import BaseCallback

from sb3_fdmarl.comm_a2c import CommA2C


class InfluenceRewardCallback(BaseCallback):
    """
    Add ``influence_coef * i_t`` to the communication rewards at rollout end and recompute the comm head's
    returns and advantages (SB3 does not recompute GAE after a callback). The env head's rewards, returns and
    advantages are left untouched.

    The influence is always estimated and logged (``comm/influence_mean``), also when the coefficient is 0,
    so the no-influence ablation reports how much its messages influence the partners.
    """

    model: CommA2C

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        buffer = self.model.rollout_buffer
        if self.model.comm_dim == 0:
            return
        influence = self.model.compute_influence_rewards()
        coef = self.model.current_influence_coef()
        buffer.influence_rewards = influence.astype(buffer.comm_rewards.dtype)
        buffer.comm_rewards = buffer.comm_rewards + coef * buffer.influence_rewards
        buffer.compute_comm_returns_and_advantage()
        active = buffer.active > 0
        self.logger.record("comm/influence_mean", float(influence[active].mean()) if active.any() else 0.0)
        self.logger.record("comm/influence_coef", coef)
