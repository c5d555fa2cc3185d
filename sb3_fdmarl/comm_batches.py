"""The batches and statistics one CommA2C rollout hands to the influence estimate, the MOC and the logger."""

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import PyTorchObs
from stable_baselines3.common.utils import explained_variance, obs_as_tensor

from sb3_fdmarl.agent_inputs import INBOX_KEY
from sb3_fdmarl.buffers import StepsWithFinal
from sb3_fdmarl.influence import unsquash_messages

if TYPE_CHECKING:
    from sb3_fdmarl.comm_a2c import CommA2C


def explained_variance_or_nan(predictions: np.ndarray, targets: np.ndarray) -> float:
    """SB3's explained variance; NaN without a warning when the agent never acted in the rollout."""
    return float(explained_variance(predictions, targets)) if targets.size > 1 else float("nan")


def flatten_steps(array: np.ndarray) -> np.ndarray:
    return array.reshape(array.shape[0] * array.shape[1], *array.shape[2:])


class InfluenceBatch(NamedTuple):
    """One rollout's inputs of the influence estimate, steps flattened (``B = n_steps * n_envs``)."""

    current_obs: PyTorchObs
    next_features: th.Tensor  # (B, features_dim), own features at t+1
    actions: th.Tensor  # (B,) or (B, action_dim), the stored actions
    sent_messages: th.Tensor  # (B, comm_dim), squashed
    receivers: th.Tensor  # (B, n_other_agents), partners that can answer
    valid: np.ndarray  # (n_steps, n_envs), 0 where the step earns no influence


class MocStats(NamedTuple):
    loss: float  # the MOC's NLL of the received messages (before its last step)
    marginal_nll: float  # their NLL under the batch marginal: loss below it is what the MOC knows


class MocBatch(NamedTuple):
    """One rollout's MOC training data (``B = (n_steps - 1) * n_envs``)."""

    features: th.Tensor  # (B, features_dim), own features at t+1
    own_messages: th.Tensor  # (B, comm_dim), squashed, sent at t
    targets: th.Tensor  # (B, n_other_agents, comm_dim), pre-squash messages received at t+2
    target_mask: th.Tensor  # (B, n_other_agents)


def next_features(agent: "CommA2C", steps: StepsWithFinal) -> th.Tensor:
    """
    The agent's own features of the inputs that follow each stored step (no gradient).

    :param agent: the agent whose rollout buffer ``steps`` comes from
    :param steps: its buffer's ``with_final()``
    :return: ``(n_steps * n_envs, features_dim)``, steps flattened step-major
    """
    with th.no_grad():
        return agent._moc_features({key: value[1:] for key, value in steps.observations.items()})


def build_influence_batch(agent: "CommA2C", steps: StepsWithFinal, features: th.Tensor) -> InfluenceBatch:
    """
    :meth:`CommA2C.influence_batch` given the buffer's ``with_final()`` and :func:`next_features`.

    :param agent: the agent (it has a MOC)
    :param steps: its buffer's ``with_final()``
    :param features: :func:`next_features` of ``steps``
    """
    buffer = agent.rollout_buffer
    observations, episode_starts, present = steps
    receivers = np.concatenate([present[2:], present[-1:]])
    actions = agent._buffer_tensor(buffer.actions)
    if isinstance(agent.action_space, spaces.Discrete):
        actions = actions.long().flatten()
    return InfluenceBatch(
        current_obs=obs_as_tensor({key: flatten_steps(value[:-1]) for key, value in observations.items()}, agent.device),
        next_features=features,
        actions=actions,
        sent_messages=th.tanh(agent._buffer_tensor(buffer.messages)),
        receivers=agent._buffer_tensor(receivers),
        valid=buffer.active * (1.0 - episode_starts[1:]),
    )


def trains_moc(agent: "CommA2C") -> bool:
    """Whether the agent's MOC takes a step on its current rollout (it has one, steps, and two stored steps)."""
    return agent.policy.moc is not None and agent.rollout_buffer.buffer_size >= 2 and agent.moc_gradient_steps > 0


def moc_pair_mask(agent: "CommA2C", steps: StepsWithFinal) -> np.ndarray:
    """
    ``(n_steps - 1, n_envs, n_other_agents)``: 1 where the agent acted at ``t``, its life goes on to ``t+2`` and
    partner ``j``'s message reached it at ``t+2`` (a MOC target).

    :param agent: the agent
    :param steps: its buffer's ``with_final()``
    """
    episode_starts, present = steps.episode_starts, steps.inbox_present
    continues = (1.0 - episode_starts[1:-1]) * (1.0 - episode_starts[2:])
    return present[2:] * (agent.rollout_buffer.active[:-1] * continues)[..., None]


def build_moc_batch(agent: "CommA2C", steps: StepsWithFinal, features: th.Tensor) -> MocBatch | None:
    """
    :meth:`CommA2C.moc_batch` given the buffer's ``with_final()`` and :func:`next_features`.

    :param agent: the agent
    :param steps: its buffer's ``with_final()``
    :param features: :func:`next_features` of ``steps``
    :return: the batch, ``None`` when the MOC trains on no transition of this rollout
    """
    return moc_batch_of_pairs(agent, steps, features) if trains_moc(agent) else None


def moc_batch_of_pairs(agent: "CommA2C", steps: StepsWithFinal, features: th.Tensor) -> MocBatch | None:
    """
    :func:`build_moc_batch` whether or not the agent's own MOC trains (a probe's model may, on the agent's data).

    :return: the batch, ``None`` when no transition of the rollout has a target
    """
    buffer = agent.rollout_buffer
    if buffer.buffer_size < 2:
        return None
    pair_mask = moc_pair_mask(agent, steps)
    if pair_mask.sum() == 0:
        return None
    n_others, comm_dim = agent.policy.n_other_agents, agent.comm_dim
    inbox_targets = steps.observations[INBOX_KEY][2:].reshape(*pair_mask.shape[:2], -1)[..., -n_others * comm_dim :]
    return MocBatch(
        features=features[: -buffer.n_envs],  # the inputs at t+1 of the steps t that have a t+2
        own_messages=th.tanh(agent._buffer_tensor(buffer.messages[:-1])),
        targets=unsquash_messages(agent._buffer_tensor(inbox_targets.reshape(*pair_mask.shape, comm_dim))),
        target_mask=agent._buffer_tensor(pair_mask),
    )
