"""Gradient clipping and optimizer steps of several agents in a few multi-tensor calls, each agent's math its own.

Calling ``clip_grad_norm_`` and ``optimizer.step()`` agent by agent costs one Python dispatch per parameter per
operation; on the small networks of a team that dispatch, not the arithmetic, is the cost. Here the norms of
every agent's gradients are one ``torch._foreach_norm`` call, and the agents' optimizers of one class and
settings are stepped as one torch optimizer of that class in its multi-tensor (``foreach``) implementation,
whose per-parameter state is read from and written to each agent's own optimizer. Nothing mixes agents: each
clip coefficient comes from that agent's gradients only, each parameter's update from its own gradient and
state, and the update equals a separate ``step()`` per agent (up to float rounding).
"""

from collections.abc import Sequence
from typing import Any

import torch as th
from torch.optim import SGD, Adam, AdamW, Optimizer, RMSprop

FUSABLE_OPTIMIZERS = (RMSprop, Adam, AdamW, SGD)
"""Optimizer classes whose multi-tensor step keeps per-parameter state only (``self.state[p]``)."""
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


class _RoutedState(dict):
    """An optimizer's ``state`` whose entry for parameter ``p`` is the entry in the optimizer that owns ``p``."""

    def __init__(self, owners: dict[th.Tensor, Optimizer]):
        super().__init__()
        self.owners = owners

    def __getitem__(self, parameter: th.Tensor) -> dict[str, Any]:
        return self.owners[parameter].state[parameter]


def _settings(group: dict[str, Any]) -> tuple:
    return tuple(sorted((name, repr(value)) for name, value in group.items() if name != "params"))


def _fusable(optimizer: Optimizer) -> bool:
    hooks = optimizer._optimizer_step_pre_hooks or optimizer._optimizer_step_post_hooks
    if type(optimizer) not in FUSABLE_OPTIMIZERS or hooks:
        return False
    return not any(group.get(flag) for group in optimizer.param_groups for flag in _UNFUSABLE_FLAGS)


class GroupOptimizerStep:
    """
    ``optimizers[k].step()`` for the chosen agents ``k`` in one multi-tensor step per optimizer class and
    settings (learning rate included, read at every step, so per-agent schedules keep working). Optimizers of
    other classes, or with step hooks, step one by one.

    :param optimizers: each agent's own optimizer (the state stays there: saving an agent saves its state)
    """

    def __init__(self, optimizers: Sequence[Optimizer]):
        self.optimizers = list(optimizers)
        self._owners = {
            p: optimizer for optimizer in self.optimizers for group in optimizer.param_groups for p in group["params"]
        }
        self._fused: dict[tuple, Optimizer] = {}

    def step(self, members: Sequence[int]) -> None:
        """
        Step the optimizers of ``members`` (agent indices), each once.

        :param members: the agents to step
        """
        by_settings: dict[tuple, tuple[type, dict[str, Any], list[th.Tensor]]] = {}
        for k in members:
            optimizer = self.optimizers[k]
            if not _fusable(optimizer):
                optimizer.step()
                continue
            for group in optimizer.param_groups:
                key = (type(optimizer), _settings(group))
                by_settings.setdefault(key, (type(optimizer), group, []))[2].extend(group["params"])
        for key, (optimizer_class, settings, parameters) in by_settings.items():
            fused = self._fused.get(key)
            if fused is None:
                fused = optimizer_class(parameters, lr=settings["lr"])
                fused.state = _RoutedState(self._owners)  # type: ignore[assignment]
                self._fused[key] = fused
            fused.param_groups[0].update(settings, params=parameters, foreach=True)
            fused.step()
