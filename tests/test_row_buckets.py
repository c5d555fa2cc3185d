import itertools

import numpy as np
import pytest
import torch as th

from sb3_fdmarl.team.row_buckets import gather_rows, row_buckets


def _cost(groups: list[list[int]], counts: np.ndarray, call_cost_rows: float) -> float:
    return sum(call_cost_rows + len(group) * max(counts[group]) for group in groups)


def _cheapest_split(counts: np.ndarray, call_cost_rows: float) -> float:
    """Brute force over every split of the agents sorted by count into consecutive buckets."""
    order = [int(i) for i in np.argsort(-counts, kind="stable") if counts[i] > 0]
    best = np.inf
    for cuts in itertools.product([False, True], repeat=max(len(order) - 1, 0)):
        groups, current = [], [order[0]]
        for index, cut in zip(order[1:], cuts, strict=True):
            if cut:
                groups.append(current)
                current = []
            current.append(index)
        groups.append(current)
        best = min(best, _cost(groups, counts, call_cost_rows))
    return best


@pytest.mark.parametrize("call_cost_rows", [0.0, 16.0, 256.0, 1e6])
@pytest.mark.parametrize("seed", range(6))
def test_buckets_cover_every_flagged_row_once_at_the_least_modelled_cost(seed: int, call_cost_rows: float) -> None:
    rng = np.random.default_rng(seed)
    n_agents, n_rows = 7, 40
    flags = rng.random((n_agents, n_rows)) < rng.random((n_agents, 1))
    flags[rng.integers(n_agents)] = False  # an agent without a flagged row is in no bucket
    buckets = row_buckets(flags, call_cost_rows)
    members = [k for bucket in buckets for k in bucket.members.tolist()]
    assert sorted(members) == [k for k in range(n_agents) if flags[k].any()]
    values = th.arange(n_agents * n_rows).reshape(n_agents, n_rows, 1)
    for bucket in buckets:
        gathered = gather_rows(values, bucket).squeeze(-1)
        for member, rows, flagged, picked in zip(bucket.members, bucket.rows, bucket.flagged, gathered, strict=True):
            kept = set(picked[flagged].tolist())
            assert kept == set(values[member, flags[member], 0].tolist())  # every flagged row, once
            assert not flags[member][rows[~flagged]].any()  # padding is never a flagged row
    counts = flags.sum(1)
    groups = [bucket.members.tolist() for bucket in buckets]
    assert _cost(groups, counts, call_cost_rows) == pytest.approx(_cheapest_split(counts, call_cost_rows))


def test_call_cost_trades_buckets_for_padding() -> None:
    flags = np.zeros((3, 100), dtype=bool)
    for agent, count in enumerate((100, 60, 10)):
        flags[agent, :count] = True
    assert [len(bucket.members) for bucket in row_buckets(flags, 0.0)] == [1, 1, 1]
    assert [len(bucket.members) for bucket in row_buckets(flags, 1e6)] == [3]
    assert [bucket.members.tolist() for bucket in row_buckets(flags, 50.0)] == [[0, 1], [2]]


@pytest.mark.parametrize("trailing", [(), (3,), (2, 5)], ids=["2d", "3d", "4d"])
def test_gather_rows_picks_each_members_rows_of_any_width(trailing: tuple[int, ...]) -> None:
    rng = np.random.default_rng(0)
    flags = rng.random((5, 9)) < 0.5
    flags[:, 0] = True
    values = th.randn(9, 5, *trailing).transpose(0, 1).requires_grad_()  # not contiguous, and differentiable
    reference = values.detach().clone().requires_grad_()
    for bucket in row_buckets(flags, 0.0):
        gathered = gather_rows(values, bucket)
        expected = th.stack([reference[member, rows] for member, rows in zip(bucket.members, bucket.rows, strict=True)])
        assert th.equal(gathered, expected)
        weights = th.randn(gathered.shape)
        (gathered * weights).sum().backward()
        (expected * weights).sum().backward()
    assert values.grad is not None and reference.grad is not None
    assert th.allclose(values.grad, reference.grad)
