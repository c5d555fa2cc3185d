"""Learning aids and channel diagnostics: off reproduces the paper's losses, each one changes only its own agent."""

import copy

import numpy as np
import pytest
import torch as th
from helpers import assert_no_gradient_on_other_agents, collect_rollout, first_agent_rollout
from test_stacked_engine import all_parameters, make_team, traffic_junction_env, train_on_the_same_rollouts

from sb3_fdmarl import FDMARL, CommA2C
from sb3_fdmarl.agent_inputs import INBOX_KEY
from sb3_fdmarl.learning_aids import channel_information, listening, marginal_gaussian_nll, message_snr

AIDS = dict(positive_signalling_coef=0.05, positive_listening_coef=0.2)


def test_message_snr_and_channel_information():
    mask = th.ones(400)
    constant = th.zeros(400, 3)
    assert th.allclose(message_snr(constant, th.ones(3), mask), th.zeros(3))
    varying = th.linspace(-1, 1, 400).unsqueeze(1).expand(400, 3)
    quiet, loud = message_snr(varying, th.full((3,), 0.1), mask), message_snr(varying, th.full((3,), 1.0), mask)
    assert (quiet > loud).all() and (loud > 0).all()
    assert th.allclose(channel_information(quiet), 0.5 * th.log1p(quiet).sum())
    masked_out = mask.clone()
    masked_out[200:] = 0  # only the negative half counts
    assert message_snr(varying, th.ones(3), masked_out)[0] < message_snr(varying, th.ones(3), mask)[0]


def test_listening_is_the_total_variation_distance():
    probs = th.tensor([[0.5, 0.5], [1.0, 0.0]])
    assert th.allclose(listening(probs, th.tensor([[0.5, 0.5], [0.0, 1.0]])), th.tensor([0.0, 1.0]))


def test_marginal_nll_is_the_nll_of_the_batch_gaussian():
    targets = th.randn(5000, 2, 3) * 2.0 + 1.0
    mask = th.ones(5000, 2)
    expected = 3 * (0.5 * np.log(2 * np.pi * 4.0) + 0.5)
    assert marginal_gaussian_nll(targets, mask).item() == pytest.approx(expected, rel=0.02)


def test_off_reproduces_the_paper_loss():
    team = make_team(traffic_junction_env, "loop")
    agent, data = first_agent_rollout(team)
    loss, terms = agent.compute_loss(data)
    paper = (
        terms["policy_loss"]
        + agent.ent_coef * terms["entropy_loss"]
        + agent.vf_coef * terms["value_loss"]
        + agent.comm_coef * terms["comm_policy_loss"]
        + agent.comm_ent_coef * terms["comm_entropy_loss"]
        + agent.comm_vf_coef * terms["comm_value_loss"]
    )
    assert loss.item() == pytest.approx(paper, abs=1e-6)
    assert terms["comm_snr"] > 0 and terms["listening"] > 0  # diagnostics are computed with the aids off too
    agent.positive_signalling_coef, agent.positive_listening_coef = AIDS.values()
    with_aids, _ = agent.compute_loss(data)
    assert with_aids.item() < loss.item()  # both aids subtract a non-negative measure of channel use


@pytest.mark.parametrize("env_fn", [traffic_junction_env], ids=["traffic_junction"])
def test_stacked_aids_equal_the_loop_engine(env_fn):
    loop_team, stacked_team = make_team(env_fn, "loop", **AIDS), make_team(env_fn, "stacked", **AIDS)
    train_on_the_same_rollouts(loop_team, stacked_team, n_updates=3)
    for agent_id in loop_team.possible_agents:
        logged = [team.agents[agent_id].logger.name_to_value for team in (loop_team, stacked_team)]
        for key in ("train/comm_snr", "train/listening", "train/moc_information_gain"):
            assert logged[0][key] == pytest.approx(logged[1][key], rel=1e-4, abs=1e-6), key


def test_aid_losses_have_zero_gradient_on_other_agents():
    team = make_team(traffic_junction_env, "stacked", **AIDS)
    collect_rollout(team)
    (_, group), *_ = team.engine.groups
    losses, terms, _ = group.policy_losses()
    assert (terms["listening"] > 0).any() and (terms["comm_snr"] > 0).any()
    assert_no_gradient_on_other_agents(group, losses)


