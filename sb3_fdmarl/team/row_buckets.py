"""Batched calls over only the rows that count: each agent's useful steps, agents of similar counts together.

Traffic Junction fills its lowest free car slots first, so some agents act in almost every step and others
rarely. A stacked call pads every agent to the largest count; bucketing agents by count keeps the padding
small, and each bucket is one more call: :func:`row_buckets` weighs the two. Padded rows are rows whose flag is
False: they must contribute nothing (zero masks).
"""

from typing import NamedTuple

import numpy as np
import torch as th

DEFAULT_CALL_COST_ROWS = 256.0
"""Fixed cost of one batched call in padded rows (measured on Traffic Junction easy and hard, 64-64 MLPs, CPU)."""


class RowBucket(NamedTuple):
    members: th.Tensor
    """``(n,)`` agent indices"""
    rows: th.Tensor
    """``(n, width)`` row indices of each member, its flagged rows first"""
    flagged: th.Tensor
    """``(n, width)`` bool, False on padding"""


def row_buckets(flags: np.ndarray, call_cost_rows: float = DEFAULT_CALL_COST_ROWS) -> list[RowBucket]:
    """
    Buckets of the agents with at least one flagged row, largest count first, that minimise the modelled cost of
    the batched calls: each bucket costs ``call_cost_rows`` (the fixed cost of one more call, in rows) plus its
    padded rows (members times the largest count). Agents sorted by count, the best split into consecutive
    buckets is found exactly by dynamic programming.

    :param flags: ``(N, B)`` bool, the rows of each agent that count
    :param call_cost_rows: the fixed cost of one call, in padded rows
    """
    counts = flags.sum(1)
    order = [int(index) for index in np.argsort(-counts, kind="stable") if counts[index] > 0]
    sorted_counts = counts[order]
    # best[i]: the cheapest split of the first i agents; start[i]: where its last bucket starts.
    best = np.zeros(len(order) + 1)
    start = np.zeros(len(order) + 1, dtype=int)
    for end in range(1, len(order) + 1):
        costs = [best[first] + call_cost_rows + (end - first) * sorted_counts[first] for first in range(end)]
        start[end] = int(np.argmin(costs))
        best[end] = costs[start[end]]
    groups: list[list[int]] = []
    end = len(order)
    while end > 0:
        groups.insert(0, order[start[end] : end])
        end = start[end]
    buckets = []
    for members in groups:
        width = int(counts[members[0]])
        rows = np.argsort(~flags[members], axis=1, kind="stable")[:, :width]
        buckets.append(
            RowBucket(th.as_tensor(members), th.as_tensor(rows), th.as_tensor(np.take_along_axis(flags[members], rows, 1)))
        )
    return buckets


def gather_rows(tensor: th.Tensor, bucket: RowBucket) -> th.Tensor:
    """The bucket's rows of ``tensor`` ``(N, B, ...)`` (all agents): ``(n, width, ...)``."""
    rows = bucket.rows.to(tensor.device)
    if tensor.dim() == 2:
        return tensor[bucket.members].gather(1, rows)
    # Whole rows of the flattened tensor: on CPU, 4-25x faster than a gather along dim 1 with an expanded index.
    flat_rows = bucket.members.to(tensor.device).unsqueeze(1) * tensor.shape[1] + rows
    selected = tensor.flatten(0, 1).index_select(0, flat_rows.reshape(-1))  # flatten: also for (N, B, 0)
    return selected.view(*rows.shape, *tensor.shape[2:])


def bucket_weights(
    weights: dict[str, list[tuple[th.Tensor, th.Tensor]]], bucket: RowBucket
) -> dict[str, list[tuple[th.Tensor, th.Tensor]]]:
    """The members' slices of stacked weights (differentiable)."""
    members = bucket.members
    n_agents = next((len(layers[0][0]) for layers in weights.values() if layers), None)
    if n_agents is None or (len(members) == n_agents and bool((members == th.arange(n_agents)).all())):
        return weights  # every agent in order (or no layers at all): the stacked weights themselves
    # type(layers): sigmoid-form weights stay marked as such
    return {
        name: type(layers)((weight[members], bias[members]) for weight, bias in layers) for name, layers in weights.items()
    }
