"""The stacked engine against the loop engine (the reference), and the privacy boundary on the stacked path."""

import copy
import io
import os
import zipfile

import numpy as np
import pytest
import torch as th
from helpers import assert_no_gradient_on_other_agents, collect_rollout
from mpe2 import simple_speaker_listener_v4
from stable_baselines3.common.utils import obs_as_tensor

from sb3_fdmarl import FDMARL, CommA2C
from sb3_fdmarl.agent_env import AgentSpaceVecEnv
from sb3_fdmarl.envs import traffic_junction_v0
from sb3_fdmarl.team import LoopEngine, StackedEngine

SETTINGS = dict(n_envs=4, comm_dim=3, seed=0, policy_kwargs=dict(net_arch=[16, 16]), agent_kwargs=dict(n_steps=6))


def traffic_junction_env():
    return traffic_junction_v0.parallel_env(difficulty="easy", p_arrive=(0.5, 0.5))


def speaker_listener_env():
    return simple_speaker_listener_v4.parallel_env(continuous_actions=False, max_cycles=25)


def smax_env():
    from sb3_fdmarl.envs import make

    return make("smax-3m")  # agents with action masks


try:
    import jaxmarl  # noqa: F401

    HAVE_JAXMARL = True
except ImportError:
    HAVE_JAXMARL = False
ENVS = [
    traffic_junction_env,
    speaker_listener_env,
    pytest.param(smax_env, marks=pytest.mark.skipif(not HAVE_JAXMARL, reason="needs the smax extra (jaxmarl)")),
]


def make_team(env_fn, engine, policy_overrides=None, **overrides):
    settings = copy.deepcopy(SETTINGS)
    settings["agent_kwargs"].update(overrides)
    settings["policy_kwargs"].update(policy_overrides or {})
    team = FDMARL("MlpCommPolicy", env_fn, engine=engine, **settings)
    team.learn(0)  # loggers and env state, no update
    return team


def all_parameters(team):
    return {
        f"{agent_id}.{name}": tensor.detach().clone()
        for agent_id, agent in team.agents.items()
        for name, tensor in agent.policy.state_dict().items()
    }


def assert_same_parameters(first, second, atol):
    a, b = all_parameters(first), all_parameters(second)
    assert a.keys() == b.keys()
    for name in a:
        assert th.allclose(a[name], b[name], atol=atol, rtol=0), (name, (a[name] - b[name]).abs().max())


def train_on_the_same_rollouts(loop_team, stacked_team, n_updates, influence_first=False):
    """
    The loop team collects; both teams train on its buffers; their parameters stay equal within 1e-5.
    ``influence_first``: the stacked team computes the influence before training, as a rollout's end does (its MOC
    batches are then the ones built with the influence batches).
    """
    assert_same_parameters(loop_team, stacked_team, atol=0)
    for _ in range(n_updates):
        collect_rollout(loop_team)
        for agent_id, agent in stacked_team.agents.items():
            agent.rollout_buffer = copy.deepcopy(loop_team.agents[agent_id].rollout_buffer)
        loop_team.engine.train()
        if influence_first:
            stacked_team.engine.start_rollout()  # the weights the influence estimate uses
            stacked_team.engine.compute_influence()
        stacked_team.engine.train()
        assert_same_parameters(loop_team, stacked_team, atol=1e-5)


@pytest.mark.parametrize("env_fn", ENVS, ids=lambda f: f.__name__)
def test_groups_follow_architectures(env_fn):
    team = make_team(env_fn, "stacked")
    assert isinstance(team.engine, StackedEngine)
    assert sorted(team.engine.stacked_agents) == sorted(team.possible_agents)
    sizes = sorted(len(ids) for ids, _ in team.engine.groups)
    expected = {traffic_junction_env: [5], speaker_listener_env: [1, 1], smax_env: [3]}  # speaker, listener differ
    assert sizes == expected[env_fn]
    if env_fn is smax_env:
        assert all(group.has_action_mask for _, group in team.engine.groups)
    lstm = FDMARL("LstmCommPolicy", env_fn, engine="stacked", **SETTINGS)
    assert lstm.engine.groups == [] and sorted(lstm.engine.loop.agents) == sorted(lstm.possible_agents)


COMM_NET_ARCHS = pytest.mark.parametrize("comm_net_arch", [None, []], ids=["default", "no_hidden_comm_layer"])


