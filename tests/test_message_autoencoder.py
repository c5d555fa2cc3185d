"""The message-autoencoder aid (Lin et al. 2021): each agent's messages learn to encode its own observation."""

import copy

import numpy as np
import pytest
import torch as th
from helpers import collect_rollout
from test_stacked_engine import SETTINGS, make_team, traffic_junction_env, train_on_the_same_rollouts
from toy_envs import ReferentialGame

from sb3_fdmarl import FDMARL, CommA2C
from sb3_fdmarl.agent_inputs import OBS_KEY

AUTOENCODER = dict(message_autoencoder_coef=1.0)


def _rollout_batch(team: FDMARL, agent_id: str) -> tuple[CommA2C, dict[str, th.Tensor], th.Tensor, th.Tensor, th.Tensor]:
    agent = team.agents[agent_id]
    data = next(agent.rollout_buffer.get(batch_size=None))
    return agent, data.observations, data.actions.long().flatten(), data.messages, data.active


def test_off_builds_no_decoder_and_on_adds_exactly_the_weighted_reconstruction():
    assert all(agent.policy.message_decoder is None for agent in make_team(traffic_junction_env, "loop").agents.values())
    team = make_team(traffic_junction_env, "loop", **AUTOENCODER)
    collect_rollout(team)
    agent, _, _, _, _ = _rollout_batch(team, team.possible_agents[0])
    data = next(agent.rollout_buffer.get(batch_size=None))
    with_aid, terms = agent.compute_loss(data)
    agent.message_autoencoder_coef = 0.0
    without, off_terms = agent.compute_loss(data)
    assert "message_reconstruction" not in off_terms
    assert with_aid.item() == pytest.approx(without.item() + terms["message_reconstruction"], abs=1e-6)


def test_reconstruction_decodes_the_sent_message_with_a_reparameterised_gradient():
    team = make_team(traffic_junction_env, "loop", **AUTOENCODER)
    collect_rollout(team)
    agent, obs, actions, messages, _ = _rollout_batch(team, team.possible_agents[0])
    policy = agent.policy
    error = policy.message_reconstruction_error(obs, actions, messages)
    distribution = policy.message_distribution(obs, actions).distribution
    noise = ((messages - distribution.mean) / distribution.stddev).detach()
    resampled = th.tanh(distribution.mean + distribution.stddev * noise)  # the same sample, u = mean + std * noise
    expected = ((policy.message_decoder(resampled) - obs[OBS_KEY].float().flatten(1)) ** 2).mean(-1)
    assert th.allclose(error, expected, atol=1e-6)
    assert th.allclose(error, ((policy.message_decoder(th.tanh(messages)) - obs[OBS_KEY].flatten(1)) ** 2).mean(-1), atol=1e-5)
    parameters = [policy.comm_net.weight, policy.comm_log_std, policy.action_net.weight, *policy.message_decoder.parameters()]
    got = th.autograd.grad(error.sum(), parameters, allow_unused=True)
    want = th.autograd.grad(expected.sum(), parameters, allow_unused=True)
    for gradient, reference in zip(got[:2], want[:2], strict=True):  # the message mean and noise level learn
        assert th.allclose(gradient, reference, atol=1e-5) and th.count_nonzero(gradient) > 0
    assert got[2] is None  # the action head is not part of it
    assert all(th.allclose(g, w, atol=1e-5) for g, w in zip(got[3:], want[3:], strict=True))


def _team_reconstructing_actions(engine: str) -> FDMARL:
    settings = copy.deepcopy(SETTINGS)
    settings["policy_kwargs"]["message_decoder_target"] = "observation_and_action"
    settings["agent_kwargs"].update(AUTOENCODER)
    team = FDMARL("MlpCommPolicy", traffic_junction_env, engine=engine, **settings)
    team.learn(0)
    return team


def test_the_action_target_appends_the_one_hot_action_the_message_was_sent_with():
    team = _team_reconstructing_actions("loop")
    collect_rollout(team)
    agent, obs, actions, messages, _ = _rollout_batch(team, team.possible_agents[0])
    policy = agent.policy
    n_actions = int(agent.action_space.n)
    assert policy.message_decoder[-1].out_features == obs[OBS_KEY].flatten(1).shape[1] + n_actions
    distribution = policy.message_distribution(obs, actions).distribution
    noise = ((messages - distribution.mean) / distribution.stddev).detach()
    decoded = policy.message_decoder(th.tanh(distribution.mean + distribution.stddev * noise))
    target = th.cat([obs[OBS_KEY].float().flatten(1), th.nn.functional.one_hot(actions, n_actions).float()], dim=1)
    assert th.allclose(
        policy.message_reconstruction_error(obs, actions, messages), ((decoded - target) ** 2).mean(-1), atol=1e-6
    )
    with pytest.raises(ValueError, match="message_decoder_target"):
        FDMARL(
            "MlpCommPolicy",
            traffic_junction_env,
            policy_kwargs=dict(message_decoder_target="action"),
            agent_kwargs=AUTOENCODER,
        )


