"""Batched calls over only the rows that count: each agent's useful steps, agents of similar counts together.

Traffic Junction fills its lowest free car slots first, so some agents act in almost every step and others
rarely. A stacked call pads every agent to the largest count; bucketing agents by count keeps the padding
small. Padded rows are rows whose flag is False: they must contribute nothing (zero masks).
"""

from typing import NamedTuple

import numpy as np
import torch as th


class RowBucket(NamedTuple):
    members: th.Tensor
    """``(n,)`` agent indices"""
    rows: th.Tensor
    """``(n, width)`` row indices of each member, its flagged rows first"""
    flagged: th.Tensor
    """``(n, width)`` bool, False on padding"""


def row_buckets(flags: np.ndarray, ratio: float = 0.6) -> list[RowBucket]:
    """
    Buckets of the agents with at least one flagged row, largest count first; within a bucket the smallest count
    is at least ``ratio`` times the largest.

    :param flags: ``(N, B)`` bool, the rows of each agent that count
    """
    counts = flags.sum(1)
    groups: list[list[int]] = []
    for index in np.argsort(-counts, kind="stable"):
        if counts[index] == 0:
            break
        if groups and counts[index] >= ratio * counts[groups[-1][0]]:
            groups[-1].append(int(index))
        else:
            groups.append([int(index)])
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
    tensor = tensor[bucket.members]
    rows = bucket.rows
    index = rows.reshape(*rows.shape, *([1] * (tensor.dim() - 2))).expand(*rows.shape, *tensor.shape[2:])
    return tensor.gather(1, index)


def bucket_weights(
    weights: dict[str, list[tuple[th.Tensor, th.Tensor]]], bucket: RowBucket
) -> dict[str, list[tuple[th.Tensor, th.Tensor]]]:
    """The members' slices of stacked weights (differentiable)."""
    members = bucket.members
    return {name: [(weight[members], bias[members]) for weight, bias in layers] for name, layers in weights.items()}
