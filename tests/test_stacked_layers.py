import pytest
import torch as th
from torch import nn

from sb3_fdmarl.team.row_buckets import bucket_weights, row_buckets
from sb3_fdmarl.team.stacked_layers import SigmoidFormWeights, StackedSequential

N_AGENTS, BATCH = 3, 7


def _agents_mlps(activation: type[nn.Module], ends_with_activation: bool) -> list[nn.Sequential]:
    th.manual_seed(0)
    mlps = []
    for _ in range(N_AGENTS):
        layers = [nn.Linear(5, 16), activation(), nn.Linear(16, 16), activation(), nn.Linear(16, 4)]
        if ends_with_activation:
            layers.append(activation())
        mlps.append(nn.Sequential(*layers))
    return mlps


def _inputs() -> th.Tensor:
    return th.randn(N_AGENTS, BATCH, 5, generator=th.Generator().manual_seed(1)) * 3.0


@pytest.mark.parametrize("ends_with_activation", [False, True])
def test_sigmoid_form_computes_each_agents_tanh_mlp(ends_with_activation):
    mlps = _agents_mlps(nn.Tanh, ends_with_activation)
    stacked = StackedSequential(mlps)
    weights = stacked.stack_sigmoid_form()
    assert isinstance(weights, SigmoidFormWeights)
    x = _inputs()
    with th.no_grad():
        out = stacked(x, weights)
        expected = th.stack([mlp(x[k]) for k, mlp in enumerate(mlps)])
        plain = stacked(x, stacked.stack())
    th.testing.assert_close(out, expected, atol=1e-6, rtol=0)
    th.testing.assert_close(plain, expected, atol=1e-6, rtol=0)


def test_sigmoid_form_after_a_first_layer_computed_outside():
    # How the influence estimate uses it: the first layer's output is assembled from its weights by the caller.
    mlps = _agents_mlps(nn.Tanh, ends_with_activation=False)
    stacked = StackedSequential(mlps)
    weights = stacked.stack_sigmoid_form()
    x = _inputs()
    weight, bias = weights[0]
    with th.no_grad():
        first = th.baddbmm(bias, x, weight)
        out = stacked.after_first_linear(first, weights)
        expected = th.stack([mlp(x[k]) for k, mlp in enumerate(mlps)])
    th.testing.assert_close(out, expected, atol=1e-6, rtol=0)
    th.testing.assert_close(first, th.baddbmm(bias, x, weight))  # the caller's tensor is not changed in place


@pytest.mark.parametrize("activation", [nn.ReLU, nn.ELU])
def test_other_activations_keep_the_plain_weights(activation):
    mlps = _agents_mlps(activation, ends_with_activation=False)
    stacked = StackedSequential(mlps)
    weights = stacked.stack_sigmoid_form()
    assert not isinstance(weights, SigmoidFormWeights)
    x = _inputs()
    with th.no_grad():
        expected = th.stack([mlp(x[k]) for k, mlp in enumerate(mlps)])
        th.testing.assert_close(stacked(x, weights), expected, atol=1e-6, rtol=0)


def test_a_net_without_activations_keeps_the_plain_weights():
    stacked = StackedSequential([nn.Linear(5, 2) for _ in range(N_AGENTS)])
    assert not isinstance(stacked.stack_sigmoid_form(), SigmoidFormWeights)


def test_a_buckets_slice_of_sigmoid_form_weights_stays_sigmoid_form():
    mlps = _agents_mlps(nn.Tanh, ends_with_activation=True)
    stacked = StackedSequential(mlps)
    weights = {"net": stacked.stack_sigmoid_form()}
    flags = th.tensor([[True] * BATCH, [False] * BATCH, [True, True] + [False] * (BATCH - 2)]).numpy()
    x = _inputs()
    for bucket in row_buckets(flags, call_cost_rows=0.0):
        members = bucket.members.tolist()
        sliced = bucket_weights(weights, bucket)["net"]
        assert isinstance(sliced, SigmoidFormWeights)
        with th.no_grad():
            out = stacked(x[bucket.members], sliced)
            expected = th.stack([mlps[k](x[k]) for k in members])
        th.testing.assert_close(out, expected, atol=1e-6, rtol=0)