def test_an_agents_aids_change_only_its_parameters():
    teams = [make_team(traffic_junction_env, "stacked") for _ in range(2)]
    collect_rollout(teams[0])
    changed = teams[1].possible_agents[0]
    for agent_id, agent in teams[1].agents.items():
        agent.rollout_buffer = copy.deepcopy(teams[0].agents[agent_id].rollout_buffer)
    teams[1].agents[changed].positive_listening_coef = 0.5  # loop engine for that one agent: its own aid
    teams[1].engine = type(teams[1].engine)(teams[1].agents)
    for team in teams:
        team.engine.train()
    before, after = all_parameters(teams[0]), all_parameters(teams[1])
    actor = (f"{changed}.mlp_extractor.policy_net.", f"{changed}.action_net.weight")
    for name in before:
        if not name.startswith(f"{changed}."):
            assert th.equal(before[name], after[name]), name  # the other agents' updates are untouched
        elif name.startswith(actor):
            # Positive listening acts on the actor. The agent's other parameters differ from the reference only by
            # rounding (the changed agent runs on the loop engine), so they are not compared.
            assert (before[name] - after[name]).abs().max() > 1e-5, name


def test_message_dropout_zeroes_the_agents_own_inbox_in_training_only():
    team = make_team(traffic_junction_env, "stacked", message_dropout=0.5)
    receiver = team.possible_agents[0]
    reference = make_team(traffic_junction_env, "stacked")  # same seeds, same env streams, no dropout
    kept = offered = 0.0
    for _ in range(4):
        collect_rollout(team)
        collect_rollout(reference)
        buffer = team.agents[receiver].rollout_buffer
        inbox = buffer.observations[INBOX_KEY].reshape(*buffer.inbox_present.shape, -1)
        assert np.all(inbox[buffer.inbox_present == 0] == 0)  # a dropped slot is silent and not a received message
        kept += buffer.inbox_present.sum()
        offered += reference.agents[receiver].rollout_buffer.inbox_present.sum()
    assert offered > 50 and 0.3 < kept / offered < 0.7


def test_influence_warmup_holds_the_coefficient_at_zero():
    team = FDMARL(
        "MlpCommPolicy",
        traffic_junction_env,
        n_envs=2,
        comm_dim=2,
        influence_coef=0.5,
        agent_kwargs=dict(influence_warmup=0.3),
    )
    agent = next(iter(team.agents.values()))
    for remaining, expected in ((1.0, 0.0), (0.75, 0.0), (0.69, 0.5), (0.0, 0.5)):
        agent._current_progress_remaining = remaining
        assert agent.current_influence_coef() == expected


def test_comm_mean_gain_sets_the_message_spread_and_is_saved(tmp_path):
    gains = {}
    for gain in (0.01, 1.0):
        team = FDMARL("MlpCommPolicy", traffic_junction_env, comm_dim=4, seed=0, policy_kwargs=dict(comm_mean_gain=gain))
        agent = next(iter(team.agents.values()))
        gains[gain] = agent.policy.comm_net.weight.std().item()
        agent.save(tmp_path / f"agent_{gain}.zip")
        assert CommA2C.load(tmp_path / f"agent_{gain}.zip").policy.comm_mean_gain == gain
    assert gains[1.0] > 20 * gains[0.01]


def influence_team(engine: str, policy_kwargs: dict, **agent_kwargs) -> FDMARL:
    """A small TJ team with influence 1.0 and 4-dimensional messages."""
    return FDMARL(
        "MlpCommPolicy",
        traffic_junction_env,
        n_envs=2,
        comm_dim=4,
        seed=0,
        engine=engine,
        influence_coef=1.0,
        policy_kwargs=policy_kwargs,
        agent_kwargs=dict(n_steps=5, **agent_kwargs),
    )


