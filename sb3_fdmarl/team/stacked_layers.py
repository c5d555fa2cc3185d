"""Layers of several agents run as one batched call, from each agent's own modules.

The weights of ``N`` structurally identical ``nn.Linear`` layers (one per agent) are stacked along a leading
agent axis and applied with one ``torch.baddbmm`` (the ``VectorizedLinear`` idea of ensemble critics, e.g.
tinkoff-ai/CORL ``algorithms/offline/edac.py``). The parameters stay in the agents' own modules: ``th.stack``
is differentiable, so a backward pass through a stacked layer writes every agent's gradient into that agent's
own ``.grad``, and agent ``j``'s loss has exactly zero gradient on agent ``k``'s weights.

For the no-gradient calls of a rollout (decisions, values, the influence estimate) a tanh MLP can run in its
*sigmoid form* (:meth:`StackedSequential.stack_sigmoid_form`): ``tanh(z) = 2 sigmoid(2z) - 1``, with the factors
folded into the weights, so that each hidden layer is one ``baddbmm`` and one in-place ``sigmoid_``. The function
is the same up to float rounding (~1e-7); on this machine's torch CPU build ``tanh`` costs about four times a
``sigmoid_``, and as much as the ``baddbmm`` of a 64-wide layer.
"""

from collections.abc import Sequence

import torch as th
from torch import nn

ACTIVATIONS = (nn.Tanh, nn.ReLU, nn.LeakyReLU, nn.ELU, nn.GELU, nn.SiLU, nn.Sigmoid, nn.Identity)
"""Parameter-free elementwise modules a stacked MLP may contain."""

StackedWeights = list[tuple[th.Tensor, th.Tensor]]


class SigmoidFormWeights(list):
    """Stacked weights of a tanh MLP in its sigmoid form (from :meth:`StackedSequential.stack_sigmoid_form`)."""


def linear_signature(module: nn.Module) -> tuple:
    """What must match for layers to stack: the sequence of linear shapes and activation types."""
    modules = list(module) if isinstance(module, nn.Sequential) else [module]
    signature: list[tuple] = []
    for layer in modules:
        if isinstance(layer, nn.Linear):
            signature.append(("linear", layer.in_features, layer.out_features, layer.bias is not None))
        elif isinstance(layer, ACTIVATIONS):
            signature.append(("activation", type(layer).__name__, repr(layer)))
        else:
            return ("unsupported", type(layer).__name__)
    return tuple(signature)


def is_stackable(module: nn.Module) -> bool:
    """Whether ``module`` is an ``nn.Linear`` or an ``nn.Sequential`` of linear layers (with bias) and activations."""
    signature = linear_signature(module)
    if signature and signature[0] == "unsupported":
        return False
    return all(entry[0] != "linear" or entry[3] for entry in signature)