@COMM_NET_ARCHS
@pytest.mark.parametrize("env_fn", ENVS, ids=lambda f: f.__name__)
def test_decisions_and_values_equal_each_agents_own_policy(env_fn, comm_net_arch):
    team = make_team(env_fn, "stacked", policy_overrides=dict(comm_net_arch=comm_net_arch))
    collect_rollout(team)
    reference = LoopEngine(team.agents)
    team.engine.start_rollout()
    inputs = {}
    for agent_id, agent in team.agents.items():
        buffer = agent.rollout_buffer
        inputs[agent_id] = {key: value[2] for key, value in buffer.observations.items()}  # a stored step, real inputs
    stacked = team.engine.decide(inputs, deterministic=True)
    looped = reference.decide(inputs, deterministic=True)
    everyone = set(team.possible_agents)
    stacked_values, looped_values = team.engine.values(inputs, everyone), reference.values(inputs, everyone)
    for agent_id in team.possible_agents:
        np.testing.assert_array_equal(stacked[agent_id].actions, looped[agent_id].actions)
        for field in ("values", "log_probs", "messages", "comm_values", "comm_log_probs", "sent"):
            np.testing.assert_allclose(getattr(stacked[agent_id], field), getattr(looped[agent_id], field), atol=1e-5)
        for a, b in zip(stacked_values[agent_id], looped_values[agent_id], strict=True):
            np.testing.assert_allclose(a, b, atol=1e-5)


@COMM_NET_ARCHS
@pytest.mark.parametrize("env_fn", ENVS, ids=lambda f: f.__name__)
def test_sampled_decisions_have_the_policys_log_probs(env_fn, comm_net_arch):
    team = make_team(env_fn, "stacked", policy_overrides=dict(comm_net_arch=comm_net_arch))
    collect_rollout(team)
    team.engine.start_rollout()
    inputs = {
        a: {key: value[1] for key, value in agent.rollout_buffer.observations.items()} for a, agent in team.agents.items()
    }
    decisions = team.engine.decide(inputs)
    for agent_id, agent in team.agents.items():
        decision = decisions[agent_id]
        with th.no_grad():
            _, log_prob, _, _, comm_log_prob, _ = agent.policy.evaluate_actions_and_messages(
                obs_as_tensor(inputs[agent_id], "cpu"), th.as_tensor(decision.actions), th.as_tensor(decision.messages)
            )
        np.testing.assert_allclose(decision.log_probs, log_prob.numpy(), atol=1e-5)
        np.testing.assert_allclose(decision.comm_log_probs, comm_log_prob.numpy(), atol=1e-5)
        np.testing.assert_allclose(decision.sent, np.tanh(decision.messages), atol=1e-6)


@pytest.mark.parametrize("influence_first", [False, True], ids=["train_only", "influence_then_train"])
@pytest.mark.parametrize("env_fn", ENVS, ids=lambda f: f.__name__)
def test_three_updates_equal_the_loop_engine(env_fn, influence_first):
    # Small clip norms and one agent with its own clip norm and learning rate: clipping is per agent.
    loop_team = make_team(env_fn, "loop", max_grad_norm=0.05, normalize_advantage=True)
    stacked_team = make_team(env_fn, "stacked", max_grad_norm=0.05, normalize_advantage=True)
    for team in (loop_team, stacked_team):
        odd = team.agents[team.possible_agents[-1]]
        odd.max_grad_norm = 0.5
        odd.policy.optimizer.param_groups[0]["lr"] = odd.learning_rate = 3e-3
        odd.lr_schedule = lambda _: 3e-3
    train_on_the_same_rollouts(loop_team, stacked_team, n_updates=3, influence_first=influence_first)
    for agent_id, agent in stacked_team.agents.items():
        reference = loop_team.agents[agent_id]
        for optimizer in ("optimizer", "moc_optimizer"):
            states = [getattr(a.policy, optimizer).state_dict()["state"] for a in (agent, reference)]
            assert states[0].keys() == states[1].keys()
            for key in states[0]:
                for name, value in states[0][key].items():
                    assert th.allclose(th.as_tensor(value), th.as_tensor(states[1][key][name]), atol=1e-5), (
                        agent_id,
                        key,
                        name,
                    )
        assert agent._n_updates == reference._n_updates == 3


def test_three_updates_with_the_action_influence_equal_the_loop_engine():
    # the action MOC is not stacked: each agent of a group computes its own influence and trains its own MOC
    policy_overrides = dict(message_sees_inbox=False)
    loop_team = make_team(traffic_junction_env, "loop", policy_overrides, influence_target="action", comm_coef=0.1)
    stacked_team = make_team(traffic_junction_env, "stacked", policy_overrides, influence_target="action", comm_coef=0.1)
    assert len(stacked_team.engine.groups) == 1 and not stacked_team.engine.groups[0][1].stacks_moc
    train_on_the_same_rollouts(loop_team, stacked_team, n_updates=3, influence_first=True)


