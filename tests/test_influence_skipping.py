"""No work that nothing uses: the influence estimate and the MOC update run only where a loss, or a diagnostic, uses them."""

import copy

import pytest
import torch as th

from sb3_fdmarl import FDMARL, CommA2C
from sb3_fdmarl.envs import traffic_junction_v0
from sb3_fdmarl.moc import ModelOfOtherCommunication
from sb3_fdmarl.team import stacked_group

SETTINGS = dict(n_envs=4, comm_dim=3, seed=0, policy_kwargs=dict(net_arch=[16, 16]))
N_UPDATES = 3


def make_team(engine: str, **agent_kwargs) -> FDMARL:
    return FDMARL(
        "MlpCommPolicy",
        lambda: traffic_junction_v0.parallel_env(difficulty="easy", p_arrive=(0.5, 0.5)),
        engine=engine,
        influence_coef=agent_kwargs.pop("influence_coef", 0.1),
        agent_kwargs=dict(n_steps=6, **agent_kwargs),
        **copy.deepcopy(SETTINGS),
    )


@pytest.fixture
def calls(monkeypatch):
    """Count the influence estimates (per agent or per stacked group) and the MOC forward passes."""
    counts = {"influence": 0, "moc": 0}

    def counting(name, function):
        def wrapper(*args, **kwargs):
            counts[name] += 1
            return function(*args, **kwargs)

        return wrapper

    monkeypatch.setattr(CommA2C, "compute_influence_rewards", counting("influence", CommA2C.compute_influence_rewards))
    monkeypatch.setattr(stacked_group, "group_influence", counting("influence", stacked_group.group_influence))
    monkeypatch.setattr(ModelOfOtherCommunication, "forward", counting("moc", ModelOfOtherCommunication.forward))
    monkeypatch.setattr(stacked_group.StackedGroup, "moc", counting("moc", stacked_group.StackedGroup.moc))
    return counts


def learn(team: FDMARL) -> FDMARL:
    team.learn(N_UPDATES * team.n_steps * team.n_envs)
    return team


@pytest.mark.parametrize("engine", ["loop", "stacked"])
@pytest.mark.parametrize("unused", [dict(comm_coef=0.0), dict(influence_coef=0.0)], ids=["comm_coef_0", "influence_coef_0"])
def test_no_influence_and_no_moc_update_when_nothing_uses_them(engine, unused, calls):
    team = learn(make_team(engine, **unused))
    assert calls == {"influence": 0, "moc": 0}
    agent = next(iter(team.agents.values()))
    assert "comm/influence_mean" not in agent.logger.name_to_value and "train/moc_loss" not in agent.logger.name_to_value


@pytest.mark.parametrize("engine", ["loop", "stacked"])
def test_used_influence_is_estimated_every_rollout(engine, calls):
    learn(make_team(engine))
    assert calls["influence"] == (N_UPDATES * 5 if engine == "loop" else N_UPDATES) and calls["moc"] > 0


@pytest.mark.parametrize("engine", ["loop", "stacked"])
def test_skipping_changes_no_parameter_of_a_run_that_computes_and_discards_the_influence(engine, calls):
    skipped = learn(make_team(engine, comm_coef=0.0))
    assert calls["influence"] == 0
    diagnosed = learn(make_team(engine, comm_coef=0.0, influence_log_interval=1))  # estimated, logged, unused
    assert calls["influence"] > 0 and calls["moc"] > 0
    for agent_id, agent in skipped.agents.items():
        other = diagnosed.agents[agent_id]
        assert "train/moc_loss" in other.logger.name_to_value
        mine, theirs = agent.policy.state_dict(), other.policy.state_dict()
        for name in mine:
            if not name.startswith("moc."):  # the MOC trains only in the diagnosed run
                assert th.equal(mine[name], theirs[name]), (agent_id, name)


def test_the_diagnostic_interval_estimates_every_kth_update(calls):
    learn(make_team("loop", comm_coef=0.0, influence_log_interval=2))
    assert calls["influence"] == 5 * 2  # updates 0 and 2 of 3, for each of the 5 cars


def test_bad_interval_is_rejected():
    with pytest.raises(ValueError, match="influence_log_interval must be an integer >= 0, got -1"):
        make_team("loop", influence_log_interval=-1)
