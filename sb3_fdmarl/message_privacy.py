"""
Differentially private messages: the Gaussian mechanism inside the sender, and its privacy accountant.

Each message an agent sends is, before it leaves the agent, clipped to L2 norm ``clip`` and perturbed by Gaussian noise
of std ``noise_multiplier * 2 * clip`` on every entry, then clipped into [-1, 1] (the channel's range; post-processing,
which costs no privacy). ``2 * clip`` is the L2 sensitivity of a clipped message: the most it can change when the
sender's observations change arbitrarily. So every message is a Gaussian mechanism with noise multiplier
``noise_multiplier`` on the sender's private data (its observations, and everything computed from them: its actions,
its parameters), whatever the function that computed the message, and whatever the receivers do with it.

What is protected is the sender's observations given the messages it sent. Not protected: its actions (the env and
the partners may see their effects) and the env's rewards. The guarantee of ``n`` messages is the adaptive composition
of ``n`` such mechanisms, which is exactly one Gaussian mechanism with noise multiplier ``noise_multiplier / sqrt(n)``
(Dong, Roth and Su 2019, "Gaussian Differential Privacy": ``sqrt(n) / noise_multiplier``-GDP); its ``(epsilon, delta)``
is computed from Google's ``dp-accounting`` (the exact privacy loss of a Gaussian mechanism; ``pip install
sb3_fdmarl[dp]``):

- **per episode**, with the policy fixed (evaluation, deployment): the messages the sender sent in one episode, of which
  :class:`GaussianMessageMechanism` counts the most any episode has had so far;
- **per lifetime**: every message the sender has sent, training included. While an agent learns, its parameters are a
  function of all its past observations, so the messages of later episodes also depend on an earlier episode's
  observations: during training, the lifetime epsilon is the guarantee for every episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from scipy import optimize, stats

NORM_FLOOR = 1e-12
DECODER_INPUTS = ("sent", "received")
MECHANISM_SEED_TAG = 0x6D7367  # "msg": a stream of its own, apart from the agent's other generators


def _gaussian_privacy_loss() -> Any:
    try:
        from dp_accounting.pld.privacy_loss_mechanism import GaussianPrivacyLoss
    except ImportError as error:
        raise ImportError(
            "differentially private messages need Google's dp-accounting for their privacy accountant: "
            "pip install 'sb3_fdmarl[dp]'"
        ) from error
    return GaussianPrivacyLoss


def gaussian_epsilon(noise_multiplier: float, n_messages: int, delta: float) -> float:
    """
    Epsilon of ``n_messages`` Gaussian mechanisms with ``noise_multiplier`` (noise std over L2 sensitivity) at ``delta``:
    the smallest epsilon whose delta, by ``dp-accounting``'s exact privacy loss of the equivalent single Gaussian
    mechanism (``GaussianPrivacyLoss.get_delta_for_epsilon``), is at most ``delta``.

    :param noise_multiplier: noise std divided by the L2 sensitivity, > 0
    :param n_messages: number of composed mechanisms, >= 0
    :param delta: the delta of the (epsilon, delta) guarantee, in (0, 1)
    :return: the epsilon (0 for no message, or when even epsilon = 0 meets ``delta``)
    """
    if n_messages == 0:
        return 0.0
    loss = _gaussian_privacy_loss()(standard_deviation=noise_multiplier / math.sqrt(n_messages), sensitivity=1.0)
    if loss.get_delta_for_epsilon(0.0) <= delta:
        return 0.0
    upper = 1.0
    while loss.get_delta_for_epsilon(upper) > delta:
        upper *= 2.0
    return float(optimize.brentq(lambda epsilon: loss.get_delta_for_epsilon(epsilon) - delta, 0.0, upper, xtol=1e-9))


def gaussian_mu(epsilon: float, delta: float) -> float:
    """
    The ``mu`` of the Gaussian mechanism (sensitivity over noise std; ``sqrt(n) / noise_multiplier`` for ``n`` messages)
    whose guarantee at ``delta`` is exactly ``epsilon``: the inverse of :func:`gaussian_epsilon`.

    :param epsilon: > 0
    :param delta: in (0, 1)
    :return: mu
    """
    return 1.0 / float(optimize.brentq(lambda z: gaussian_epsilon(z, 1, delta) - epsilon, 1e-3, 1e4, xtol=1e-10))


def information_bound_bits(epsilon: float, delta: float) -> float:
    """
    The most a sender's messages under an ``(epsilon, delta)`` guarantee of this mechanism can tell about its private
    data, in bits: the mutual information is at most the largest KL divergence between the messages' distributions on
    two inputs, ``mu^2 / 2`` nats for a ``mu``-Gaussian mechanism (the KL of two Gaussians ``mu`` stds apart).

    :param epsilon: the guarantee's epsilon (> 0)
    :param delta: its delta
    :return: the bound in bits
    """
    return gaussian_mu(epsilon, delta) ** 2 / 2.0 / math.log(2.0)


def total_variation_bound(noise_multiplier: float) -> float:
    """
    The most one message can change the distribution of anything computed from it, between any two observations of
    its sender: the total variation distance of two Gaussian mechanisms' outputs ``2 * clip`` apart,
    ``2 * Phi(1 / (2 * noise_multiplier)) - 1``. A receiver's action probabilities, say, can move by at most that
    much in response to all a sender's message says (however both learn); an attacker can guess a binary fact
    of the sender from one message with accuracy at most ``(1 + bound) / 2`` from a uniform prior.

    :param noise_multiplier: > 0
    :return: the bound, in (0, 1)
    """
    return float(2.0 * stats.norm.cdf(0.5 / noise_multiplier) - 1.0)


@dataclass(frozen=True)
class MessagePrivacy:
    """
    The settings of an agent's differentially private messages (see the module docstring).

    :param noise_multiplier: noise std over the L2 sensitivity ``2 * clip``; 0: no noise, no guarantee (the default)
    :param clip: L2 norm each message is clipped to before the noise, in (0, sqrt(comm_dim)] (``None``: sqrt(comm_dim),
        the largest norm a message in [-1, 1]^comm_dim has)
    :param delta: the delta of the reported (epsilon, delta), in (0, 1)
    """

    noise_multiplier: float = 0.0
    clip: float | None = None
    delta: float = 1e-5

    def __post_init__(self) -> None:
        for name, value in (("message_noise_multiplier", self.noise_multiplier), ("message_delta", self.delta)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if self.noise_multiplier < 0:
            raise ValueError(f"message_noise_multiplier must be >= 0 (0: no noise), got {self.noise_multiplier!r}")
        if not 0.0 < self.delta < 1.0:
            raise ValueError(f"message_delta must be in (0, 1), got {self.delta!r}")
        if self.clip is not None and (
            isinstance(self.clip, bool) or not isinstance(self.clip, (int, float)) or not self.clip > 0
        ):
            raise ValueError(f"message_clip must be a number > 0 or None (sqrt(comm_dim)), got {self.clip!r}")

    @property
    def enabled(self) -> bool:
        return self.noise_multiplier > 0


class GaussianMessageMechanism:
    """
    One sender's Gaussian mechanism (:meth:`release`) and its message counts, for :meth:`epsilon_per_episode` and
    :meth:`epsilon_lifetime`.

    :param privacy: the settings
    :param comm_dim: message length (> 0)
    :param seed: seed (or seed sequence) of the mechanism's own noise generator (it never touches torch's or NumPy's
        global one)
    """

    def __init__(self, privacy: MessagePrivacy, comm_dim: int, seed: int | list[int] | None = None):
        self.privacy = privacy
        self.comm_dim = comm_dim
        self.clip = float(privacy.clip) if privacy.clip is not None else math.sqrt(comm_dim)
        if self.clip > math.sqrt(comm_dim) + 1e-9:
            raise ValueError(
                f"message_clip={privacy.clip!r} exceeds sqrt(comm_dim) = {math.sqrt(comm_dim):.4g}, the largest norm of a "
                "message in [-1, 1]^comm_dim: it would clip nothing and add more noise than needed"
            )
        self.noise_std = privacy.noise_multiplier * 2.0 * self.clip
        self.rng = np.random.default_rng(seed)
        self.messages_sent = 0
        self.most_in_an_episode = 0
        self._episode_counts = np.zeros(0, dtype=np.int64)

    def clipped(self, messages: np.ndarray) -> np.ndarray:
        """``messages`` ``(n, comm_dim)`` scaled down to L2 norm at most ``clip`` (shorter ones unchanged)."""
        norms = np.linalg.norm(messages, axis=-1, keepdims=True)
        return messages * np.minimum(1.0, self.clip / np.maximum(norms, NORM_FLOOR))

    def release(self, messages: np.ndarray) -> np.ndarray:
        """
        The messages as they leave the sender: clipped, noised, clipped into [-1, 1]. Every row counts as a message
        sent (an absent sender's rows too: the count may only overstate what left the agent).

        :param messages: ``(n, comm_dim)`` one message per env copy
        :return: ``(n, comm_dim)`` float32
        """
        messages = np.asarray(messages, dtype=np.float64).reshape(-1, self.comm_dim)
        self.messages_sent += len(messages)
        noised = self.clipped(messages) + self.rng.normal(0.0, self.noise_std, messages.shape)
        return np.clip(noised, -1.0, 1.0).astype(np.float32)

    def count_episode_messages(self, sent: np.ndarray) -> None:
        """
        Count one message in the current episode of every env copy where ``sent`` (bool ``(n_envs,)``; the team's
        rollout calls it at every step).
        """
        sent = np.asarray(sent, dtype=bool)
        if len(self._episode_counts) != len(sent):
            self._episode_counts = np.zeros(len(sent), dtype=np.int64)
        self._episode_counts += sent

    def end_episodes(self, ended: np.ndarray) -> None:
        """Close the episodes of the copies where ``ended`` (bool ``(n_envs,)``): their counts enter the episode maximum."""
        ended = np.asarray(ended, dtype=bool)
        if len(self._episode_counts) != len(ended) or not ended.any():
            return
        self.most_in_an_episode = max(self.most_in_an_episode, int(self._episode_counts[ended].max()))
        self._episode_counts[ended] = 0

    def epsilon_per_episode(self, n_messages: int | None = None) -> float:
        """Epsilon of one episode's messages (default: the most any finished episode had so far)."""
        count = self.most_in_an_episode if n_messages is None else n_messages
        return gaussian_epsilon(self.privacy.noise_multiplier, count, self.privacy.delta)

    def epsilon_lifetime(self) -> float:
        """Epsilon of every message sent so far."""
        return gaussian_epsilon(self.privacy.noise_multiplier, self.messages_sent, self.privacy.delta)

    def state(self) -> dict[str, Any]:
        """What a saved agent keeps: the settings, the counts and both epsilons."""
        return {
            "noise_multiplier": self.privacy.noise_multiplier,
            "clip": self.clip,
            "delta": self.privacy.delta,
            "noise_std": self.noise_std,
            "messages_sent": self.messages_sent,
            "most_messages_in_an_episode": self.most_in_an_episode,
            "epsilon_per_episode": self.epsilon_per_episode(),
            "epsilon_lifetime": self.epsilon_lifetime(),
        }


def message_mechanism(agent: Any) -> GaussianMessageMechanism | None:
    """
    The Gaussian mechanism of a ``CommA2C`` agent from its ``message_*`` settings, with the counts it was saved with
    (``None`` without noise or without a channel). A new agent's noise generator is seeded from the agent's seed; a
    loaded agent that has sent messages draws fresh entropy from the operating system instead, so that no message
    after a load (a resumed run) reuses the noise of a message released before it.

    :param agent: the agent
    :return: the mechanism
    """
    privacy = MessagePrivacy(agent.message_noise_multiplier, agent.message_clip, agent.message_delta)
    if not privacy.enabled or agent.comm_dim == 0:
        return None
    messages_sent, most_in_an_episode = (int(count) for count in agent.message_privacy_counts)
    seed = None if agent.seed is None or messages_sent > 0 else [int(agent.seed), MECHANISM_SEED_TAG]
    mechanism = GaussianMessageMechanism(privacy, agent.comm_dim, seed)
    mechanism.messages_sent, mechanism.most_in_an_episode = messages_sent, most_in_an_episode
    return mechanism


def decoder_channel(agent: Any) -> tuple[float, float]:
    """
    The clip and noise std of the channel an agent's message decoder is trained through (``CommA2C``'s
    ``message_decoder_input``): the agent's own mechanism for ``"received"``, none (``(inf, 0)``) for ``"sent"`` or
    without noise.

    :param agent: a ``CommA2C`` agent
    :return: ``(clip, noise_std)``
    """
    mechanism = agent.message_mechanism
    if agent.message_decoder_input == "sent" or mechanism is None:
        return math.inf, 0.0
    return mechanism.clip, mechanism.noise_std


def received_message(messages: th.Tensor, clip: float | th.Tensor = math.inf, noise_std: float | th.Tensor = 0.0) -> th.Tensor:
    """
    What a receiver gets for ``messages``, as a differentiable function of them: the torch counterpart of
    :meth:`GaussianMessageMechanism.release`, with fresh noise from torch's generator. The identity for the defaults.

    :param messages: ``(..., comm_dim)`` squashed messages
    :param clip: L2 norm the messages are clipped to (a tensor broadcastable to ``(..., 1)`` for one per agent)
    :param noise_std: the noise's std (idem)
    :return: the received messages, same shape
    """
    if not isinstance(noise_std, th.Tensor) and noise_std == 0 and not isinstance(clip, th.Tensor) and clip == math.inf:
        return messages
    norms = messages.norm(dim=-1, keepdim=True).clamp_min(NORM_FLOOR)
    clipped = messages * (th.minimum(norms, th.as_tensor(clip, dtype=norms.dtype)) / norms)  # no inf in the gradient
    return th.clamp(clipped + noise_std * th.randn_like(messages), -1.0, 1.0)
