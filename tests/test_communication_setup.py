"""How ``benchmarks/runners/communication.py`` builds a method's team from its settings and ``-params`` overrides."""

import numpy as np
import pytest
from helpers import benchmark_module


@pytest.fixture(scope="module")
def setup():
    with benchmark_module("common.communication_setup") as module:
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


def test_partner_observations_append_every_other_car_in_slot_order(setup):
    plain_fn, _ = setup.env_fns(setup.TASKS["traffic_junction_v1-easy"])
    told_fn, _ = setup.env_fns(setup.TASKS["traffic_junction_v1-easy-partners"])
    plain, told = plain_fn(), told_fn()
    agents = plain.possible_agents
    own_dim = plain.observation_space(agents[0]).shape[0]
    assert told.observation_space(agents[2]).shape == (own_dim * len(agents),)
    gas = dict.fromkeys(agents, 0)
    for step in range(8):
        if step == 0:
            (observations, _), (extended, _) = plain.reset(seed=3), told.reset(seed=3)
        else:
            observations, extended = plain.step(gas)[0], told.step(gas)[0]
        for agent in agents:
            others = [observations[other] for other in agents if other != agent]
            assert np.array_equal(extended[agent], np.concatenate([observations[agent], *others]))
            assert told.observation_space(agent).contains(extended[agent])
    assert any(observations[agent].any() for agent in agents)  # cars arrived: the test compared real content


def test_privileged_tasks_are_not_in_the_default_run(setup):
    for name in ("traffic_junction_v1-easy", "grid_meet_v1-8x8", "grid_meet_v1-16x16", "simple_reference_v3"):
        assert f"{name}-partners" in setup.TASKS and f"{name}-partners" not in setup.DEFAULT_TASKS
        assert name in setup.DEFAULT_TASKS


def test_grid_meet_partner_observations_hold_the_partners_cell(setup):
    told_fn, _ = setup.env_fns(setup.TASKS["grid_meet_v1-16x16-partners"])
    env = told_fn()
    observations, _ = env.reset(seed=5)
    alpha = env.possible_agents[0]
    own = env.unwrapped._observations()[env.possible_agents[1]]
    assert np.array_equal(observations[alpha][own.size :], own)
    assert np.allclose(observations[alpha][-2:] * (env.unwrapped.size - 1), env.unwrapped.positions[1])


def test_grounded_method_builds_a_quiet_autoencoded_channel_without_message_gradient(setup):
    task = setup.TASKS["traffic_junction_v1-easy"]
    team = setup.build_team(task, "fdmarl_grounded", 0, setup.env_fns(task)[0], n_envs=1, overrides={})
    agent = next(iter(team.agents.values()))
    assert agent.comm_coef == 0.0 and agent.message_autoencoder_coef == 1.0
    assert agent.policy.message_decoder is not None and not agent.policy.message_sees_inbox
    assert not agent.policy.comm_log_std.requires_grad
    assert np.allclose(agent.policy.comm_log_std.detach().numpy(), -3.0)
    assert agent.positive_signalling_coef == agent.positive_listening_coef == 0.0


def test_methods_named_as_zoo_algos_are_those_algos_methods(setup):
    from zoo.algos import ALGOS, method_of

    task = setup.TASKS["traffic_junction_v1-easy"]
    named = [name for name in setup.METHODS if name in ALGOS]
    assert set(named) == set(ALGOS)
    for name in named:
        team = setup.build_team(task, name, 0, setup.env_fns(task)[0], n_envs=1, overrides={})
        agent = next(iter(team.agents.values()))
        settings = dict(comm_coef=agent.comm_coef, message_autoencoder_coef=agent.message_autoencoder_coef)
        settings["influence_target"] = agent.influence_target
        assert method_of(team.comm_dim, team.influence_coef, settings) == name
    assert setup.LEGACY_METHOD_NAMES == {"fdmarl_paper": "fdmarl"}


def test_speaker_listener_references_order_by_what_the_listener_knows():
    with benchmark_module("references.communication_references") as references:
        returns = {
            name: references.evaluate_reference(
                dict(kind="reference", task="simple_speaker_listener_v4", method=name, seed=0, eval_episodes=20)
            )["return"]
            for name in ("env_channel", "no_comm", "random")
        }
    assert returns["env_channel"] > returns["no_comm"] + 5 > returns["random"] + 10


@pytest.mark.parametrize("size", ["8x8", "16x16"])
def test_grid_meet_v2_informed_reference_meets_and_random_walks_mostly_do_not(size):
    with benchmark_module("references.communication_references") as references:
        success = {
            name: references.evaluate_reference(
                dict(kind="reference", task=f"grid_meet_v2-{size}", method=name, seed=0, eval_episodes=40)
            )["success"]
            for name in ("informed_memory", "random")
        }
    assert success["informed_memory"] >= 0.95 and success["random"] <= success["informed_memory"] - 0.3


def test_grid_meet_v2_tasks_train_windowed_lstm_agents(setup):
    task = setup.TASKS["grid_meet_v2-8x8"]
    team = setup.build_team(task, "fdmarl", 0, setup.env_fns(task)[0], n_envs=2)
    assert task.policy == "LstmCommPolicy" and team.window == 4
    assert team.envs[0].unwrapped.metadata["name"] == "grid_meet_v2"
    mlp = setup.build_team(task, "ia2c", 0, setup.env_fns(task)[0], n_envs=2, overrides={"policy": "MlpCommPolicy"})
    assert mlp.window == 1


def test_the_cleanup_task_builds_cnn_agents_from_the_extractors_name(setup):
    task = setup.TASKS["cleanup"]
    team = setup.build_team(task, "fdmarl_grounded", 0, setup.env_fns(task)[0], n_envs=1)
    assert len(team.agents) == 5 and task.metric == "episode_return"
    assert all(type(agent.policy.pi_features_extractor).__name__ == "SmallCnnExtractor" for agent in team.agents.values())
