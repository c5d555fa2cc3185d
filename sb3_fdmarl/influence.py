"""Counterfactual influence reward (FD-MARL paper eq. 2) estimated with the agent's own MOC."""

import math
from typing import Literal

import torch as th

from sb3_fdmarl.moc import ModelOfOtherCommunication

KLEstimator = Literal["mc", "moment"]
KL_ESTIMATORS = ("mc", "moment")
SQUASH_EPS = 1e-6


def unsquash_messages(messages: th.Tensor, eps: float = SQUASH_EPS) -> th.Tensor:
    """``atanh`` of received messages, clipped away from +-1 so it stays finite."""
    return th.atanh(th.clamp(messages, -1.0 + eps, 1.0 - eps))


KL_CHUNK_PAIRS = 1024
"""Batch elements per chunk of :func:`mixture_kl_monte_carlo`: its ``(chunk, M, S)`` intermediates stay in the CPU's
cache (2.3-2.6x faster than one pass at 100,000 elements, S = M = 16, d = 8; the same numbers). Other devices take one
pass (their launches, not the cache, are what costs there)."""


def mixture_kl_monte_carlo(
    mean: th.Tensor,
    std: th.Tensor,
    mixture_means: th.Tensor,
    mixture_stds: th.Tensor,
    n_samples: int = 16,
    generator: th.Generator | None = None,
) -> th.Tensor:
    """
    Monte-Carlo estimate of ``KL(p || (1/M) sum_m q_m)`` with the exact log-mixture density.

    :param mean: ``(..., d)`` mean of the diagonal Gaussian ``p``
    :param std: ``(..., d)`` its standard deviation
    :param mixture_means: ``(M, ..., d)`` means of the ``M`` mixture components (equal weights)
    :param mixture_stds: ``(M, ..., d)`` their standard deviations
    :param n_samples: number of samples ``S`` drawn from ``p``
    :param generator: optional torch generator for the samples
    :return: ``(...)`` KL estimate (can be slightly negative: clip it where a reward is needed)
    """
    std, mixture_stds = std.expand_as(mean), mixture_stds.expand_as(mixture_means)  # chunks slice every element
    noise = th.randn((n_samples, *mean.shape), generator=generator, dtype=mean.dtype, device=mean.device)
    n_components, d = mixture_means.shape[0], mean.shape[-1]
    flat = (
        noise.reshape(n_samples, -1, d),  # (S, B, d)
        mean.reshape(1, -1, d),
        std.reshape(1, -1, d),
        mixture_means.reshape(n_components, -1, d),  # (M, B, d)
        mixture_stds.reshape(n_components, -1, d),
    )
    batch = flat[1].shape[1]
    chunk = KL_CHUNK_PAIRS if mean.device.type == "cpu" else max(batch, 1)
    starts = range(0, max(batch, 1), chunk)  # one (empty) chunk for an empty batch
    chunks = [_mixture_kl_of_draws(*(tensor[:, start : start + chunk] for tensor in flat)) for start in starts]
    return (chunks[0] if len(chunks) == 1 else th.cat(chunks)).reshape(mean.shape[:-1])


def _mixture_kl_of_draws(
    noise: th.Tensor, mean: th.Tensor, std: th.Tensor, mixture_means: th.Tensor, mixture_stds: th.Tensor
) -> th.Tensor:
    """
    :func:`mixture_kl_monte_carlo` of ``B`` Gaussians given their standard-normal draws.

    :param noise: ``(S, B, d)`` the draws
    :param mean: ``(1, B, d)``
    :param std: ``(1, B, d)``
    :param mixture_means: ``(M, B, d)``
    :param mixture_stds: ``(M, B, d)``
    :return: ``(B,)`` KL estimates
    """
    n_components = mixture_means.shape[0]
    samples = mean + std * noise  # (S, B, d)
    # log p(x) at x = mean + std * noise, from the noise: sum_d (-noise^2 / 2 - log std) - d/2 log 2pi
    log_p = -0.5 * noise.pow(2).sum(-1) - th.log(std).sum(-1)  # (S, B), without -d/2 log 2pi
    # log q_m(x) + d/2 log 2pi = sum_d (-x^2 / (2 sigma^2) + x mu / sigma^2) - sum_d (mu^2 / (2 sigma^2) + log sigma):
    # one batched product of [x^2, x] with [-1 / (2 sigma^2), mu / sigma^2] over 2d per batch element, instead of an
    # (S, M, B, d) tensor of differences.
    inv_var = mixture_stds.pow(-2)  # (M, B, d)
    components = th.cat([-0.5 * inv_var, mixture_means * inv_var], dim=-1).transpose(0, 1)  # (B, M, 2d)
    sample_terms = th.cat([samples.pow(2), samples], dim=-1).permute(1, 2, 0)  # (B, 2d, S)
    constant = 0.5 * (mixture_means.pow(2) * inv_var).sum(-1) + th.log(mixture_stds).sum(-1)  # (M, B)
    log_q = th.baddbmm(-constant.T.unsqueeze(-1), components, sample_terms)  # (B, M, S)
    log_mixture = th.logsumexp(log_q, dim=1) - math.log(n_components)  # (B, S), without -d/2 log 2pi
    return (log_p - log_mixture.T).mean(0)


