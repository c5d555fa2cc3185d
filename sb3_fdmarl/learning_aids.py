"""Channel diagnostics and decentralized learning aids, each computed from one agent's own batch only.

Why a channel stays silent: with messages trained by REINFORCE and no gradient through the channel, speaker and
listener wait for each other (Eccles et al. 2019, "Biases for Emergent Communication in Multi-agent RL"); the aids
here break that deadlock from one agent's own data. The measures are shared by
the loop engine (:class:`~sb3_fdmarl.comm_a2c.CommA2C`) and the stacked engine, and are logged by both:

- :func:`message_snr`: signal-to-noise of the message head, the batch variance of the (squashed) message mean over
  the mean noise variance, per dimension; 0 when messages do not depend on the input;
- :func:`listening`: total-variation distance between the agent's action distribution with its real inbox and with
  the inbox zeroed (its own network on its own input: a counterfactual pass, no partner data);
- :func:`marginal_gaussian_nll`: the NLL of the received messages under their batch marginal, against which the
  MOC's NLL gives its information gain.

The aids built on them (options of ``CommA2C``):

- positive signalling (Eccles et al. 2019, "Biases for Emergent Communication in Multi-agent Reinforcement
  Learning"; for continuous messages, "Inductive Bias for Emergent Communication in a Continuous Setting", 2023):
  a speaker loss ``-0.5 * sum_d log(1 + snr_d)``, the mutual information between input and message of a Gaussian
  channel with that signal-to-noise ratio: messages that vary across inputs and are consistent for one input;
- positive listening (Eccles et al. 2019): a listener loss ``-listening``, with the zero-inbox pass held fixed
  (no gradient), over steps where something was heard; with ``listening_counterfactual="shuffle"`` the
  counterfactual inbox is :func:`shuffled_inbox` instead of zeros, so the loss pays for acting on what partners
  say rather than on whether they are there (``content_listening``);
- the message autoencoder (Lin et al. 2021, "Learning to Ground Multi-Agent Communication with Autoencoders"): the
  agent's own decoder reconstructs its own observation from the message it sent (:func:`resent_message`), and the
  squared error trains the decoder, the message mean and the message noise level.
"""

from typing import Any, NamedTuple, Protocol

import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.type_aliases import PyTorchObs

from sb3_fdmarl.buffers import CommRolloutBufferSamples
from sb3_fdmarl.moc import diag_gaussian_log_prob


class LearningAidOptions(NamedTuple):
    """An agent's settings of the aids of :func:`learning_aid_loss` (``CommA2C.learning_aid_options``)."""

    positive_signalling_coef: float
    positive_listening_coef: float
    listening_counterfactual: str
    channel_diagnostics_due: bool  # whether this update logs the channel diagnostics


class ChannelPolicy(Protocol):
    """What :func:`learning_aid_loss` needs of an agent's policy (``CommActorCriticPolicy`` has it)."""

    n_other_agents: int
    action_space: spaces.Space

    def message_distribution(self, obs: PyTorchObs, actions: th.Tensor) -> Distribution: ...

    def listening(
        self, obs: PyTorchObs, counterfactual: str = ..., mask: th.Tensor | None = ...
    ) -> tuple[th.Tensor, th.Tensor]: ...


def masked_mean(values: th.Tensor, mask: th.Tensor, dim: int = -1) -> th.Tensor:
    """Mean of ``values`` over ``dim`` where ``mask`` is 1 (0 where nothing is masked in)."""
    return (values * mask).sum(dim) / mask.sum(dim).clamp(min=1.0)


def message_snr(mean: th.Tensor, std: th.Tensor, mask: th.Tensor) -> th.Tensor:
    """
    Per-dimension signal-to-noise of sent messages ``tanh(u)``, ``u ~ N(mean, std)``, over a batch.

    Signal: the batch variance of ``tanh(mean)``; noise: the mean of ``(std * (1 - tanh(mean)^2))^2``, the variance
    of the sent message by the delta method.

    :param mean: ``(..., batch, d)`` pre-squash message means
    :param std: their standard deviations (broadcastable to ``mean``)
    :param mask: ``(..., batch)``, 1 for the steps that count
    :return: ``(..., d)``
    """
    squashed = th.tanh(mean)
    weights = mask.unsqueeze(-1)
    count = weights.sum(-2).clamp(min=1.0)
    centre = (squashed * weights).sum(-2, keepdim=True) / count.unsqueeze(-2)
    signal = ((squashed - centre) ** 2 * weights).sum(-2) / count
    noise = ((std * (1.0 - squashed**2)) ** 2 * weights).sum(-2) / count
    return signal / (noise + 1e-8)


def channel_information(snr: th.Tensor) -> th.Tensor:
    """``0.5 * sum_d log(1 + snr_d)`` nats: the input-message information of Gaussian channels ``(..., d) -> (...)``;
    the positive-signalling loss is its negative."""
    return 0.5 * th.log1p(snr).sum(-1)


def listening(probs: th.Tensor, zero_inbox_probs: th.Tensor) -> th.Tensor:
    """Total-variation distance between two action distributions ``(..., n_actions)``: ``(...)``."""
    return 0.5 * (probs - zero_inbox_probs).abs().sum(-1)


LISTENING_COUNTERFACTUALS = ("zero", "shuffle")
"""Counterfactual inboxes of the listening measure: all slots zeroed, or each heard slot's content shuffled."""
LISTENING_TERMS = {"zero": "listening", "shuffle": "content_listening"}
"""The logged name of the listening measure against each counterfactual inbox."""


