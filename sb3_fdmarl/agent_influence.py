"""
One agent's influence rewards and MOC updates from its own policy, rollout buffer and MOC: the counterfactual
messages it draws, the estimate of its ``influence_target`` (eq. (2) of the paper in :mod:`.influence`, the action
influence in :mod:`.action_influence`) and the MOC's training batch and steps.
"""

from typing import Any, NamedTuple

import numpy as np
import torch as th

from sb3_fdmarl.action_influence import action_influence, action_moc_nll
from sb3_fdmarl.buffers import CommRolloutBuffer
from sb3_fdmarl.comm_batches import MocBatch, MocStats, steps_tensor
from sb3_fdmarl.influence import KLEstimator, influence_reward
from sb3_fdmarl.learning_aids import marginal_gaussian_nll
from sb3_fdmarl.policies import CommActorCriticPolicy
from sb3_fdmarl.rollout_batches import (
    build_action_influence_batch,
    build_action_moc_batch,
    build_influence_batch,
    build_moc_batch,
    moc_pair_mask,
    next_features,
    trains_moc,
)


class InfluenceSettings(NamedTuple):
    """An agent's influence options (``CommA2C.influence_settings``)."""

    target: str  # "message" (eq. (2)) or "action"
    counterfactual_messages: str  # "policy" or "marginal"
    n_counterfactuals: int
    kl_estimator: KLEstimator
    n_kl_samples: int
    clip: float


def counterfactual_messages(
    policy: CommActorCriticPolicy,
    buffer: CommRolloutBuffer,
    current_obs: Any,
    actions: th.Tensor,
    n_counterfactuals: int,
    source: str,
    generator: th.Generator,
) -> th.Tensor:
    """
    ``(n_counterfactuals, B, d)`` squashed counterfactual messages (no gradient): from the agent's own message
    policy at the stored inputs and actions (``source="policy"``), or among the messages it sent at the active steps
    of this rollout (``"marginal"``).

    :param policy: the agent's policy
    :param buffer: the agent's rollout buffer
    :param current_obs: the rollout's inputs, steps flattened (``B = n_steps * n_envs``)
    :param actions: the stored actions at those inputs
    :param n_counterfactuals: draws per step
    :param source: ``"policy"`` or ``"marginal"``
    :param generator: the agent's own generator, apart from torch's global one
    """
    if source == "marginal":
        sent_at = buffer.active > 0 if (buffer.active > 0).any() else np.ones_like(buffer.active, dtype=bool)
        sent = th.tanh(th.as_tensor(buffer.messages[sent_at], device=policy.device))  # (n_sent, d)
        n_steps = buffer.messages.shape[0] * buffer.messages.shape[1]
        drawn = th.randint(len(sent), (n_counterfactuals, n_steps), generator=generator, device=generator.device)
        return sent[drawn]
    with th.no_grad():
        distribution = policy.message_distribution(current_obs, actions).distribution
        mean, std = distribution.mean, distribution.stddev
        noise = th.randn((n_counterfactuals, *mean.shape), generator=generator, device=mean.device, dtype=mean.dtype)
        return th.tanh(mean + std * noise)


def influence_rewards(
    policy: CommActorCriticPolicy, buffer: CommRolloutBuffer, settings: InfluenceSettings, generator: th.Generator
) -> np.ndarray:
    """
    Influence reward of every stored step, ``(n_steps, n_envs)``, from the agent's MOC (no gradient).

    Step ``t`` gets 0 where the agent was absent or its life ended at ``t`` (it cannot hear the answers).
    The partners counted are those that answer at ``t+1`` (their message is in the inbox at ``t+2``); for the
    last step of the rollout, whose ``t+2`` is not known yet, those that were present at ``t``. The action
    influence (:mod:`sb3_fdmarl.action_influence`) counts the partners that answer at ``t+2``.

    :param policy: the agent's policy (zeros without a MOC)
    :param buffer: the agent's rollout buffer
    :param settings: the agent's influence options
    :param generator: the agent's own generator
    """
    if policy.moc is None:
        return np.zeros_like(buffer.rewards)
    steps = buffer.with_final()
    batch: Any
    if settings.target == "action":  # evaluated on the pairs that count only
        batch = build_action_influence_batch(policy, buffer, steps)
        valid = steps_tensor(policy.device, batch.valid.astype(np.float32))
        batch = batch._replace(receivers=batch.receivers * valid[:, None])
    else:
        batch = build_influence_batch(policy, buffer, steps, next_features(policy, steps))
    source, n_counterfactuals = settings.counterfactual_messages, settings.n_counterfactuals
    current_obs, actions = batch.current_obs, batch.actions
    counterfactuals = counterfactual_messages(policy, buffer, current_obs, actions, n_counterfactuals, source, generator)
    estimate = action_influence if settings.target == "action" else influence_reward
    with th.no_grad():
        influence = estimate(
            policy.moc,
            batch.contexts if settings.target == "action" else batch.next_features,
            batch.sent_messages,
            counterfactuals,
            batch.receivers,
            estimator=settings.kl_estimator,
            n_kl_samples=settings.n_kl_samples,
            clip=settings.clip,
            generator=generator,
        )
    return influence.cpu().numpy().reshape(batch.valid.shape) * batch.valid


def moc_batch(
    policy: CommActorCriticPolicy, buffer: CommRolloutBuffer, target: str, moc_gradient_steps: int
) -> MocBatch | None:
    """
    The MOC's training data of the rollout in ``buffer``: own features (or, for the action target, contexts) at
    ``t+1``, own message at ``t``, the messages received later (pre-squash) and their mask; ``None`` when the MOC
    does not train or no transition is usable.

    :param policy: the agent's policy
    :param buffer: the agent's rollout buffer
    :param target: the agent's ``influence_target``
    :param moc_gradient_steps: the MOC's optimizer steps per rollout (0: it does not train)
    """
    if not trains_moc(policy, buffer, moc_gradient_steps):
        return None
    steps = buffer.with_final()
    if target == "action":
        return build_action_moc_batch(policy, buffer, steps)
    if moc_pair_mask(buffer, steps).sum() == 0:
        return None
    return build_moc_batch(policy, buffer, steps, next_features(policy, steps), moc_gradient_steps)


def train_moc_steps(policy: CommActorCriticPolicy, batch: MocBatch, target: str, n_steps: int) -> MocStats:
    """
    ``n_steps`` optimizer steps of the agent's MOC (its own optimizer) on ``batch``: the Gaussian NLL of the received
    messages.

    :param policy: the agent's policy (it has a MOC)
    :param batch: from :func:`moc_batch`
    :param target: the agent's ``influence_target``
    :param n_steps: optimizer steps (>= 1)
    :return: the last MOC loss and the NLL under the batch marginal
    """
    moc, optimizer = policy.moc, policy.moc_optimizer
    assert moc is not None and optimizer is not None and n_steps >= 1
    for _ in range(n_steps):
        if target == "action":
            loss = action_moc_nll(moc, batch)
        else:
            loss = moc.nll(batch.features, batch.own_messages, batch.targets, batch.target_mask)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return MocStats(loss.item(), marginal_gaussian_nll(batch.targets, batch.target_mask).item())
