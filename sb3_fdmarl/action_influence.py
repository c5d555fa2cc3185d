"""
Action influence: the causal effect of an agent's message on what its partners *do*, from what the agent receives.

Eq. (2) of the paper scores a message ``c_t^k`` by how much it changes the partners' next messages ``c_{t+1}^j``.
When a partner's message head reads its inbox, the largest change is a partner that resends what it heard: eq. (2)
pays for being echoed. The action influence scores ``c_t^k`` by its effect on partner ``j``'s message one step
later, ``c_{t+2}^j`` (heard at ``t+3``), with everything ``j`` *hears* at ``t+2`` held fixed:

.. code-block:: text

    i_t^k = sum_j clip(KL[ q_j(c_{t+2}^j | L_j, c_t^k) || (1/M) sum_m q_j(c_{t+2}^j | L_j, c~_m) ], 0, clip)
    L_j   = (F_{t+1}^k, c_{t+1}^k, cbar_{t+2}^k with j's own slot zeroed)

``F_{t+1}^k`` are the agent's own features at ``t+1`` (its observation and inbox), ``c_{t+1}^k`` its own next
message and ``cbar_{t+2}^k`` the messages it received at ``t+2``: together, every message ``j`` hears at ``t+2``
(``j`` hears the others' ``t+1`` messages, which ``k`` hears too, and ``k``'s own). The counterfactuals ``c~_m`` are
drawn from ``k``'s own message policy at ``t``. With ``j``'s inbox held fixed, a path from ``c_t^k`` to
``c_{t+2}^j`` through what ``j`` hears is blocked, so an echo (of ``k``'s message, or of a third agent's echo of
it) scores nothing; what remains goes through ``j`` itself: the action ``a_{t+1}^j`` it took after hearing
``c_t^k``, which changes its observation at ``t+2`` (its position, its last action) and so what its message says.

``q_j`` is the agent's own model (:class:`~sb3_fdmarl.moc.ModelOfOtherCommunication` over the context ``L_j`` and
the agent's message), trained by Gaussian NLL on the messages received at ``t+3``: everything it reads is the
agent's own data or a message it received. The last step of a rollout earns no action influence (``c_{t+1}^k``
and ``cbar_{t+2}^k`` are in the next rollout), nor does a step whose agent's life ends before ``t+2``. The blocking
holds for partners whose message at ``t+2`` reads inputs of ``t+2`` only (``MlpCommPolicy``): a windowed partner
(``LstmCommPolicy``) also reads its inbox of ``t+1``, which holds ``c_t^k``, so an echo through its memory still
scores; and with ``message_dropout`` the context holds what ``k`` heard, not what ``j`` heard.
"""

from typing import NamedTuple

import numpy as np
import torch as th
import torch.nn.functional as F
from stable_baselines3.common.type_aliases import PyTorchObs
from torch import nn

from sb3_fdmarl.comm_batches import MocBatch
from sb3_fdmarl.influence import KLEstimator, influence_from_predictions
from sb3_fdmarl.moc import ModelOfOtherCommunication, masked_gaussian_nll, moc_gaussian

INFLUENCE_TARGETS = ("message", "action")
"""``"message"``: the paper's eq. (2), the partners' next messages; ``"action"``: this module's action influence."""
COUNTERFACTUAL_MESSAGES = ("policy", "marginal")
"""Where counterfactual messages come from: the agent's message policy at the step, or what it sent at other steps."""


def action_context_dim(features_dim: int, comm_dim: int, n_other_agents: int) -> int:
    """Width of one partner's context ``L_j``: own features, own next message and the received messages."""
    return features_dim + comm_dim * (1 + n_other_agents)


class ActionInfluenceBatch(NamedTuple):
    """One rollout's inputs of the action influence, steps flattened (``B = n_steps * n_envs``)."""

    current_obs: PyTorchObs
    actions: th.Tensor  # (B,) or (B, action_dim), the stored actions
    contexts: th.Tensor  # (B, n_other_agents, context_dim), one context L_j per partner
    sent_messages: th.Tensor  # (B, comm_dim), squashed
    receivers: th.Tensor  # (B, n_other_agents), partners that can answer
    valid: np.ndarray  # (n_steps, n_envs), 0 where the step earns no influence


def partner_contexts(features: th.Tensor, own_next_messages: th.Tensor, received: th.Tensor) -> th.Tensor:
    """
    The contexts ``L_j`` of every partner ``j``.

    :param features: ``(B, features_dim)`` own features at ``t+1``
    :param own_next_messages: ``(B, d)`` own squashed message at ``t+1``
    :param received: ``(B, n_other_agents, d)`` squashed messages received at ``t+2``
    :return: ``(B, n_other_agents, context_dim)``; row ``j`` has slot ``j`` of ``received`` zeroed
    """
    batch, n_others, _ = received.shape
    others = 1.0 - th.eye(n_others, dtype=received.dtype, device=received.device)  # (j, slot)
    heard = (others[None, :, :, None] * received[:, None]).reshape(batch, n_others, -1)  # (B, j, n_others * d)
    shared = th.cat([features, own_next_messages], dim=-1)[:, None].expand(batch, n_others, -1)
    return th.cat([shared, heard], dim=-1)