@pytest.mark.parametrize("target", ["observation", "observation_and_action"])
def test_stacked_autoencoder_equals_the_loop_engine(target):
    if target == "observation":
        loop_team, stacked_team = (
            make_team(traffic_junction_env, "loop", **AUTOENCODER),
            make_team(traffic_junction_env, "stacked", **AUTOENCODER),
        )
    else:
        loop_team, stacked_team = _team_reconstructing_actions("loop"), _team_reconstructing_actions("stacked")
    assert all(len(ids) == len(loop_team.possible_agents) for ids, _ in stacked_team.engine.groups)
    train_on_the_same_rollouts(loop_team, stacked_team, n_updates=3)
    for agent_id in loop_team.possible_agents:
        logged = [
            team.agents[agent_id].logger.name_to_value["train/message_reconstruction"] for team in (loop_team, stacked_team)
        ]
        assert logged[0] == pytest.approx(logged[1], rel=1e-5)


def test_reconstruction_loss_has_zero_gradient_on_other_agents():
    team = make_team(traffic_junction_env, "stacked", **AUTOENCODER)
    collect_rollout(team)
    (ids, group), *_ = team.engine.groups
    losses, terms, active_steps = group.policy_losses()
    acted = active_steps > 0
    assert acted.any() and (terms["message_reconstruction"][acted] > 0).all()
    parameters = [p for agent in group.agents for p in agent.policy.policy_parameters()]
    owners = [k for k, agent in enumerate(group.agents) for _ in agent.policy.policy_parameters()]
    for j in th.nonzero(acted).flatten().tolist():
        gradients = th.autograd.grad(losses[j], parameters, retain_graph=True, allow_unused=True)
        decoder = {id(p) for p in group.agents[j].policy.message_decoder.parameters()}
        assert all(th.count_nonzero(g) > 0 for p, g in zip(parameters, gradients, strict=True) if id(p) in decoder)
        for owner, gradient in zip(owners, gradients, strict=True):
            if owner != j:
                assert gradient is None or th.count_nonzero(gradient) == 0


def test_a_windowed_policy_decodes_the_newest_step_of_its_window():
    team = FDMARL(
        "LstmCommPolicy", traffic_junction_env, n_envs=4, comm_dim=3, seed=0, agent_kwargs=dict(n_steps=6, **AUTOENCODER)
    )
    team.learn(0)
    collect_rollout(team)
    agent, obs, actions, messages, _ = _rollout_batch(team, team.possible_agents[0])
    policy = agent.policy
    window, frame_width = obs[OBS_KEY].shape[1], obs[OBS_KEY].flatten(2).shape[2]
    assert window == 4 and policy.message_decoder[-1].out_features == frame_width
    distribution = policy.message_distribution(obs, actions).distribution
    noise = ((messages - distribution.mean) / distribution.stddev).detach()
    decoded = policy.message_decoder(th.tanh(distribution.mean + distribution.stddev * noise))
    newest = obs[OBS_KEY][:, -1].float().flatten(1)
    assert th.allclose(
        policy.message_reconstruction_error(obs, actions, messages), ((decoded - newest) ** 2).mean(-1), atol=1e-6
    )
    assert not th.allclose(newest, obs[OBS_KEY][:, 0].float().flatten(1))  # the oldest step is another target


@pytest.mark.parametrize("policy", ["MlpCommPolicy", "LstmCommPolicy"])
def test_messages_learn_to_encode_the_own_observation(policy: str):
    """The speaker's messages start as noise (mean gain 0.01); the aid alone makes them carry its private bit."""
    team = FDMARL(
        policy,
        ReferentialGame,
        n_envs=8,
        comm_dim=2,
        seed=0,
        influence_coef=0.0,
        policy_kwargs=dict(net_arch=[16]),
        agent_kwargs=dict(n_steps=8, learning_rate=3e-3, message_autoencoder_coef=1.0),
    )
    team.learn(4096)
    speaker = team.agents["speaker"]
    own_space = speaker.observation_space[OBS_KEY]
    own = speaker.rollout_buffer.observations[OBS_KEY].reshape(-1, *own_space.shape)
    if policy == "LstmCommPolicy":
        own = own[:, -1]  # the newest step of each window
    active = speaker.rollout_buffer.active.reshape(-1) > 0
    constant_guess = float(np.var(own[active], axis=0).mean())  # the best a decoder of noise can do
    assert speaker.logger.name_to_value["train/message_reconstruction"] < 0.1 * constant_guess


def test_a_decoder_is_required_and_saved(tmp_path):
    with pytest.raises(ValueError, match="message_decoder_net_arch"):
        FDMARL(
            "MlpCommPolicy",
            traffic_junction_env,
            policy_kwargs=dict(message_decoder_net_arch=None),
            agent_kwargs=AUTOENCODER,
        )
    with pytest.raises(ValueError, match="message_autoencoder_coef"):
        FDMARL("MlpCommPolicy", traffic_junction_env, agent_kwargs=dict(message_autoencoder_coef=-1.0))
    team = FDMARL("MlpCommPolicy", traffic_junction_env, seed=0, agent_kwargs=AUTOENCODER)
    agent = next(iter(team.agents.values()))
    agent.save(tmp_path / "agent.zip")
    loaded = CommA2C.load(tmp_path / "agent.zip")
    assert loaded.message_autoencoder_coef == 1.0
    assert loaded.policy.message_decoder_target == "observation"
    for mine, theirs in zip(
        agent.policy.message_decoder.parameters(), loaded.policy.message_decoder.parameters(), strict=True
    ):
        assert th.equal(mine, theirs)