def shuffled_inbox(inbox: th.Tensor, comm_dim: int, mask: th.Tensor | None = None) -> th.Tensor:
    """
    The inbox with each slot's message replaced by the one the same slot held at another step of the batch,
    drawn among the steps where that slot was heard; silent (all-zero) slots stay zero. Presence is kept and
    content is removed, as the ``"shuffle"`` evaluation does across episodes, but from the receiver's own batch.

    :param inbox: ``(..., batch, n_other_agents * comm_dim)`` received messages
    :param comm_dim: message length
    :param mask: ``(..., batch)``, 1 for the steps that count; the others neither give nor keep a message (zeros)
    :return: the shuffled inbox, same shape (a random permutation per slot, independent over leading dimensions)
    """
    slots = inbox.unflatten(-1, (-1, comm_dim))  # (..., B, n_o, d)
    silent = ~(slots != 0).any(-1)  # (..., B, n_o)
    if mask is not None:
        silent = silent | (mask == 0).unsqueeze(-1)
    batch = slots.shape[-3]
    steps = th.arange(batch, device=inbox.device).unsqueeze(-1)
    # both orders list the heard steps first, by index and at random: the j-th heard step takes the j-th drawn one
    by_index = th.argsort(silent * batch + steps, dim=-2)
    at_random = th.argsort(silent * 2.0 + th.rand(silent.shape, device=inbox.device), dim=-2)
    drawn = th.gather(slots, -3, at_random.unsqueeze(-1).expand_as(slots))
    shuffled = th.empty_like(slots).scatter_(-3, by_index.unsqueeze(-1).expand_as(slots), drawn)
    return (shuffled * ~silent.unsqueeze(-1)).flatten(-2)


def marginal_gaussian_nll(targets: th.Tensor, target_mask: th.Tensor, batch_dims: int = 0) -> th.Tensor:
    """
    NLL of the received messages under one diagonal Gaussian per partner fitted to the batch (their marginal):
    the baseline of the MOC's NLL, so ``marginal - moc`` is what the MOC knows beyond the marginal.

    :param targets: ``(*batch_dims, batch, n_other_agents, d)`` pre-squash received messages
    :param target_mask: ``(*batch_dims, batch, n_other_agents)``
    """
    weights = target_mask.unsqueeze(-1)
    count = weights.sum(-3, keepdim=True).clamp(min=1.0)
    centre = (targets * weights).sum(-3, keepdim=True) / count
    variance = (((targets - centre) ** 2 * weights).sum(-3, keepdim=True) / count).clamp(min=1e-6)
    log_prob = diag_gaussian_log_prob(targets, centre, variance.sqrt())
    reduce = tuple(range(batch_dims, log_prob.dim()))
    return -(log_prob * target_mask).sum(reduce) / target_mask.sum(reduce).clamp(min=1.0)


def resent_message(messages: th.Tensor, mean: th.Tensor, std: th.Tensor) -> th.Tensor:
    """
    The squashed message the agent sent, ``tanh(u)``, as a differentiable function of the message head:
    ``u = mean + std * noise`` with the noise recovered from the stored pre-squash sample ``u`` and held fixed
    (the reparameterisation trick on a sample already drawn).

    :param messages: ``(..., d)`` stored pre-squash messages ``u``
    :param mean: their means under the current message head (with gradient)
    :param std: their standard deviations (with gradient), broadcastable to ``mean``
    """
    noise = ((messages - mean) / std).detach()
    return th.tanh(mean + std * noise)


def learning_aid_loss(
    policy: ChannelPolicy,
    options: LearningAidOptions,
    data: CommRolloutBufferSamples,
    actions: th.Tensor,
    terms: dict[str, float],
) -> th.Tensor:
    """
    An agent's positive-signalling and positive-listening loss on its own batch (their weighted sum; exactly 0 when
    both are off); records the channel diagnostics (``comm_snr``, ``listening``) in ``terms`` when they are due.

    :param policy: the agent's policy
    :param options: the agent's aid settings
    :param data: a batch of the agent's own rollout buffer
    :param actions: the batch's actions as the policy takes them
    :param terms: the update's logged loss terms, extended in place
    :return: the loss to add to the agent's A2C loss
    """
    mask = data.active
    loss = th.zeros((), device=mask.device)
    signalling = options.positive_signalling_coef
    if signalling > 0 or options.channel_diagnostics_due:
        with th.set_grad_enabled(signalling > 0):
            message_distribution: Any = policy.message_distribution(data.observations, actions).distribution
            snr = message_snr(message_distribution.mean, message_distribution.stddev, mask)
        terms["comm_snr"] = snr.mean().item()
    if signalling > 0:
        loss = loss - signalling * channel_information(snr)
    if policy.n_other_agents > 0 and isinstance(policy.action_space, spaces.Discrete):
        for counterfactual in listening_counterfactuals_due(options):
            trained = options.positive_listening_coef > 0 and counterfactual == options.listening_counterfactual
            with th.set_grad_enabled(trained):
                distance, heard = policy.listening(data.observations, counterfactual, mask)
                listening_mean = masked_mean(distance, mask * heard)
            terms[LISTENING_TERMS[counterfactual]] = listening_mean.item()
            if trained:
                loss = loss - options.positive_listening_coef * listening_mean
    return loss


def listening_counterfactuals_due(options: LearningAidOptions) -> list[str]:
    """The counterfactual inboxes this update measures listening against: the trained one, and the zeroed one
    of the channel diagnostics when they are due."""
    due = ["zero"] if options.channel_diagnostics_due else []
    if options.positive_listening_coef > 0 and options.listening_counterfactual not in due:
        due.append(options.listening_counterfactual)
    return due
