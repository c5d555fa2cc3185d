"""
The batches one agent's rollout hands to its influence estimate and its MOC, built from that agent's own policy and
rollout buffer (:mod:`.comm_batches` holds their types, :mod:`.action_influence` the estimate of the action target).
"""

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.utils import obs_as_tensor

from sb3_fdmarl.action_influence import ActionInfluenceBatch, partner_contexts
from sb3_fdmarl.agent_inputs import INBOX_KEY
from sb3_fdmarl.buffers import CommRolloutBuffer, StepsWithFinal
from sb3_fdmarl.comm_batches import InfluenceBatch, MocBatch, flatten_steps, steps_tensor
from sb3_fdmarl.influence import unsquash_messages
from sb3_fdmarl.policies import CommActorCriticPolicy


def next_features(policy: CommActorCriticPolicy, steps: StepsWithFinal) -> th.Tensor:
    """
    The agent's own features of the inputs that follow each stored step (no gradient).

    :param policy: the agent's policy
    :param steps: its rollout buffer's ``with_final()``
    :return: ``(n_steps * n_envs, features_dim)``, steps flattened step-major
    """
    with th.no_grad():
        return policy.moc_features(
            obs_as_tensor({key: flatten_steps(value[1:]) for key, value in steps.observations.items()}, policy.device)
        )


def build_influence_batch(
    policy: CommActorCriticPolicy, buffer: CommRolloutBuffer, steps: StepsWithFinal, features: th.Tensor
) -> InfluenceBatch:
    """
    :meth:`CommA2C.influence_batch` given the buffer's ``with_final()`` and :func:`next_features`.

    :param policy: the agent's policy (it has a MOC)
    :param buffer: the agent's rollout buffer
    :param steps: its buffer's ``with_final()``
    :param features: :func:`next_features` of ``steps``
    """
    observations, episode_starts, present = steps
    receivers = np.concatenate([present[2:], present[-1:]])
    actions = steps_tensor(policy.device, buffer.actions)
    if isinstance(policy.action_space, spaces.Discrete):
        actions = actions.long().flatten()
    return InfluenceBatch(
        current_obs=obs_as_tensor({key: flatten_steps(value[:-1]) for key, value in observations.items()}, policy.device),
        next_features=features,
        actions=actions,
        sent_messages=th.tanh(steps_tensor(policy.device, buffer.messages)),
        receivers=steps_tensor(policy.device, receivers),
        valid=buffer.active * (1.0 - episode_starts[1:]),
    )


def trains_moc(policy: CommActorCriticPolicy, buffer: CommRolloutBuffer, moc_gradient_steps: int) -> bool:
    """Whether the agent's MOC takes a step on its current rollout (it has one, steps, and two stored steps)."""
    return policy.moc is not None and buffer.buffer_size >= 2 and moc_gradient_steps > 0


def moc_pair_mask(buffer: CommRolloutBuffer, steps: StepsWithFinal) -> np.ndarray:
    """
    ``(n_steps - 1, n_envs, n_other_agents)``: 1 where the agent acted at ``t``, its life goes on to ``t+2`` and
    partner ``j``'s message reached it at ``t+2`` (a MOC target).

    :param buffer: the agent's rollout buffer
    :param steps: its buffer's ``with_final()``
    """
    episode_starts, present = steps.episode_starts, steps.inbox_present
    continues = (1.0 - episode_starts[1:-1]) * (1.0 - episode_starts[2:])
    return present[2:] * (buffer.active[:-1] * continues)[..., None]


def build_moc_batch(
    policy: CommActorCriticPolicy,
    buffer: CommRolloutBuffer,
    steps: StepsWithFinal,
    features: th.Tensor,
    moc_gradient_steps: int,
) -> MocBatch | None:
    """
    :meth:`CommA2C.moc_batch` given the buffer's ``with_final()`` and :func:`next_features`.

    :param policy: the agent's policy
    :param buffer: the agent's rollout buffer
    :param steps: its buffer's ``with_final()``
    :param features: :func:`next_features` of ``steps``
    :return: the batch, ``None`` when the MOC trains on no transition of this rollout
    """
    return moc_batch_of_pairs(policy, buffer, steps, features) if trains_moc(policy, buffer, moc_gradient_steps) else None


def moc_batch_of_pairs(
    policy: CommActorCriticPolicy, buffer: CommRolloutBuffer, steps: StepsWithFinal, features: th.Tensor
) -> MocBatch | None:
    """
    :func:`build_moc_batch` whether or not the agent's own MOC trains (a probe's model may, on the agent's data).

    :return: the batch, ``None`` when no transition of the rollout has a target
    """
    if buffer.buffer_size < 2:
        return None
    pair_mask = moc_pair_mask(buffer, steps)
    if pair_mask.sum() == 0:
        return None
    n_others, comm_dim = policy.n_other_agents, policy.comm_dim
    inbox_targets = steps.observations[INBOX_KEY][2:].reshape(*pair_mask.shape[:2], -1)[..., -n_others * comm_dim :]
    return MocBatch(
        features=features[: -buffer.n_envs],  # the inputs at t+1 of the steps t that have a t+2
        own_messages=th.tanh(steps_tensor(policy.device, buffer.messages[:-1])),
        targets=unsquash_messages(steps_tensor(policy.device, inbox_targets.reshape(*pair_mask.shape, comm_dim))),
        target_mask=steps_tensor(policy.device, pair_mask),
    )