@pytest.mark.parametrize("engine", ["loop", "stacked"])
def test_a_fixed_comm_std_stays_at_its_init_while_the_message_mean_trains(tmp_path, engine):
    stds = {}
    for learn in (True, False):
        team = influence_team(engine, dict(comm_log_std_init=-0.5, learn_comm_std=learn))
        agent = next(iter(team.agents.values()))
        mean_before = agent.policy.comm_net.weight.detach().clone()
        team.learn(200)
        assert not th.equal(agent.policy.comm_net.weight, mean_before)
        stds[learn] = agent.policy.comm_log_std.detach().clone()
        agent.save(tmp_path / f"agent_{learn}.zip")
        assert CommA2C.load(tmp_path / f"agent_{learn}.zip").policy.comm_log_std.requires_grad is learn
    assert th.equal(stds[False], th.full((4,), -0.5))
    assert not th.equal(stds[True], th.full((4,), -0.5))


@pytest.mark.parametrize(
    "option, value", [("positive_listening_coef", -1.0), ("message_dropout", 1.0), ("influence_warmup", "half")]
)
def test_bad_aid_settings_are_rejected(option, value):
    with pytest.raises(ValueError, match=option):
        FDMARL("MlpCommPolicy", traffic_junction_env, agent_kwargs={option: value})


@pytest.mark.parametrize("engine", ["loop", "stacked"])
def test_channel_diagnostics_only_for_updates_whose_logs_are_dumped(engine):
    team = make_team(traffic_junction_env, engine)
    rollout = team.n_envs * team.n_steps
    team.learn(2 * rollout, log_interval=1)  # every update is dumped: the second one's records wait for the next dump
    assert all("train/listening" in agent.logger.name_to_value for agent in team.agents.values())
    team.learn(2 * rollout, log_interval=2)  # the first update is dumped at the second rollout, the second never
    for agent in team.agents.values():
        assert {"train/comm_snr", "train/listening", "train/explained_variance"}.isdisjoint(agent.logger.name_to_value)
        assert "train/policy_loss" in agent.logger.name_to_value
    with_aids = make_team(traffic_junction_env, engine, **AIDS)
    with_aids.learn(2 * rollout, log_interval=2)  # the aids need them as losses: computed every update
    assert all("train/listening" in agent.logger.name_to_value for agent in with_aids.agents.values())


def test_a_non_boolean_learn_comm_std_is_rejected():
    with pytest.raises(ValueError, match="learn_comm_std must be True or False, got 'no'"):
        FDMARL("MlpCommPolicy", traffic_junction_env, policy_kwargs=dict(learn_comm_std="no"))


@pytest.mark.parametrize("engine", ["loop", "stacked"])
def test_an_annealed_comm_std_goes_from_its_init_to_comm_std_final(tmp_path, engine):
    team = influence_team(engine, dict(comm_log_std_init=0.0, learn_comm_std=False), comm_std_final=0.25)
    rollout = team.n_envs * team.n_steps
    seen = []
    original = team.engine.start_rollout

    def start_rollout():
        seen.append([agent.policy.comm_log_std.detach().clone() for agent in team.agents.values()])
        original()

    team.engine.start_rollout = start_rollout
    team.learn(4 * rollout)
    expected = [np.log(0.25) * fraction for fraction in (0.0, 0.25, 0.5, 0.75)]  # progress before each rollout
    for stds, log_std in zip(seen, expected, strict=True):
        for agent_std in stds:
            assert th.allclose(agent_std, th.full((4,), float(log_std)), atol=1e-6)
    final = next(iter(team.agents.values()))
    assert th.allclose(final.policy.comm_log_std, th.full((4,), float(np.log(0.25))), atol=1e-6)
    final.save(tmp_path / "agent.zip")
    assert CommA2C.load(tmp_path / "agent.zip").comm_std_final == 0.25


@pytest.mark.parametrize(
    "policy_kwargs, value, message",
    [
        (dict(learn_comm_std=False), 0.0, "comm_std_final must be a number > 0 or None, got 0.0"),
        (dict(learn_comm_std=False), "small", "comm_std_final must be a number > 0 or None, got 'small'"),
        ({}, 0.3, "set policy_kwargs\\['learn_comm_std'\\] = False"),
    ],
)
def test_bad_comm_std_final_is_rejected(policy_kwargs, value, message):
    with pytest.raises(ValueError, match=message):
        FDMARL("MlpCommPolicy", traffic_junction_env, policy_kwargs=policy_kwargs, agent_kwargs=dict(comm_std_final=value))