@pytest.mark.parametrize(
    "team_overrides",
    [dict(comm_dim=0), dict(policy_kwargs=dict(net_arch=[])), dict(comm_dim=0, policy_kwargs=dict(net_arch=[]))],
    ids=["no_channel", "no_hidden_layers", "no_channel_no_hidden_layers"],
)
def test_three_updates_equal_the_loop_engine_without_a_channel_or_hidden_layers(team_overrides):
    settings = {**copy.deepcopy(SETTINGS), **team_overrides}
    teams = [FDMARL("MlpCommPolicy", traffic_junction_env, engine=engine, **settings) for engine in ("loop", "stacked")]
    for team in teams:
        team.learn(0)
    assert sorted(teams[1].engine.stacked_agents) == sorted(teams[1].possible_agents)
    train_on_the_same_rollouts(*teams, n_updates=3, influence_first=True)


@pytest.mark.parametrize(
    "policy_overrides",
    [{}, dict(moc_net_arch=[]), dict(moc_net_arch=[8], activation_fn=th.nn.ReLU)],
    ids=["tanh_moc", "moc_without_hidden_layers", "relu_moc"],
)
def test_influence_equals_each_agents_own_estimate(policy_overrides):
    # Messages sent with noise; then near-zero noise makes the counterfactuals deterministic (the message means),
    # and the moment-matched KL has no sampling: both engines must give the same numbers.
    team = make_team(traffic_junction_env, "stacked", policy_overrides, kl_estimator="moment")
    collect_rollout(team)
    for agent in team.agents.values():
        with th.no_grad():
            agent.policy.comm_log_std.fill_(-18.0)
    team.engine.start_rollout()
    stacked = team.engine.compute_influence()
    for agent_id, agent in team.agents.items():
        own = agent.compute_influence_rewards()
        assert own.shape == (team.n_steps, team.n_envs)
        np.testing.assert_allclose(stacked[agent_id], own, atol=1e-4)
    assert any(np.abs(values).sum() > 0 for values in stacked.values())


def test_influence_in_chunks_of_steps_equals_one_call(monkeypatch):
    from sb3_fdmarl.team import stacked_influence

    team = make_team(traffic_junction_env, "stacked", kl_estimator="moment")
    collect_rollout(team)
    for agent in team.agents.values():
        with th.no_grad():
            agent.policy.comm_log_std.fill_(-18.0)  # deterministic counterfactuals: the draws do not matter
    team.engine.start_rollout()
    one_call = team.engine.compute_influence()
    monkeypatch.setattr(stacked_influence, "COUNTERFACTUAL_ROWS_PER_CHUNK", 1)  # one step per chunk
    team.engine.start_rollout()
    chunked = team.engine.compute_influence()
    assert any(np.abs(values).sum() > 0 for values in one_call.values())
    for agent_id, values in one_call.items():
        np.testing.assert_allclose(chunked[agent_id], values, atol=1e-6)


def test_pair_rows_equal_the_advanced_index():
    from sb3_fdmarl.team.stacked_influence import _pair_rows

    generator = th.Generator().manual_seed(0)
    mixture = th.randn(3, 4, 5, 6, 7, generator=generator)  # (agents, counterfactuals, steps, partners, outputs)
    pairs = th.nonzero(th.rand(3, 5, 6, generator=generator) < 0.3, as_tuple=True)
    assert 0 < len(pairs[0]) < 90
    expected = mixture[pairs[0], :, pairs[1], pairs[2]].transpose(0, 1)
    assert th.equal(_pair_rows(mixture, *pairs), expected)


def test_rollout_batches_equal_the_influence_and_moc_batches_built_apart():
    team = make_team(traffic_junction_env, "stacked")
    collect_rollout(team)
    for agent in team.agents.values():
        influence_batch, moc_batch = agent.rollout_batches()
        for together, apart in ((influence_batch, agent.influence_batch()), (moc_batch, agent.moc_batch())):
            assert together is not None and apart is not None
            for field in together._fields:
                a, b = getattr(together, field), getattr(apart, field)
                for key in a if isinstance(a, dict) else [None]:
                    x, y = (a[key], b[key]) if key is not None else (a, b)
                    assert x.shape == y.shape and np.array_equal(np.asarray(x), np.asarray(y)), field
        # the MOC's inputs are the features of the inputs at t+1 for the steps t that have a t+2
        observations = agent.rollout_buffer.with_final().observations
        with th.no_grad():
            inputs = {key: value[1:-1].reshape(-1, *value.shape[2:]) for key, value in observations.items()}
            expected = agent.policy.moc_features(obs_as_tensor(inputs, agent.device))
        assert th.equal(moc_batch.features, expected)


