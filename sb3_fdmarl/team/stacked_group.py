"""A group of agents with one architecture, run as batched calls over their own parameters.

Agents whose policies and training settings are the same (:func:`~sb3_fdmarl.team.stacked_networks.stack_key`) form a
group. Each batched call stacks the agents' own weights along a leading agent axis
(:class:`~sb3_fdmarl.team.stacked_layers.StackedSequential`, in :mod:`~sb3_fdmarl.team.stacked_networks`), so one call does the
rollout decision of every agent, one the values, one the counterfactual influence, one backward the A2C and
message losses and one the MOC losses. What stays per agent: the parameters themselves (in the agent's own
policy, so ``team.agents[id]`` always holds its current weights), its optimizers and their state, its
gradient-norm clip (over its own parameters only), its learning-rate and influence-coefficient schedules,
its buffer and its logger. The clips and optimizer steps themselves run as a few multi-tensor calls for the
whole group (:mod:`~sb3_fdmarl.team.group_optim`), with each agent's state kept in its own optimizer. The losses
are in :mod:`~sb3_fdmarl.team.stacked_losses`, the influence estimate in :mod:`~sb3_fdmarl.team.stacked_influence`.
"""

import numpy as np
import torch as th

from sb3_fdmarl.buffers import CommRolloutBuffer
from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.comm_batches import MocBatch, MocStats
from sb3_fdmarl.learning_aids import marginal_gaussian_nll
from sb3_fdmarl.moc import masked_gaussian_nll
from sb3_fdmarl.team.group_optim import GroupOptimizerStep, clip_grad_norms_
from sb3_fdmarl.team.row_buckets import bucket_weights, gather_rows, row_buckets
from sb3_fdmarl.team.stacked_influence import group_influence
from sb3_fdmarl.team.stacked_losses import group_policy_losses
from sb3_fdmarl.team.stacked_networks import MASKED_LOGIT, TRAINING_SETTINGS, GroupDecision, StackedNetworks, stack_key

__all__ = ["MASKED_LOGIT", "TRAINING_SETTINGS", "GroupDecision", "StackedGroup", "StackedNetworks", "stack_key"]


