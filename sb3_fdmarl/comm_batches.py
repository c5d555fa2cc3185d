"""The batches and statistics one CommA2C rollout hands to the influence estimate, the MOC and the logger (their
types; :mod:`.rollout_batches` builds them)."""

from typing import NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import PyTorchObs
from stable_baselines3.common.utils import explained_variance


def explained_variance_or_nan(predictions: np.ndarray, targets: np.ndarray) -> float:
    """SB3's explained variance; NaN without a warning when the agent never acted in the rollout."""
    return float(explained_variance(predictions, targets)) if targets.size > 1 else float("nan")


def steps_tensor(device: th.device | str, array: np.ndarray) -> th.Tensor:
    """A buffer array ``(n_steps, n_envs, ...)`` as a tensor on ``device``, steps flattened step-major."""
    return th.as_tensor(flatten_steps(array), device=device)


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