def pair_predictions(
    moc: ModelOfOtherCommunication, contexts: th.Tensor, partners: th.Tensor, own_messages: th.Tensor
) -> tuple[th.Tensor, th.Tensor]:
    """
    The predicted message distribution of the partner of each (step, partner) pair, from that partner's context:
    ``moc(context, own_message)`` restricted to the pair's partner.

    The first layer's context part is computed once for all the messages that share a context (``own_messages``
    may have a leading axis of counterfactuals), and the last layer computes only the pair's partner's rows.

    :param moc: a MOC whose features are the contexts (``features_dim`` = :func:`action_context_dim`)
    :param contexts: ``(P, context_dim)`` each pair's context ``L_j``
    :param partners: ``(P,)`` each pair's partner slot ``j``
    :param own_messages: ``(..., P, comm_dim)`` the agent's (actual or counterfactual) squashed messages at ``t``
    :return: mean and std, each ``(..., P, comm_dim)``
    """
    layers = list(moc.net)
    n_others, d = moc.n_other_agents, moc.comm_dim
    first, last = layers[0], layers[-1]
    assert isinstance(first, nn.Linear) and isinstance(last, nn.Linear)
    n_context = contexts.shape[-1]
    # the pair's partner's rows (mean and log-std) of the output layer, as moc_gaussian lays them out
    out_weight = last.weight.view(n_others, 2 * d, -1)[partners]  # (P, 2d, in)
    out_bias = last.bias.view(n_others, 2 * d)[partners]  # (P, 2d)
    if len(layers) == 1:  # no hidden layer: the first layer is the output layer
        from_context = th.einsum("pc,poc->po", contexts, out_weight[..., :n_context])
        out = from_context + th.einsum("...pm,pom->...po", own_messages, out_weight[..., n_context:]) + out_bias
    else:
        from_context = F.linear(contexts, first.weight[:, :n_context], first.bias)  # (P, H)
        hidden = from_context + F.linear(own_messages, first.weight[:, n_context:])
        for layer in layers[1:-1]:
            hidden = layer(hidden)
        out = th.einsum("...ph,poh->...po", hidden, out_weight) + out_bias
    mean, std = moc_gaussian(out, 1, d)
    return mean.squeeze(-2), std.squeeze(-2)


def action_influence(
    moc: ModelOfOtherCommunication,
    contexts: th.Tensor,
    own_messages: th.Tensor,
    counterfactual_messages: th.Tensor,
    receiver_mask: th.Tensor,
    estimator: KLEstimator = "mc",
    n_kl_samples: int = 16,
    clip: float = 10.0,
    generator: th.Generator | None = None,
) -> th.Tensor:
    """
    The action influence of each sent message (the module's equation), computed on the (step, partner) pairs of
    ``receiver_mask`` only.

    :param moc: the agent's action MOC
    :param contexts: ``(B, n_other_agents, context_dim)`` from :func:`partner_contexts`
    :param own_messages: ``(B, d)`` squashed messages actually sent at ``t``
    :param counterfactual_messages: ``(M, B, d)`` squashed counterfactual messages
    :param receiver_mask: ``(B, n_other_agents)``, 1 for partners that can answer (0 for every partner of a step that
        earns no influence)
    :param estimator: ``"mc"`` or ``"moment"``, as in :func:`~sb3_fdmarl.influence.influence_reward`
    :param n_kl_samples: Monte-Carlo samples per KL
    :param clip: upper clip of each pairwise KL
    :param generator: optional torch generator for the Monte-Carlo samples
    :return: ``(B,)`` influence rewards
    """
    steps, partners = th.nonzero(receiver_mask > 0, as_tuple=True)
    influence = th.zeros(receiver_mask.shape[0], dtype=own_messages.dtype, device=own_messages.device)
    if len(steps) == 0:
        return influence
    pair_contexts = contexts[steps, partners]
    mean, std = pair_predictions(moc, pair_contexts, partners, own_messages[steps])
    mixture_means, mixture_stds = pair_predictions(moc, pair_contexts, partners, counterfactual_messages[:, steps])
    ones = th.ones(len(steps), 1, dtype=mean.dtype, device=mean.device)
    pair_influence = influence_from_predictions(
        mean[:, None],
        std[:, None],
        mixture_means[:, :, None],
        mixture_stds[:, :, None],
        ones,
        estimator,
        n_kl_samples,
        clip,
        generator,
    )
    return influence.index_add(0, steps, pair_influence * receiver_mask[steps, partners])


def seeded_generator(seed: int | None, device: th.device | str) -> th.Generator:
    """
    The generator of an agent's counterfactual messages and Monte-Carlo samples, apart from torch's global one, so
    that estimating an influence or not leaves every other draw of the run as it was.

    :param seed: the agent's seed (``None``: drawn from torch's global generator)
    :param device: where the draws are made
    """
    generator = th.Generator(device=device)
    generator.manual_seed(int(th.randint(2**62, ())) if seed is None else seed + 7919)
    return generator


def action_moc_nll(moc: ModelOfOtherCommunication, batch: MocBatch) -> th.Tensor:
    """Gaussian NLL of the messages received at ``t+3`` under each partner's prediction from its own context."""
    steps, partners = th.nonzero(batch.target_mask > 0, as_tuple=True)
    mean, std = pair_predictions(moc, batch.features[steps, partners], partners, batch.own_messages[steps])
    return masked_gaussian_nll(mean, std, batch.targets[steps, partners], batch.target_mask[steps, partners])