def _shifted(array: np.ndarray, shift: int) -> np.ndarray:
    """``array[t + shift]`` for every ``t`` of ``array[:-1]``-length steps, zeros past the end."""
    n_steps = array.shape[0] - 1
    out = np.zeros((n_steps, *array.shape[1:]), dtype=array.dtype)
    out[: max(n_steps + 1 - shift, 0)] = array[shift:]
    return out


def _context_tensors(
    policy: CommActorCriticPolicy, buffer: CommRolloutBuffer, steps: StepsWithFinal
) -> tuple[th.Tensor, np.ndarray]:
    """
    Every step's contexts ``(n_steps * n_envs, n_other_agents, context_dim)`` and where they are known and the
    agent's life goes on to ``t+2`` (``(n_steps, n_envs)``).
    """
    n_others, d = policy.n_other_agents, policy.comm_dim
    sent = np.tanh(buffer.messages)  # (n, E, d)
    own_next = np.zeros_like(sent)
    own_next[:-1] = sent[1:]
    inbox = steps.observations[INBOX_KEY].reshape(*steps.observations[INBOX_KEY].shape[:2], -1)[..., -n_others * d :]
    received = _shifted(inbox, 2).reshape(*sent.shape[:2], n_others, d)  # inbox at t+2
    active_next = np.zeros_like(buffer.active)
    active_next[:-1] = buffer.active[1:]
    starts = steps.episode_starts
    known = buffer.active * active_next * (1.0 - starts[1:]) * (1.0 - _shifted(starts, 2))
    contexts = partner_contexts(
        next_features(policy, steps),
        steps_tensor(policy.device, own_next.astype(np.float32)),
        steps_tensor(policy.device, received.astype(np.float32)),
    )
    return contexts, known


def build_action_influence_batch(
    policy: CommActorCriticPolicy, buffer: CommRolloutBuffer, steps: StepsWithFinal
) -> ActionInfluenceBatch:
    """
    The rollout's inputs of :func:`action_influence` from the agent's own buffer.

    :param policy: the agent's policy (it has an action MOC)
    :param buffer: the agent's rollout buffer
    :param steps: its buffer's ``with_final()``
    """
    contexts, known = _context_tensors(policy, buffer, steps)
    # the partners that answer at t+2 (their message is in the inbox at t+3); where t+3 is past the rollout, those
    # present at its last known step
    present = steps.inbox_present  # (n + 1, E, n_others)
    n_known = max(buffer.buffer_size - 2, 0)
    receivers = np.empty_like(present[:-1])
    receivers[:n_known] = present[3 : 3 + n_known]
    receivers[n_known:] = present[-1]
    actions = steps_tensor(policy.device, buffer.actions)
    if isinstance(policy.action_space, spaces.Discrete):
        actions = actions.long().flatten()
    return ActionInfluenceBatch(
        current_obs=obs_as_tensor(
            {key: flatten_steps(value[:-1]) for key, value in steps.observations.items()}, policy.device
        ),
        actions=actions,
        contexts=contexts,
        sent_messages=th.tanh(steps_tensor(policy.device, buffer.messages)),
        receivers=steps_tensor(policy.device, receivers),
        valid=known,
    )


def build_action_moc_batch(policy: CommActorCriticPolicy, buffer: CommRolloutBuffer, steps: StepsWithFinal) -> MocBatch | None:
    """
    The action MOC's training data: contexts and own message at ``t``, the messages received at ``t+3``
    (pre-squash) and their mask; ``None`` when no transition is usable.

    :param policy: the agent's policy
    :param buffer: the agent's rollout buffer
    :param steps: its buffer's ``with_final()``
    """
    if buffer.buffer_size < 3:
        return None
    n_others, d = policy.n_other_agents, policy.comm_dim
    contexts, known = _context_tensors(policy, buffer, steps)
    inbox = steps.observations[INBOX_KEY].reshape(*steps.observations[INBOX_KEY].shape[:2], -1)[..., -n_others * d :]
    targets = _shifted(inbox, 3).reshape(*known.shape, n_others, d)
    mask = _shifted(steps.inbox_present, 3) * (known * (1.0 - _shifted(steps.episode_starts, 3)))[..., None]
    if mask.sum() == 0:
        return None
    return MocBatch(
        features=contexts,  # (B, n_other_agents, context_dim): the steps without a target have zero mask
        own_messages=th.tanh(steps_tensor(policy.device, buffer.messages)),
        targets=unsquash_messages(steps_tensor(policy.device, targets.astype(np.float32))),  # (B, n_other_agents, d)
        target_mask=steps_tensor(policy.device, mask.astype(np.float32)),
    )
