"""Helpers shared by the tests."""

import importlib
import importlib.util
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

import torch as th
from stable_baselines3.common.callbacks import CallbackList
from toy_envs import CountingEnv

from sb3_fdmarl import FDMARL


def counting_team(n_envs: int = 1, **agent_kwargs) -> FDMARL:
    """A tiny team on CountingEnv: ``short`` terminates after 2 steps, the others are truncated at 5."""
    return FDMARL(
        "MlpCommPolicy",
        lambda: CountingEnv(max_steps=5, short_life=2),
        n_envs=n_envs,
        comm_dim=2,
        seed=0,
        policy_kwargs=dict(net_arch=[8]),
        agent_kwargs=dict(n_steps=10, **agent_kwargs),
    )


def collect_rollout(team: FDMARL) -> None:
    """Collect one rollout into every agent's buffer without training on it (the buffers keep their (T, E) layout)."""
    if not team._state_ready:
        team.learn(team.n_steps * team.n_envs)  # sets up loggers and env state
    callbacks = {agent_id: CallbackList([]) for agent_id in team.possible_agents}
    for agent_id, callback in callbacks.items():
        callback.init_callback(team.agents[agent_id])
    team.collect_rollouts(callbacks, team._init_callback(None))


def first_agent_rollout(team: FDMARL):
    """Collect one rollout; the team's first agent and its whole buffer as one batch."""
    collect_rollout(team)
    agent = team.agents[team.possible_agents[0]]
    return agent, next(agent.rollout_buffer.get(batch_size=None))


def assert_no_gradient_on_other_agents(group, losses: th.Tensor) -> None:
    """Each agent's loss of a stacked group (``losses[j]``) has exactly zero gradient on every other agent's policy
    and a non-zero one somewhere on its own."""
    parameters = [p for agent in group.agents for p in agent.policy.policy_parameters()]
    owners = [k for k, agent in enumerate(group.agents) for _ in agent.policy.policy_parameters()]
    for j in range(len(group.agents)):
        gradients = th.autograd.grad(losses[j], parameters, retain_graph=True, allow_unused=True)
        for owner, gradient in zip(owners, gradients, strict=True):
            if owner != j:
                assert gradient is None or th.count_nonzero(gradient) == 0
        assert any(g is not None and th.count_nonzero(g) > 0 for g in gradients)


REPOSITORY = Path(__file__).resolve().parents[1]


@contextmanager
def benchmark_module(name: str, folder: str | None = None) -> Iterator[ModuleType]:
    """
    A module of the ``benchmarks`` package by its name in it (``"runners.communication"``), or, with ``folder``, the
    script ``<folder>/<name>.py`` of a folder that is not a package, with that folder importable while it is used.

    :param name: the module's name under ``benchmarks`` (``"reports.results_report"``), or with ``folder`` the script's
        name without ``.py``
    :param folder: a folder of scripts, relative to the repository root (``"docs/tools"``)
    """
    if folder is None:
        yield importlib.import_module(f"benchmarks.{name}")
        return
    scripts = REPOSITORY / folder
    sys.path.insert(0, str(scripts))
    try:
        spec = importlib.util.spec_from_file_location(name, scripts / f"{name}.py")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(name, None)
        sys.path.remove(str(scripts))
