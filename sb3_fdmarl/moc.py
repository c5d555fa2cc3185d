"""Model of the others' communication (MOC): one agent's private predictor of its partners' next messages."""

import math

import torch as th
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
LOG_2PI = math.log(2 * math.pi)


class ModelOfOtherCommunication(nn.Module):
    """
    Predict, for every other agent ``j``, a diagonal Gaussian over ``j``'s next pre-squash message.

    Input: the agent's own features at ``t+1`` (its observation and the inbox it received) and its own sent
    message ``c_t``; target: ``atanh(c_{t+1}^j)``, read from the inbox at ``t+2``. Everything it sees is the
    agent's own data or a message it received: no partner's parameters, observations, actions or rewards.

    :param features_dim: size of the agent's features
    :param comm_dim: message length
    :param n_other_agents: number of inbox slots
    :param net_arch: hidden layer sizes
    :param activation_fn: activation of the hidden layers
    """

    def __init__(
        self,
        features_dim: int,
        comm_dim: int,
        n_other_agents: int,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.Tanh,
    ):
        super().__init__()
        self.comm_dim = comm_dim
        self.n_other_agents = n_other_agents
        self.net = nn.Sequential(*create_mlp(features_dim + comm_dim, 2 * comm_dim * n_other_agents, net_arch, activation_fn))

    def forward(self, features: th.Tensor, own_message: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        :param features: ``(..., features_dim)``
        :param own_message: ``(..., comm_dim)``, the squashed message the agent sent
        :return: mean and standard deviation, each ``(..., n_other_agents, comm_dim)``
        """
        return moc_gaussian(self.net(th.cat([features, own_message], dim=-1)), self.n_other_agents, self.comm_dim)

    def nll(self, features: th.Tensor, own_message: th.Tensor, targets: th.Tensor, target_mask: th.Tensor) -> th.Tensor:
        """
        Mean Gaussian negative log-likelihood of the received messages.

        :param targets: ``(batch, n_other_agents, comm_dim)`` pre-squash targets
        :param target_mask: ``(batch, n_other_agents)``, 1 where a message was actually received
        """
        mean, std = self(features, own_message)
        return masked_gaussian_nll(mean, std, targets, target_mask)


def moc_gaussian(out: th.Tensor, n_other_agents: int, comm_dim: int) -> tuple[th.Tensor, th.Tensor]:
    """The MOC network's raw output ``(..., 2 * n_other_agents * comm_dim)`` as mean and clamped std."""
    out = out.reshape(*out.shape[:-1], n_other_agents, 2, comm_dim)
    mean, log_std = out[..., 0, :], out[..., 1, :]
    return mean, th.clamp(log_std, LOG_STD_MIN, LOG_STD_MAX).exp()


def masked_gaussian_nll(
    mean: th.Tensor, std: th.Tensor, targets: th.Tensor, target_mask: th.Tensor, batch_dims: int = 0
) -> th.Tensor:
    """
    Gaussian NLL of ``targets`` averaged over the received messages (``target_mask == 1``).

    :param batch_dims: leading dimensions kept apart (1 for a stack of agents: one loss per agent)
    """
    if not (th.isfinite(mean).all() and th.isfinite(std).all()):
        raise ValueError(
            "the MOC predicts non-finite message means or standard deviations (NaN or inf): its training diverged; "
            "lower moc_learning_rate or check the inputs for NaN"
        )
    log_prob = diag_gaussian_log_prob(targets, mean, std)
    reduce = tuple(range(batch_dims, log_prob.dim()))
    return -(log_prob * target_mask).sum(reduce) / target_mask.sum(reduce).clamp(min=1.0)


def diag_gaussian_log_prob(x: th.Tensor, mean: th.Tensor, std: th.Tensor) -> th.Tensor:
    """
    Log-density of a diagonal Gaussian, summed over the last axis: ``Normal(mean, std).log_prob(x).sum(-1)``
    without building a ``torch.distributions`` object (whose argument checks cost more than this arithmetic).
    """
    return (-0.5 * ((x - mean) / std) ** 2 - th.log(std) - 0.5 * LOG_2PI).sum(-1)
