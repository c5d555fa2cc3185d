"""The counterfactual influence of every agent of a stacked group, in batched calls over the steps that count."""

from typing import Any

import numpy as np
import torch as th

from sb3_fdmarl.comm_batches import InfluenceBatch
from sb3_fdmarl.influence import influence_from_predictions
from sb3_fdmarl.moc import moc_gaussian
from sb3_fdmarl.team.row_buckets import bucket_weights, gather_rows, row_buckets
from sb3_fdmarl.team.stacked_layers import StackedWeights
from sb3_fdmarl.team.stacked_networks import StackedNetworks

INFLUENCE_FIELDS = ("actions", "next_features", "sent_messages", "receivers")
COUNTERFACTUAL_ROWS_PER_CHUNK = 16384
"""Counterfactual MOC rows (agents x counterfactuals x steps) per call: a bucket's steps go through the MOC and the
KL in chunks of about this many rows, so that the intermediates of one chunk stay in the CPU's cache (other devices:
one chunk)."""


def group_influence(group: StackedNetworks, agent_batches: list[InfluenceBatch | None]) -> list[np.ndarray]:
    """
    Every agent's influence rewards ``(n_steps, n_envs)`` for the rollout in its buffer, as
    :meth:`CommA2C.compute_influence_rewards` computes them, in batched calls.

    Only steps that earn influence (the agent acted and its life goes on) and have a partner that can answer go
    through the MOC, and only those pairs through the KL: the others are zero in both engines.

    :param group: the agents
    :param agent_batches: each agent's :meth:`CommA2C.influence_batch` (``None`` without a MOC)
    """
    if not group.has_moc:
        return [np.zeros_like(agent.rollout_buffer.rewards) for agent in group.agents]
    batches = [batch for batch in agent_batches if batch is not None]
    assert len(batches) == group.n_agents, "every agent of a group with MOCs has an influence batch"
    valid = np.stack([batch.valid.reshape(-1) for batch in batches]) > 0  # (N, B)
    current_obs: list[Any] = [batch.current_obs for batch in batches]
    inputs = {
        "x": group.features([{key: obs[key] for key in group.obs_keys} for obs in current_obs]),
        **{field: th.stack([getattr(batch, field) for batch in batches]) for field in INFLUENCE_FIELDS},
    }
    answered = (inputs["receivers"] > 0).any(-1).numpy()  # (N, B); a step nobody can answer has influence 0
    influence = th.zeros(valid.shape)
    for bucket in row_buckets(valid & answered):
        steps = {name: gather_rows(tensor, bucket) for name, tensor in inputs.items()}
        weights = bucket_weights(group.rollout_weights, bucket)
        assert group.rollout_log_std is not None, "start_rollout() stacks the weights the influence uses"
        log_std = group.rollout_log_std[bucket.members]
        n_members, width = bucket.rows.shape
        chunk = max(1, COUNTERFACTUAL_ROWS_PER_CHUNK // (n_members * group.agents[0].n_counterfactuals))
        if steps["x"].device.type != "cpu":
            chunk = width
        values = th.cat(
            [
                _influence_of_steps(
                    group,
                    {name: tensor[:, start : start + chunk] for name, tensor in steps.items()},
                    bucket.flagged[:, start : start + chunk],
                    weights,
                    log_std,
                )
                for start in range(0, width, chunk)
            ],
            dim=1,
        )
        influence[bucket.members] = influence[bucket.members].scatter(1, bucket.rows, values)
    return [row.numpy().reshape(batch.valid.shape) * batch.valid for row, batch in zip(influence, batches, strict=True)]


def _influence_of_steps(
    group: StackedNetworks,
    steps: dict[str, th.Tensor],
    flagged: th.Tensor,
    weights: dict[str, StackedWeights],
    log_std: th.Tensor,
) -> th.Tensor:
    """
    Influence of some of a bucket's steps.

    :param group: the agents
    :param steps: the steps' rows of the influence inputs, ``(n, width, ...)`` each
    :param flagged: ``(n, width)``, False on padding (influence 0)
    :param weights: the bucket members' stacked rollout weights
    :param log_std: ``(n, 1, d)`` their message log-stds
    :return: ``(n, width)``
    """
    first = group.agents[0]
    n_counterfactuals, d = first.n_counterfactuals, group.comm_dim
    with th.no_grad():
        x = steps["x"] if group.message_sees_inbox else group.without_inbox(steps["x"])
        mean = group.message_mean(group.nets["pi"](x, weights["pi"]), steps["actions"], weights)
        n_agents, width, _ = mean.shape
        noise = th.randn(n_agents, n_counterfactuals, width, d, generator=first.influence_generator)
        counterfactuals = th.tanh(mean.unsqueeze(1) + log_std.exp().unsqueeze(1) * noise)  # (n, M, W, d)
        receivers = steps["receivers"] * flagged.unsqueeze(-1)
        pair_agent, pair_step, pair_partner = th.nonzero(receivers > 0, as_tuple=True)
        influence = th.zeros(n_agents, width)
        if len(pair_agent) == 0:
            return influence
        next_features = steps["next_features"]
        own = group.nets["moc"](th.cat([next_features, steps["sent_messages"]], dim=-1), weights["moc"])
        own = own.reshape(n_agents, width, group.n_other_agents, 2 * d)[pair_agent, pair_step, pair_partner]  # (P, 2d)
        mixture = _moc_counterfactuals(group, next_features, counterfactuals, weights["moc"])  # (n, M, W, n_o, 2d)
        mixture = _pair_rows(mixture, pair_agent, pair_step, pair_partner)  # (M, P, 2d)
        own_mean, own_std = moc_gaussian(own, 1, d)
        mix_mean, mix_std = moc_gaussian(mixture, 1, d)
        pair_influence = influence_from_predictions(
            own_mean,
            own_std,
            mix_mean,
            mix_std,
            th.ones(len(pair_agent), 1),
            estimator=first.kl_estimator,
            n_kl_samples=first.n_kl_samples,
            clip=first.influence_clip,
            generator=first.influence_generator,
        )
        influence.index_put_((pair_agent, pair_step), pair_influence, accumulate=True)
    return influence


def _pair_rows(mixture: th.Tensor, pair_agent: th.Tensor, pair_step: th.Tensor, pair_partner: th.Tensor) -> th.Tensor:
    """
    ``mixture[pair_agent, :, pair_step, pair_partner].transpose(0, 1)`` as one ``index_select`` of whole rows (the
    advanced index with a slice between its index tensors costs 5-7x as much on CPU at TJ hard's shapes).

    :param mixture: ``(N, M, W, n_other_agents, F)`` the MOC's output given each counterfactual message
    :return: ``(M, P, F)`` the rows of the ``P`` pairs, counterfactual-major
    """
    n_agents, n_counterfactuals, width, n_partners, n_outputs = mixture.shape
    first = (pair_agent * n_counterfactuals * width + pair_step) * n_partners + pair_partner  # the rows of m = 0
    stride = th.arange(n_counterfactuals, device=mixture.device) * (width * n_partners)
    rows = (stride.unsqueeze(1) + first.unsqueeze(0)).reshape(-1)
    return mixture.reshape(-1, n_outputs).index_select(0, rows).view(n_counterfactuals, len(pair_agent), n_outputs)


def _moc_counterfactuals(
    group: StackedNetworks, features: th.Tensor, counterfactuals: th.Tensor, weights: StackedWeights
) -> th.Tensor:
    """
    The MOC's raw output given each counterfactual message: ``(N, W, F)`` features and ``(N, M, W, d)``
    messages to ``(N, M, W, n_other_agents, 2 * d)``. The features' part of the first layer is computed once.
    """
    n_agents, n_counterfactuals, width, d = counterfactuals.shape
    weight, bias = weights[0]
    n_features = features.shape[-1]
    from_features = th.baddbmm(bias, features, weight[:, :n_features])  # (N, W, H)
    from_messages = th.bmm(counterfactuals.reshape(n_agents, n_counterfactuals * width, d), weight[:, n_features:])
    hidden = (from_messages.reshape(n_agents, n_counterfactuals, width, -1) + from_features.unsqueeze(1)).flatten(1, 2)
    out = group.nets["moc"].after_first_linear(hidden, weights)
    return out.reshape(n_agents, n_counterfactuals, width, group.n_other_agents, 2 * d)