def mixture_kl_moment_matched(mean: th.Tensor, std: th.Tensor, mixture_means: th.Tensor, mixture_stds: th.Tensor) -> th.Tensor:
    """
    Closed-form ``KL(p || g)`` where ``g`` is the diagonal Gaussian with the mixture's mean and variance.

    Cheaper than :func:`mixture_kl_monte_carlo` and deterministic; it underestimates the KL to a multimodal
    mixture. Shapes as in :func:`mixture_kl_monte_carlo`.
    """
    mix_mean = mixture_means.mean(0)
    mix_var = (mixture_stds**2 + mixture_means**2).mean(0) - mix_mean**2
    mix_var = th.clamp(mix_var, min=1e-8)
    var = std**2
    kl = 0.5 * (th.log(mix_var / var) + (var + (mean - mix_mean) ** 2) / mix_var - 1.0)
    return kl.sum(-1)


def influence_reward(
    moc: ModelOfOtherCommunication,
    next_features: th.Tensor,
    own_messages: th.Tensor,
    counterfactual_messages: th.Tensor,
    receiver_mask: th.Tensor,
    estimator: KLEstimator = "mc",
    n_kl_samples: int = 16,
    clip: float = 10.0,
    generator: th.Generator | None = None,
) -> th.Tensor:
    """
    Influence of each sent message on the others' next messages, as predicted by the agent's own MOC.

    ``i = sum_j clip(KL[q(c^j | c, L) || (1/M) sum_m q(c^j | c~_m, L)], 0, clip)`` where ``L`` are the
    features the MOC conditions on and ``c~_m`` are counterfactual messages drawn from the agent's own
    message policy.

    :param moc: the agent's model of the others' communication
    :param next_features: ``(B, features_dim)`` the agent's features at ``t+1``
    :param own_messages: ``(B, d)`` squashed messages actually sent at ``t``
    :param counterfactual_messages: ``(M, B, d)`` squashed counterfactual messages
    :param receiver_mask: ``(B, n_other_agents)``, 1 for partners that can answer
    :param estimator: ``"mc"`` (Monte-Carlo against the exact mixture) or ``"moment"`` (moment-matched Gaussian)
    :param n_kl_samples: Monte-Carlo samples per KL
    :param clip: upper clip of each pairwise KL
    :param generator: optional torch generator for the Monte-Carlo samples
    :return: ``(B,)`` influence rewards
    """
    n_counterfactuals = counterfactual_messages.shape[0]
    mean, std = moc(next_features, own_messages)
    repeated_features = next_features.unsqueeze(0).expand(n_counterfactuals, *next_features.shape)
    mixture_means, mixture_stds = moc(repeated_features, counterfactual_messages)
    return influence_from_predictions(
        mean, std, mixture_means, mixture_stds, receiver_mask, estimator, n_kl_samples, clip, generator
    )


def influence_from_predictions(
    mean: th.Tensor,
    std: th.Tensor,
    mixture_means: th.Tensor,
    mixture_stds: th.Tensor,
    receiver_mask: th.Tensor,
    estimator: KLEstimator = "mc",
    n_kl_samples: int = 16,
    clip: float = 10.0,
    generator: th.Generator | None = None,
) -> th.Tensor:
    """
    The influence of :func:`influence_reward` from the MOC's predictions, for any leading batch shape.

    :param mean: ``(..., n_other_agents, d)`` predicted next-message mean given the sent message
    :param std: its standard deviation
    :param mixture_means: ``(M, ..., n_other_agents, d)`` predictions given each counterfactual message
    :param mixture_stds: their standard deviations
    :param receiver_mask: ``(..., n_other_agents)``, 1 for partners that can answer
    :return: ``(...)`` influence rewards
    """
    if estimator not in KL_ESTIMATORS:
        raise ValueError(f"unknown KL estimator {estimator!r}, allowed: {KL_ESTIMATORS}")
    if estimator == "mc":
        kl = mixture_kl_monte_carlo(mean, std, mixture_means, mixture_stds, n_samples=n_kl_samples, generator=generator)
    else:
        kl = mixture_kl_moment_matched(mean, std, mixture_means, mixture_stds)
    return (th.clamp(kl, 0.0, clip) * receiver_mask).sum(-1)