class StackedSequential:
    """
    ``N`` agents' copies of one linear / MLP architecture, evaluated as one batched call.

    :param modules: one ``nn.Linear`` or ``nn.Sequential`` per agent, all with the same :func:`linear_signature`
    """

    def __init__(self, modules: Sequence[nn.Module]):
        signatures = {linear_signature(module) for module in modules}
        if len(signatures) != 1 or not all(is_stackable(module) for module in modules):
            raise ValueError(f"cannot stack modules of different or unsupported architectures: {signatures}")
        per_agent = [list(module) if isinstance(module, nn.Sequential) else [module] for module in modules]
        # For each position: the agents' linear layers, or the (shared, parameter-free) activation.
        self.layers: list[list[nn.Linear] | nn.Module] = []
        for position, first in enumerate(per_agent[0]):
            if isinstance(first, nn.Linear):
                self.layers.append([layers[position] for layers in per_agent])  # type: ignore[misc]
            else:
                self.layers.append(first)
        if not per_agent[0] or not isinstance(per_agent[0][0], nn.Linear):
            self.first_in_features = None
        else:
            self.first_in_features = per_agent[0][0].in_features
        self.out_features = next(
            (layers[-1].out_features for layers in reversed(self.layers) if isinstance(layers, list)), None
        )
        # The sigmoid form needs every activation to be a tanh right after a linear layer.
        activations = [position for position, layer in enumerate(self.layers) if not isinstance(layer, list)]
        self.tanh_only = bool(activations) and all(
            type(self.layers[position]) is nn.Tanh and position > 0 and isinstance(self.layers[position - 1], list)
            for position in activations
        )

    def parameters(self) -> list[th.Tensor]:
        return [
            p for layers in self.layers if isinstance(layers, list) for layer in layers for p in (layer.weight, layer.bias)
        ]

    def stack(self) -> StackedWeights:
        """``[(weight (N, in, out), bias (N, 1, out)), ...]`` for every linear position (differentiable)."""
        return [
            (
                th.stack([layer.weight for layer in layers]).transpose(1, 2),
                th.stack([layer.bias for layer in layers]).unsqueeze(1),
            )
            for layers in self.layers
            if isinstance(layers, list)
        ]

    def stack_sigmoid_form(self) -> StackedWeights:
        """
        The weights of :meth:`stack` rewritten so that every ``tanh`` becomes a ``sigmoid`` (no gradient; for
        rollouts): a linear layer that feeds a tanh computes ``2z`` (weight and bias doubled), and one that reads
        ``u = 2s - 1`` from a sigmoid ``s`` takes ``s`` itself (weight doubled, bias minus the weight's column sums).
        Nets with other activations, or none, get the plain weights of :meth:`stack`.
        """
        with th.no_grad():
            weights = self.stack()
            if not self.tanh_only:
                return weights
            rewritten = SigmoidFormWeights()
            linear = iter(weights)
            for position, layers in enumerate(self.layers):
                if not isinstance(layers, list):
                    continue
                weight, bias = next(linear)
                if position > 0 and not isinstance(self.layers[position - 1], list):  # reads a sigmoid
                    weight, bias = 2.0 * weight, bias - weight.sum(1, keepdim=True)
                if position + 1 < len(self.layers) and not isinstance(self.layers[position + 1], list):  # feeds one
                    weight, bias = 2.0 * weight, 2.0 * bias
                rewritten.append((weight, bias))
            return rewritten

    def __call__(self, x: th.Tensor, weights: StackedWeights) -> th.Tensor:
        """
        :param x: ``(N, batch, in_features)``, agent ``k``'s inputs in row ``k``
        :param weights: from :meth:`stack`
        :return: ``(N, batch, out_features)``
        """
        return self.after_first_linear(x, weights, start=0)

    def after_first_linear(self, x: th.Tensor, weights: StackedWeights, start: int = 1) -> th.Tensor:
        """
        The layers from position ``start`` on (default: all but the first linear layer, whose output ``x`` is).

        :param x: ``(N, batch, .)`` input of layer ``start`` (for sigmoid-form weights and ``start`` 1, the first
            layer's output computed with those weights)
        :param weights: from :meth:`stack` or :meth:`stack_sigmoid_form`, all linear positions
        """
        linear = iter(weights[1:] if start == 1 else weights)
        sigmoid_form = isinstance(weights, SigmoidFormWeights)
        own_output = False  # whether x is a tensor this call made (then activations may work in place)
        for layers in self.layers[start:]:
            if isinstance(layers, list):
                weight, bias = next(linear)
                x = th.baddbmm(bias, x, weight)
                own_output = True
            elif sigmoid_form:
                x = x.sigmoid_() if own_output else x.sigmoid()
                own_output = True
            else:
                x = layers(x)
        if sigmoid_form and not isinstance(self.layers[-1], list):  # the net's output is a tanh's: back from 2s - 1
            x = x.mul_(2.0).sub_(1.0)
        return x
