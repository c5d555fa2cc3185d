"""Multi-tensor clipping and optimizer steps of several agents against each agent's own clip and step."""

import copy

import pytest
import torch as th
from torch import nn

from sb3_fdmarl.team.group_optim import GroupOptimizerStep, clip_grad_norms_

OPTIMIZERS = [
    (th.optim.RMSprop, dict(alpha=0.99, eps=1e-5)),  # SB3 A2C's
    (th.optim.Adam, {}),  # the MOC's
    (th.optim.AdamW, dict(weight_decay=0.1)),
    (th.optim.SGD, dict(momentum=0.9)),
    (th.optim.Adagrad, {}),  # not fusable: stepped one by one
]
LEARNING_RATES = [1e-2, 1e-2, 3e-3, 1e-2]


def networks(seed: int = 0) -> list[nn.Module]:
    th.manual_seed(seed)
    return [nn.Sequential(nn.Linear(7, 5), nn.Tanh(), nn.Linear(5, 3)) for _ in LEARNING_RATES]


def set_gradients(nets: list[nn.Module], x: th.Tensor) -> None:
    for k, net in enumerate(nets):
        net.zero_grad(set_to_none=True)
        ((net(x) ** 2).sum() * (10.0 + k)).backward()


@pytest.mark.parametrize("optimizer_class,kwargs", OPTIMIZERS, ids=lambda value: getattr(value, "__name__", ""))
def test_group_step_equals_each_agents_own_clip_and_step(optimizer_class, kwargs):
    nets = networks()
    reference = copy.deepcopy(nets)
    optimizers = [optimizer_class(net.parameters(), lr=lr, **kwargs) for net, lr in zip(nets, LEARNING_RATES, strict=True)]
    own = [optimizer_class(net.parameters(), lr=lr, **kwargs) for net, lr in zip(reference, LEARNING_RATES, strict=True)]
    group = GroupOptimizerStep(optimizers)
    max_norms = [0.5, 0.05, 1e3, 0.5]  # agent 2 is never clipped
    for step in range(5):
        members = [0, 3] if step == 2 else [0, 1, 2, 3]  # agents 1 and 2 sit one update out
        if step == 3:  # a schedule changes agent 1's learning rate
            optimizers[1].param_groups[0]["lr"] = own[1].param_groups[0]["lr"] = 5e-4
        x = th.randn(11, 7)
        set_gradients(nets, x)
        set_gradients(reference, x)
        clip_grad_norms_([list(nets[k].parameters()) for k in members], [max_norms[k] for k in members])
        group.step(members)
        for k in members:
            th.nn.utils.clip_grad_norm_(reference[k].parameters(), max_norms[k])
            own[k].step()
        for net, ref in zip(nets, reference, strict=True):
            for p, q in zip(net.parameters(), ref.parameters(), strict=True):
                assert th.allclose(p, q, atol=1e-7, rtol=0)
    for optimizer, ref_optimizer in zip(optimizers, own, strict=True):
        state, ref_state = optimizer.state_dict()["state"], ref_optimizer.state_dict()["state"]
        assert state.keys() == ref_state.keys() and state  # the state lives in each agent's own optimizer
        for index, entry in state.items():
            for name, value in entry.items():
                assert th.allclose(th.as_tensor(value), th.as_tensor(ref_state[index][name]), atol=1e-7), (index, name)
    if optimizer_class is not th.optim.SGD and optimizer_class is not th.optim.Adagrad:
        first = [next(net.parameters()) for net in nets]
        assert [int(optimizers[k].state[p]["step"]) for k, p in enumerate(first)] == [5, 4, 4, 5]
    if optimizer_class in (th.optim.Adam, th.optim.AdamW):  # torch's fused kernel, the others multi-tensor
        assert all(group["fused"] for group in group._merged[optimizer_class].param_groups)
    elif optimizer_class is not th.optim.Adagrad:
        assert all(group["foreach"] for group in group._merged[optimizer_class].param_groups)


def test_clip_uses_only_each_agents_own_gradients():
    nets = networks()
    set_gradients(nets, th.randn(11, 7))
    before = [[p.grad.clone() for p in net.parameters()] for net in nets]
    for p in nets[1].parameters():
        p.grad *= 1e6  # a huge gradient of agent 1 must not shrink agent 0's
    clip_grad_norms_([list(net.parameters()) for net in nets[:2]], [1e9, 1.0])
    for p, g in zip(nets[0].parameters(), before[0], strict=True):
        assert th.equal(p.grad, g)
    total = th.linalg.vector_norm(th.stack([p.grad.norm() for p in nets[1].parameters()]))
    assert total == pytest.approx(1.0, rel=1e-4)


def test_optimizer_with_a_step_hook_is_stepped_on_its_own():
    nets = networks()
    optimizers = [th.optim.RMSprop(net.parameters(), lr=1e-2) for net in nets]
    calls = []
    optimizers[2].register_step_post_hook(lambda optimizer, args, kwargs: calls.append(optimizer))
    set_gradients(nets, th.randn(3, 7))
    GroupOptimizerStep(optimizers).step([0, 1, 2, 3])
    assert calls == [optimizers[2]]
    assert all(len(optimizer.state) == 4 for optimizer in optimizers)


def test_a_learning_rate_schedule_reuses_one_optimizer_and_follows_every_rate():
    nets = networks()
    reference = copy.deepcopy(nets)
    optimizers = [th.optim.RMSprop(net.parameters(), lr=1e-2) for net in nets]
    own = [th.optim.RMSprop(net.parameters(), lr=1e-2) for net in reference]
    group = GroupOptimizerStep(optimizers)
    for step in range(20):  # a linear schedule: a new rate at every update, agent 3 on its own schedule
        for k, (optimizer, ref_optimizer) in enumerate(zip(optimizers, own, strict=True)):
            lr = (1e-2 if k < 3 else 3e-3) * (1.0 - step / 20)
            optimizer.param_groups[0]["lr"] = ref_optimizer.param_groups[0]["lr"] = lr
        x = th.randn(5, 7)
        set_gradients(nets, x)
        set_gradients(reference, x)
        group.step(range(4))
        for optimizer in own:
            optimizer.step()
    assert len(group._merged) == 1
    (merged,) = group._merged.values()
    assert len(merged.param_groups) == 2  # agents 0-2 share a rate, agent 3 has its own
    for net, ref in zip(nets, reference, strict=True):
        for p, q in zip(net.parameters(), ref.parameters(), strict=True):
            assert th.allclose(p, q, atol=1e-7, rtol=0)
    assert len(merged.state) == sum(len(optimizer.state) for optimizer in optimizers) == 16  # all of it the agents'


def test_tensor_hyperparameters_are_stepped_one_by_one():
    nets = networks()
    reference = copy.deepcopy(nets)
    rates = [th.tensor(1.01e-3), th.tensor(1.04e-3), th.tensor(1.01e-3), th.tensor(1.04e-3)]  # equal reprs
    optimizers = [th.optim.Adam(net.parameters(), lr=lr.clone()) for net, lr in zip(nets, rates, strict=True)]
    own = [th.optim.Adam(net.parameters(), lr=lr.clone()) for net, lr in zip(reference, rates, strict=True)]
    x = th.randn(5, 7)
    set_gradients(nets, x)
    set_gradients(reference, x)
    GroupOptimizerStep(optimizers).step(range(4))
    for optimizer in own:
        optimizer.step()
    for net, ref in zip(nets, reference, strict=True):
        for p, q in zip(net.parameters(), ref.parameters(), strict=True):
            assert th.equal(p, q)