def test_learning_through_the_stacked_engine_logs_like_the_loop():
    team = FDMARL("MlpCommPolicy", traffic_junction_env, **SETTINGS)
    team.learn(3 * team.n_envs * team.n_steps, log_interval=1)
    for agent in team.agents.values():
        assert agent._n_updates == 3
        logged = agent.logger.name_to_value  # the last update's records, not dumped yet (due: every update is dumped)
        assert {"train/policy_loss", "train/comm_policy_loss", "train/moc_loss", "train/explained_variance"} <= set(logged)


def test_agent_losses_have_zero_gradient_on_other_agents():
    team = make_team(traffic_junction_env, "stacked")
    collect_rollout(team)
    (_, group), *_ = team.engine.groups
    for agent in team.agents.values():  # rewards in every agent's buffer, so every loss term is non-trivial
        agent.rollout_buffer.advantages[:] = np.random.default_rng(0).normal(size=agent.rollout_buffer.advantages.shape)
    losses, _, _ = group.policy_losses()
    assert_no_gradient_on_other_agents(group, losses)


def test_changing_one_agents_rewards_changes_only_its_parameters():
    teams = [make_team(traffic_junction_env, "stacked") for _ in range(2)]
    collect_rollout(teams[0])
    changed = teams[0].possible_agents[1]
    for agent_id, agent in teams[1].agents.items():
        agent.rollout_buffer = copy.deepcopy(teams[0].agents[agent_id].rollout_buffer)
    buffer = teams[1].agents[changed].rollout_buffer
    buffer.advantages += 5.0
    buffer.comm_advantages -= 3.0
    buffer.returns += 1.0
    for team in teams:
        team.engine.train()
    before, after = all_parameters(teams[0]), all_parameters(teams[1])
    for name in before:
        same = th.equal(before[name], after[name])
        assert same == (not name.startswith(f"{changed}.") or "moc" in name), name


def test_saved_agent_files_hold_only_their_own_weights(tmp_path):
    team = FDMARL("MlpCommPolicy", traffic_junction_env, **SETTINGS)
    team.learn(2 * team.n_envs * team.n_steps)
    team.save(tmp_path / "team")
    agent_id = team.possible_agents[2]
    lone = CommA2C(
        "MlpCommPolicy",
        AgentSpaceVecEnv(*team.agent_spaces(agent_id), team.n_envs),
        comm_dim=SETTINGS["comm_dim"],
        policy_kwargs=SETTINGS["policy_kwargs"],
        **SETTINGS["agent_kwargs"],
    )
    lone.save(tmp_path / "lone.zip")

    def policy_file(path):
        with zipfile.ZipFile(path) as archive:
            return archive.read("policy.pth")

    saved, alone = policy_file(tmp_path / "team" / f"{agent_id}.zip"), policy_file(tmp_path / "lone.zip")
    assert len(saved) == len(alone)
    weights = th.load(io.BytesIO(saved), weights_only=True)
    assert weights.keys() == th.load(io.BytesIO(alone), weights_only=True).keys()
    for name, tensor in weights.items():
        assert th.equal(tensor, team.agents[agent_id].policy.state_dict()[name])
    loaded = CommA2C.load(os.fspath(tmp_path / "team" / f"{agent_id}.zip"))
    assert th.equal(loaded.policy.action_net.weight, team.agents[agent_id].policy.action_net.weight)


def test_unknown_engine_is_rejected():
    with pytest.raises(ValueError, match=r"unknown engine 'fast'; allowed: \('stacked', 'loop', 'ray'\)"):
        FDMARL("MlpCommPolicy", traffic_junction_env, engine="fast")


def test_an_optimizer_replaced_by_the_user_is_the_one_stepped():
    team = make_team(traffic_junction_env, "stacked")
    team.learn(team.n_envs * team.n_steps, reset_num_timesteps=False)
    agent = team.agents[team.possible_agents[0]]
    old = agent.policy.optimizer
    agent.policy.optimizer = th.optim.SGD(agent.policy.policy_parameters(), lr=1e-3, momentum=0.9)
    team.learn(team.n_envs * team.n_steps, reset_num_timesteps=False)
    assert agent.policy.optimizer.state and all("momentum_buffer" in entry for entry in agent.policy.optimizer.state.values())
    assert old.state and all(int(entry["step"]) == 1 for entry in old.state.values())  # not stepped after its replacement
