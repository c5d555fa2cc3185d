"""The influence estimator of eq. (2): zero without dependence, exact on a toy, monotone."""

import math

import numpy as np
import pytest
import torch as th
from torch import nn

from sb3_fdmarl import influence
from sb3_fdmarl.influence import (
    influence_reward,
    mixture_kl_moment_matched,
    mixture_kl_monte_carlo,
    unsquash_messages,
)
from sb3_fdmarl.moc import ModelOfOtherCommunication


class LinearGaussianMOC(nn.Module):
    """Partner's next pre-squash message ~ N(weight * own_message[0], std^2): a one-slot, one-dim toy."""

    def __init__(self, weight: float, std: float):
        super().__init__()
        self.weight, self.std = weight, std

    def forward(self, features: th.Tensor, own_message: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        mean = (self.weight * own_message[..., :1]).unsqueeze(-2)
        return mean, th.full_like(mean, self.std)


def brute_force_kl(mean: float, std: float, mixture_means: np.ndarray, mixture_std: float) -> float:
    x = np.linspace(mean - 12 * std, mean + 12 * std, 200_001)
    p = np.exp(-0.5 * ((x - mean) / std) ** 2) / (std * math.sqrt(2 * math.pi))
    q = np.mean(
        np.exp(-0.5 * ((x[:, None] - mixture_means[None]) / mixture_std) ** 2) / (mixture_std * math.sqrt(2 * math.pi)), axis=1
    )
    return float(np.trapezoid(p * (np.log(p) - np.log(q)), x))


def _toy_influence(weight: float, n_kl_samples: int = 4096, seed: int = 0) -> th.Tensor:
    generator = th.Generator().manual_seed(seed)
    own = th.tensor([[0.6]])
    counterfactuals = th.linspace(-0.9, 0.9, 16).reshape(16, 1, 1)
    return influence_reward(
        LinearGaussianMOC(weight, 0.3),
        th.zeros(1, 3),
        own,
        counterfactuals,
        th.ones(1, 1),
        n_kl_samples=n_kl_samples,
        clip=100.0,
        generator=generator,
    )


def test_zero_when_moc_ignores_the_message():
    assert _toy_influence(weight=0.0).item() == pytest.approx(0.0, abs=1e-6)


def test_zero_for_a_real_moc_whose_message_weights_are_zero():
    th.manual_seed(0)
    moc = ModelOfOtherCommunication(features_dim=5, comm_dim=3, n_other_agents=2, net_arch=[16])
    with th.no_grad():
        moc.net[0].weight[:, 5:] = 0.0  # the first layer no longer reads the own message
    features = th.randn(7, 5)
    own = th.tanh(th.randn(7, 3))
    counterfactuals = th.tanh(th.randn(16, 7, 3))
    influence = influence_reward(moc, features, own, counterfactuals, th.ones(7, 2), n_kl_samples=64)
    assert th.allclose(influence, th.zeros(7), atol=1e-5)


def test_monte_carlo_kl_matches_brute_force_integration():
    mean, std = 1.2 * 0.6, 0.3
    mixture_means = 1.2 * np.linspace(-0.9, 0.9, 16)
    expected = brute_force_kl(mean, std, mixture_means, std)
    generator = th.Generator().manual_seed(1)
    n_samples = 20_000
    estimate = mixture_kl_monte_carlo(
        th.tensor([[mean]]),
        th.tensor([[std]]),
        th.tensor(mixture_means, dtype=th.float32).reshape(16, 1, 1),
        th.full((16, 1, 1), std),
        n_samples=n_samples,
        generator=generator,
    ).item()
    assert expected > 0.5  # a case with a real dependence
    # Monte-Carlo error of a mean of n_samples log-ratios: a few standard errors at most.
    assert estimate == pytest.approx(expected, abs=0.05)
    influence = _toy_influence(weight=1.2, n_kl_samples=n_samples).item()
    assert influence == pytest.approx(expected, abs=0.05)


def test_influence_grows_with_the_dependence():
    values = [_toy_influence(weight).item() for weight in (0.0, 0.25, 0.5, 1.0, 2.0)]
    assert all(later > earlier for earlier, later in zip(values, values[1:], strict=False))


def test_influence_is_clipped_and_masked():
    generator = th.Generator().manual_seed(0)
    kwargs = dict(n_kl_samples=256, generator=generator)
    own, counterfactuals = th.tensor([[0.9]]), th.full((16, 1, 1), -0.9)
    clipped = influence_reward(
        LinearGaussianMOC(50.0, 0.1), th.zeros(1, 1), own, counterfactuals, th.ones(1, 1), clip=10.0, **kwargs
    )
    assert clipped.item() == pytest.approx(10.0)
    masked = influence_reward(LinearGaussianMOC(50.0, 0.1), th.zeros(1, 1), own, counterfactuals, th.zeros(1, 1), **kwargs)
    assert masked.item() == 0.0


def test_moment_matched_kl_is_exact_for_one_component():
    mean, std = th.tensor([[0.3, -0.2]]), th.tensor([[0.5, 0.8]])
    other_mean, other_std = th.tensor([[[1.0, 0.1]]]), th.tensor([[[0.7, 0.4]]])
    expected = th.distributions.kl_divergence(
        th.distributions.Normal(mean, std), th.distributions.Normal(other_mean[0], other_std[0])
    ).sum(-1)
    assert th.allclose(mixture_kl_moment_matched(mean, std, other_mean, other_std), expected, atol=1e-6)


def test_moment_estimator_runs_through_influence_reward_and_unknown_estimator_is_rejected():
    moc = LinearGaussianMOC(1.0, 0.3)
    args = (moc, th.zeros(1, 1), th.tensor([[0.5]]), th.linspace(-0.9, 0.9, 16).reshape(16, 1, 1), th.ones(1, 1))
    assert influence_reward(*args, estimator="moment").item() > 0.0
    with pytest.raises(ValueError, match="unknown KL estimator 'exact'"):
        influence_reward(*args, estimator="exact")


def test_unsquash_is_finite_at_the_bounds():
    values = unsquash_messages(th.tensor([-1.0, 0.0, 1.0]))
    assert th.isfinite(values).all() and values[1] == 0.0


def test_monte_carlo_kl_equals_the_direct_log_mixture_on_the_same_samples():
    """The batched-product form against log q_m(x) from the differences, same draws, d = 3 and a batch of (4, 2)."""
    th.manual_seed(0)
    mean, std = th.randn(4, 2, 3), th.rand(4, 2, 3) + 0.2
    mixture_means, mixture_stds = th.randn(5, 4, 2, 3), th.rand(5, 4, 2, 3) + 0.2
    estimate = mixture_kl_monte_carlo(
        mean, std, mixture_means, mixture_stds, n_samples=7, generator=th.Generator().manual_seed(3)
    )
    noise = th.randn((7, 4, 2, 3), generator=th.Generator().manual_seed(3))
    samples = (mean + std * noise).double()
    normal = th.distributions.Normal
    log_p = normal(mean.double(), std.double()).log_prob(samples).sum(-1)
    log_q = (
        normal(mixture_means.double().unsqueeze(0), mixture_stds.double().unsqueeze(0)).log_prob(samples.unsqueeze(1)).sum(-1)
    )
    direct = (log_p - (th.logsumexp(log_q, dim=1) - np.log(5))).mean(0)
    assert estimate.shape == (4, 2)
    assert th.allclose(estimate.double(), direct, atol=1e-4)


def test_monte_carlo_kl_in_chunks_equals_one_pass(monkeypatch):
    th.manual_seed(0)
    mean, std = th.randn(50, 3, 4), th.rand(50, 3, 4) + 0.2
    mixture_means, mixture_stds = th.randn(6, 50, 3, 4), th.rand(6, 50, 3, 4) + 0.2
    one_pass = mixture_kl_monte_carlo(mean, std, mixture_means, mixture_stds, generator=th.Generator().manual_seed(2))
    monkeypatch.setattr(influence, "KL_CHUNK_PAIRS", 7)  # 150 elements: 22 chunks, the last one shorter
    chunked = mixture_kl_monte_carlo(mean, std, mixture_means, mixture_stds, generator=th.Generator().manual_seed(2))
    assert chunked.shape == (50, 3)
    assert th.allclose(chunked, one_pass, atol=1e-6)
    empty = mixture_kl_monte_carlo(th.zeros(0, 3, 4), th.ones(0, 3, 4), th.zeros(6, 0, 3, 4), th.ones(6, 0, 3, 4))
    assert empty.shape == (0, 3)


def test_a_moc_predicting_nan_fails_with_a_clear_error():
    from sb3_fdmarl.moc import masked_gaussian_nll

    mean, std, targets, mask = th.zeros(4, 2, 3), th.ones(4, 2, 3), th.zeros(4, 2, 3), th.ones(4, 2)
    assert masked_gaussian_nll(mean, std, targets, mask).isfinite()
    mean[1, 0, 2] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        masked_gaussian_nll(mean, std, targets, mask)
