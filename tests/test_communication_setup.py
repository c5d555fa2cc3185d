"""How ``benchmarks/communication.py`` builds a method's team from its settings and ``-params`` overrides."""

import pytest
from helpers import benchmark_module


@pytest.fixture(scope="module")
def setup():
    with benchmark_module("communication_setup") as module:
        yield module


def first_agent(setup, **overrides):
    task = setup.TASKS["traffic_junction_v1-easy"]
    team = setup.build_team(task, "fdmarl_no_relay", 0, setup.env_fns(task)[0], n_envs=1, overrides=overrides)
    return next(iter(team.agents.values()))


def test_linear_learning_rate_override_is_the_zoo_schedule(setup):
    agent = first_agent(setup, learning_rate="lin_7e-4")
    assert agent.lr_schedule(1.0) == pytest.approx(7e-4)
    assert agent.lr_schedule(0.25) == pytest.approx(1.75e-4)


def test_constant_learning_rate_override_stays_constant(setup):
    agent = first_agent(setup, learning_rate=3e-4)
    assert agent.lr_schedule(1.0) == agent.lr_schedule(0.25) == pytest.approx(3e-4)
