"""A categorical action head over a product of sub-actions, for ``Discrete`` spaces that encode several choices.

An mpe2 agent that both moves and speaks picks one of ``dim_c * 5`` actions, ``say * 5 + move``: a flat categorical
learns each (say, move) pair on its own, so what it learns about a move under one symbol does not carry to the other
nine. :class:`FactoredActionNet` gives one categorical per factor (logits of ``sum(factors)`` units, SB3's
``MultiCategoricalDistribution`` for ``MultiDiscrete`` spaces does the same) and returns the log-probabilities of
every joint action, so the action space, the stored actions, sampling, masks and the entropy of the joint
distribution stay those of the ``Discrete`` space.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch as th
from gymnasium import spaces
from torch import nn


def check_action_factors(factors: Sequence[int], action_space: spaces.Space) -> list[int]:
    """
    :param factors: sizes of the sub-actions, most significant first (``action = i_0 * f_1 * f_2 ... + i_last``)
    :param action_space: the agent's action space
    :return: the factors as a list
    :raises ValueError: unless ``action_space`` is ``Discrete`` with ``n`` equal to the product of two or more
        factors of at least 2
    """
    factors = [int(factor) for factor in factors]
    if not isinstance(action_space, spaces.Discrete):
        raise ValueError(f"action_factors needs a Discrete action space, got {action_space}")
    if len(factors) < 2 or min(factors) < 2 or math.prod(factors) != int(action_space.n):
        raise ValueError(
            f"action_factors must be two or more sizes >= 2 whose product is the number of actions "
            f"({int(action_space.n)}), got {factors}"
        )
    return factors


def joint_log_probs(logits: th.Tensor, factors: Sequence[int]) -> th.Tensor:
    """
    Log-probabilities of every joint action from the factors' logits, in the ``Discrete`` space's order.

    :param logits: ``(..., sum(factors))``, the factors' logits one after the other
    :param factors: sizes of the sub-actions, most significant first
    :return: ``(..., prod(factors))``
    """
    chunks = [chunk.log_softmax(-1) for chunk in logits.split(list(factors), dim=-1)]
    joint = chunks[0]
    for chunk in chunks[1:]:
        joint = (joint.unsqueeze(-1) + chunk.unsqueeze(-2)).flatten(-2)
    return joint


class FactoredActionNet(nn.Module):
    """
    The action head of a factored categorical: a linear layer to every factor's logits, then :func:`joint_log_probs`.

    Its output is a valid logits vector for SB3's ``CategoricalDistribution`` (already normalized).

    :param latent_dim: size of the actor latent
    :param factors: sizes of the sub-actions, most significant first
    """

    def __init__(self, latent_dim: int, factors: Sequence[int]):
        super().__init__()
        self.factors = [int(factor) for factor in factors]
        self.linear = nn.Linear(latent_dim, sum(self.factors))

    def forward(self, latent: th.Tensor) -> th.Tensor:
        return joint_log_probs(self.linear(latent), self.factors)