class StackedGroup(StackedNetworks):
    """
    Agents of one :func:`~sb3_fdmarl.team.stacked_networks.stack_key`, run and trained as batched calls over their
    own parameters.

    :param agents: the group's agents, in a fixed order (the agent axis)
    """

    def __init__(self, agents: list[CommA2C]):
        super().__init__(agents)
        self._policy_parameters = [agent.policy.policy_parameters() for agent in agents]
        self._optimizer_steps: dict[str, GroupOptimizerStep] = {}
        self._moc_batches: list[MocBatch | None] | None = None  # this rollout's, built with the influence batches
        self._moc_batch_buffers: list[CommRolloutBuffer] = []  # the buffers they were built from

    def start_rollout(self) -> None:
        """:meth:`StackedNetworks.start_rollout`, and the previous rollout's MOC batches dropped."""
        super().start_rollout()
        self._moc_batches = None

    def _optimizer_step(self, attribute: str) -> GroupOptimizerStep:
        """The group step over the agents' current ``policy.<attribute>`` optimizers (rebuilt if one was replaced)."""
        optimizers = [getattr(agent.policy, attribute) for agent in self.agents]
        step = self._optimizer_steps.get(attribute)
        if step is None or any(mine is not theirs for mine, theirs in zip(step.optimizers, optimizers, strict=True)):
            step = self._optimizer_steps[attribute] = GroupOptimizerStep(optimizers)
        return step

    # ---------------------------------------------------------------- influence
    def influence(self) -> list[np.ndarray]:
        """
        Every agent's influence rewards ``(n_steps, n_envs)`` for the rollout in its buffer, as
        :meth:`CommA2C.compute_influence_rewards` computes them, in batched calls
        (:func:`~sb3_fdmarl.team.stacked_influence.group_influence`). The agents' MOC batches are built in the same
        pass over their buffers and kept for :meth:`train`.
        """
        due = [agent.influence_due() for agent in self.agents]
        self._moc_batches = None
        if not any(due):  # nothing uses it (influence_log_interval): no estimate, no MOC batches
            return [np.zeros_like(agent.rollout_buffer.rewards) for agent in self.agents]
        if not self.stacks_moc:  # the action influence: each agent's own estimate
            return [
                agent.compute_influence_rewards() if agent_due else np.zeros_like(agent.rollout_buffer.rewards)
                for agent, agent_due in zip(self.agents, due, strict=True)
            ]
        batches = [agent.rollout_batches() for agent in self.agents]
        self._moc_batches = [moc_batch if agent_due else None for (_, moc_batch), agent_due in zip(batches, due, strict=True)]
        self._moc_batch_buffers = [agent.rollout_buffer for agent in self.agents]
        return group_influence(self, [influence_batch for influence_batch, _ in batches])

    # -------------------------------------------------------------------- train
    def train(self) -> None:
        """One update of every agent, as :meth:`CommA2C.train` does it agent by agent."""
        # No set_training_mode(True): stacked architectures hold only linear layers and activations, which act
        # the same in both modes, and the switch visits every module of every agent.
        for agent in self.agents:
            agent._update_learning_rate(agent.policy.optimizer)
        moc_losses = self._train_mocs()
        terms = self._train_policies()
        for agent, agent_terms, moc_loss in zip(self.agents, terms, moc_losses, strict=True):
            agent.record_update(agent_terms, moc_loss)

    def _train_mocs(self) -> list[MocStats | None]:
        """
        One MOC update of every agent, as :meth:`CommA2C.train_moc`; only transitions with a received target enter
        the batched calls (the others have zero weight in the loss).
        """
        if not self.stacks_moc:
            return [agent.train_moc() for agent in self.agents]  # the action MOC, or none
        batches = self._moc_batches
        if batches is None or any(
            a.rollout_buffer is not b for a, b in zip(self.agents, self._moc_batch_buffers, strict=True)
        ):
            batches = [agent.moc_batch() if agent.influence_due() else None for agent in self.agents]
        self._moc_batches = None
        usable = [batch for batch in batches if batch is not None]
        losses: list[float | None] = [None] * self.n_agents
        if not usable:
            return [None] * self.n_agents
        empty = usable[0]._replace(target_mask=th.zeros_like(usable[0].target_mask))
        fields = [th.stack(field) for field in zip(*(batch or empty for batch in batches), strict=True)]
        buckets = row_buckets(fields[-1].sum(-1).numpy() > 0)
        rows = [[gather_rows(field, bucket) for field in fields] for bucket in buckets]
        for _ in range(self.agents[0].moc_gradient_steps):
            stacked = {"moc": self.nets["moc"].stack()}
            total = th.zeros(())
            for bucket, (features, own_messages, targets, target_mask) in zip(buckets, rows, strict=True):
                mean, std = self.moc(features, own_messages, bucket_weights(stacked, bucket)["moc"])
                bucket_losses = masked_gaussian_nll(mean, std, targets, target_mask, batch_dims=1)
                total = total + bucket_losses.sum()
                for k, value in zip(bucket.members.tolist(), bucket_losses.tolist(), strict=True):
                    losses[k] = value
            for parameter in self.nets["moc"].parameters():
                parameter.grad = None
            total.backward()
            self._optimizer_step("moc_optimizer").step([k for bucket in buckets for k in bucket.members.tolist()])
        marginal = marginal_gaussian_nll(fields[2], fields[3], batch_dims=1).tolist()
        return [
            None if loss is None or batch is None else MocStats(loss, base)
            for loss, base, batch in zip(losses, marginal, batches, strict=True)
        ]

    def _train_policies(self) -> list[dict[str, float]]:
        losses, terms, active_steps = self.policy_losses()
        for parameter in (p for parameters in self._policy_parameters for p in parameters):
            parameter.grad = None  # optimizer.zero_grad() of every agent
        if losses.requires_grad:  # False when no agent acted in this rollout
            losses.sum().backward()
        acted = [k for k, n_active in enumerate(active_steps.tolist()) if n_active > 0]
        clip_grad_norms_([self._policy_parameters[k] for k in acted], [self.agents[k].max_grad_norm for k in acted])
        self._optimizer_step("optimizer").step(acted)
        table = th.stack([term.detach() for term in terms.values()], dim=1).tolist()
        return [dict(zip(terms, row, strict=True)) for row in table]

    def policy_losses(self) -> tuple[th.Tensor, dict[str, th.Tensor], th.Tensor]:
        """
        Every agent's masked A2C loss on both heads over its own buffer, as :meth:`CommA2C.compute_loss`
        (:func:`~sb3_fdmarl.team.stacked_losses.group_policy_losses`).

        :return: the losses ``(N,)``, their terms (each ``(N,)``) and the number of active steps ``(N,)``
        """
        return group_policy_losses(self)
