"""What an agent logs at each update: its loss terms, channel diagnostics, explained variances, stds, MOC losses and,
with differentially private messages, their epsilons."""

from typing import Any

import torch as th

from sb3_fdmarl.comm_batches import MocStats, explained_variance_or_nan


def record_update(agent: Any, terms: dict[str, float], moc: MocStats | None) -> None:
    """
    Count one update of ``agent`` and log it in its own logger.

    :param agent: the ``CommA2C`` agent that was updated
    :param terms: the loss terms of the update
    :param moc: the MOC's update statistics (``None``: no MOC update)
    """
    buffer = agent.rollout_buffer
    active = buffer.active > 0
    agent._n_updates += 1
    agent.logger.record("train/n_updates", agent._n_updates, exclude="tensorboard")
    for name, value in terms.items():
        agent.logger.record(f"train/{name}", value)
    if hasattr(agent.policy, "log_std"):
        agent.logger.record("train/std", th.exp(agent.policy.log_std).mean().item())
    if agent.channel_diagnostics_due:  # statistics of the whole buffer: only for updates whose logs are dumped
        agent.logger.record(
            "train/explained_variance", explained_variance_or_nan(buffer.values[active], buffer.returns[active])
        )
        if agent.comm_dim > 0:
            comm_explained_var = explained_variance_or_nan(buffer.comm_values[active], buffer.comm_returns[active])
            agent.logger.record("train/comm_explained_variance", comm_explained_var)
        if agent.message_mechanism is not None:  # an accountant's call per dumped log
            mechanism = agent.message_mechanism
            agent.logger.record("privacy/messages_sent", mechanism.messages_sent)
            agent.logger.record("privacy/epsilon_per_episode", mechanism.epsilon_per_episode())
            agent.logger.record("privacy/epsilon_lifetime", mechanism.epsilon_lifetime())
    if agent.comm_dim > 0:
        agent.logger.record("train/comm_std", th.exp(agent.policy.comm_log_std).mean().item())
    if moc is not None:
        agent.logger.record("train/moc_loss", moc.loss)
        agent.logger.record("train/moc_information_gain", moc.marginal_nll - moc.loss)
