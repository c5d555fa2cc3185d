"""Gradient clipping and optimizer steps of several agents in a few multi-tensor calls, each agent's math its own.

Calling ``clip_grad_norm_`` and ``optimizer.step()`` agent by agent costs one Python dispatch per parameter per
operation; on the small networks of a team that dispatch, not the arithmetic, is the cost. Here the norms of
every agent's gradients are one ``torch._foreach_norm`` call, and the agents' optimizers of one class and
settings are stepped as one torch optimizer of that class in its multi-tensor (``foreach``) implementation,
whose per-parameter state is read from and written to each agent's own optimizer. Nothing mixes agents: each
clip coefficient comes from that agent's gradients only, each parameter's update from its own gradient and
state, and the update equals a separate ``step()`` per agent (up to float rounding).
"""

from collections.abc import Iterator, MutableMapping, Sequence
from typing import Any

import torch as th
from torch.optim import SGD, Adam, AdamW, Optimizer, RMSprop

FUSABLE_OPTIMIZERS = (RMSprop, Adam, AdamW, SGD)
"""Optimizer classes whose multi-tensor step keeps per-parameter state only (``self.state[p]``)."""
FUSED_KERNEL_OPTIMIZERS = (Adam, AdamW)
"""Classes stepped with torch's fused kernel (``fused=True``, on CPU too) instead of ``foreach``: the same update
up to float rounding, a third of the time for a team's MOCs here (331 vs 997 us for five 64-64 MOCs)."""
_UNFUSABLE_FLAGS = ("fused", "capturable", "differentiable")


def clip_grad_norms_(parameter_lists: Sequence[Sequence[th.Tensor]], max_norms: Sequence[float]) -> None:
    """
    ``th.nn.utils.clip_grad_norm_(parameter_lists[k], max_norms[k])`` for every agent ``k``: each agent's
    gradients are scaled by a coefficient computed from its own gradients' total 2-norm.

    :param parameter_lists: each agent's parameters (those without a gradient are skipped, as torch does)
    :param max_norms: each agent's maximum gradient norm
    """
    grads = [[p.grad for p in parameters if p.grad is not None] for parameters in parameter_lists]
    flat = [grad for agent_grads in grads for grad in agent_grads]
    if not flat:
        return
    norms = th.stack(th._foreach_norm(flat, 2.0)).split([len(agent_grads) for agent_grads in grads])
    for agent_grads, agent_norms, max_norm in zip(grads, norms, max_norms, strict=True):
        if agent_grads:
            total_norm = th.linalg.vector_norm(agent_norms, 2.0)
            th._foreach_mul_(agent_grads, th.clamp(max_norm / (total_norm + 1e-6), max=1.0))


class _RoutedState(MutableMapping):
    """
    An optimizer's ``state`` that holds nothing itself: every access to parameter ``p``'s entry (read, write,
    membership, deletion) goes to the state of the optimizer that owns ``p``.
    """

    def __init__(self, owners: dict[th.Tensor, Optimizer]):
        self.owners = owners

    def __getitem__(self, parameter: th.Tensor) -> dict[str, Any]:
        return self.owners[parameter].state[parameter]  # the owner's defaultdict creates a missing entry there

    def __setitem__(self, parameter: th.Tensor, value: dict[str, Any]) -> None:
        self.owners[parameter].state[parameter] = value

    def __delitem__(self, parameter: th.Tensor) -> None:
        del self.owners[parameter].state[parameter]

    def __contains__(self, parameter: object) -> bool:
        owner = self.owners.get(parameter)  # type: ignore[call-overload]
        return owner is not None and parameter in owner.state

    def __iter__(self) -> Iterator[th.Tensor]:
        return (parameter for parameter, owner in self.owners.items() if parameter in owner.state)

    def __len__(self) -> int:
        return sum(1 for _ in self)


def _settings(group: dict[str, Any]) -> tuple:
    """A group's hyperparameters: param groups with equal settings are stepped as one."""
    return tuple(
        sorted(
            (name, repr(value) if isinstance(value, list | dict) else value)
            for name, value in group.items()
            if name != "params"
        )
    )


def _holds_tensor(value: Any) -> bool:
    return isinstance(value, th.Tensor) or (isinstance(value, tuple | list) and any(map(_holds_tensor, value)))


def _fusable(optimizer: Optimizer) -> bool:
    hooks = optimizer._optimizer_step_pre_hooks or optimizer._optimizer_step_post_hooks
    if type(optimizer) not in FUSABLE_OPTIMIZERS or hooks:
        return False
    for group in optimizer.param_groups:  # tensor hyperparameters (torch's option) are stepped one by one
        if any(group.get(flag) for flag in _UNFUSABLE_FLAGS):
            return False
        if any(_holds_tensor(value) for name, value in group.items() if name != "params"):
            return False
    return True


def _kernel(optimizer_class: type) -> dict[str, Any]:
    """The implementation flags of a merged step: torch's fused kernel where it has one, else ``foreach``."""
    return dict(fused=True, foreach=None) if optimizer_class in FUSED_KERNEL_OPTIMIZERS else dict(foreach=True)


class GroupOptimizerStep:
    """
    ``optimizers[k].step()`` for the chosen agents ``k`` in one multi-tensor step per optimizer class: one torch
    optimizer of that class whose param groups are the agents' groups merged by equal settings (learning rate
    included, read at every step, so per-agent schedules keep working). Optimizers of other classes, with step
    hooks or with tensor hyperparameters step one by one.

    :param optimizers: each agent's own optimizer (the state stays there: saving an agent saves its state)
    """

    def __init__(self, optimizers: Sequence[Optimizer]):
        self.optimizers = list(optimizers)
        self._owners = {
            p: optimizer for optimizer in self.optimizers for group in optimizer.param_groups for p in group["params"]
        }
        self._merged: dict[type, Optimizer] = {}

    def step(self, members: Sequence[int]) -> None:
        """
        Step the optimizers of ``members`` (agent indices), each once.

        :param members: the agents to step
        """
        groups_by_class: dict[type, dict[tuple, dict[str, Any]]] = {}
        for k in members:
            optimizer = self.optimizers[k]
            if not _fusable(optimizer):
                optimizer.step()
                continue
            groups = groups_by_class.setdefault(type(optimizer), {})
            for group in optimizer.param_groups:
                key = _settings(group)
                if key not in groups:
                    groups[key] = dict(group, params=[], **_kernel(type(optimizer)))
                groups[key]["params"].extend(group["params"])
        for optimizer_class, groups in groups_by_class.items():
            merged = self._merged.get(optimizer_class)
            if merged is None:
                first = next(iter(groups.values()))
                merged = optimizer_class(first["params"], lr=first["lr"], **_kernel(optimizer_class))
                merged.state = _RoutedState(self._owners)  # type: ignore[assignment]
                self._merged[optimizer_class] = merged
            merged.param_groups = list(groups.values())
            merged.step()
