"""The action influence (sb3_fdmarl.action_influence): its estimator, what it scores, its batches and its privacy."""

import copy
import math

import numpy as np
import pytest
import torch as th
from helpers import collect_rollout

from sb3_fdmarl import FDMARL
from sb3_fdmarl.action_influence import (
    action_influence,
    action_moc_nll,
    pair_predictions,
    partner_contexts,
)
from sb3_fdmarl.comm_batches import MocBatch
from sb3_fdmarl.envs import make
from sb3_fdmarl.moc import ModelOfOtherCommunication
from sb3_fdmarl.rollout_batches import build_action_influence_batch, build_action_moc_batch


@pytest.mark.parametrize("net_arch", [[8, 8], [5], []])
def test_pair_predictions_are_the_mocs_output_for_the_pairs_partner(net_arch):
    th.manual_seed(0)
    moc = ModelOfOtherCommunication(10, 3, 4, net_arch)
    contexts, partners, messages = th.randn(7, 10), th.tensor([0, 1, 2, 3, 3, 1, 0]), th.randn(5, 7, 3)
    with th.no_grad():
        mean, std = pair_predictions(moc, contexts, partners, messages)
        full_mean, full_std = moc(contexts.expand(5, 7, 10), messages)  # (5, 7, partner, 3)
    np.testing.assert_allclose(mean, full_mean[:, th.arange(7), partners], atol=1e-6)
    np.testing.assert_allclose(std, full_std[:, th.arange(7), partners], atol=1e-6)


def test_partner_contexts_hide_each_partners_own_slot():
    features, own_next, received = th.ones(2, 3), th.full((2, 2), 2.0), th.arange(1.0, 13.0).reshape(2, 3, 2)
    contexts = partner_contexts(features, own_next, received)
    assert contexts.shape == (2, 3, 3 + 2 + 3 * 2)
    for j in range(3):
        heard = contexts[:, j, 5:].reshape(2, 3, 2)
        assert (heard[:, j] == 0).all()
        others = [slot for slot in range(3) if slot != j]
        assert th.equal(heard[:, others], received[:, others])
        assert (contexts[:, j, :3] == 1).all() and (contexts[:, j, 3:5] == 2).all()


def _linear_moc(context_dim: int, weight_on_message: float, std: float) -> ModelOfOtherCommunication:
    """A one-partner, one-dimensional MOC whose prediction is ``N(weight * c, std)`` whatever the context."""
    moc = ModelOfOtherCommunication(context_dim, 1, 1, net_arch=[])
    (layer,) = moc.net
    with th.no_grad():
        layer.weight.zero_()
        layer.bias.zero_()
        layer.weight[0, context_dim] = weight_on_message  # the mean row reads the message
        layer.bias[1] = math.log(std)  # the log-std row
    return moc


def _brute_force_kl(mean: float, std: float, component_means: list[float]) -> float:
    """KL(N(mean, std) || the equal-weight mixture of N(m, std)) by a Riemann sum on a fine grid."""
    x = np.linspace(mean - 12 * std, mean + 12 * std, 200_001)
    gauss = lambda m: np.exp(-0.5 * ((x - m) / std) ** 2) / (std * math.sqrt(2 * math.pi))  # noqa: E731
    p = gauss(mean)
    q = np.mean([gauss(m) for m in component_means], axis=0)
    return float(np.sum(p * (np.log(p + 1e-300) - np.log(q + 1e-300))) * (x[1] - x[0]))


def test_matches_an_enumeration_of_the_counterfactual_messages():
    moc = _linear_moc(context_dim=4, weight_on_message=2.0, std=0.5)
    sent = th.tensor([[0.3], [-0.6], [0.0]])
    counterfactuals = th.tensor([-0.5, 0.0, 0.5]).reshape(3, 1, 1).expand(3, 3, 1)  # the enumerated alternatives
    contexts = th.randn(3, 1, 4)
    with th.no_grad():
        estimate = action_influence(
            moc, contexts, sent, counterfactuals, th.ones(3, 1), n_kl_samples=40_000, generator=th.Generator().manual_seed(0)
        )
    expected = [_brute_force_kl(2.0 * c, 0.5, [2.0 * m for m in (-0.5, 0.0, 0.5)]) for c in (0.3, -0.6, 0.0)]
    np.testing.assert_allclose(estimate.numpy(), expected, atol=0.02)


def test_zero_when_the_prediction_ignores_my_message_or_nobody_answers():
    moc = _linear_moc(context_dim=4, weight_on_message=0.0, std=0.5)
    args = (moc, th.randn(6, 1, 4), th.rand(6, 1) * 2 - 1, th.rand(16, 6, 1) * 2 - 1)
    assert action_influence(*args, th.ones(6, 1), estimator="moment").abs().max() < 1e-6
    answering = _linear_moc(context_dim=4, weight_on_message=3.0, std=0.5)
    assert (action_influence(answering, *args[1:], th.zeros(6, 1)) == 0).all()
    assert (action_influence(answering, *args[1:], th.ones(6, 1)) > 0).all()


def _simulated_influence(action_effect: bool, echo: bool, seed: int = 0) -> float:
    """
    Two agents, one-dimensional messages. Partner j acts at t+1 on my message c_t (``action_effect``: its action is
    the sign of c_t; otherwise a coin flip) and its message at t+2 says that action (its observation holds its last
    action) plus, with ``echo``, what it heard at t+2 (my message c_{t+1}). My action MOC is trained on the pairs,
    then scores my messages.
    """
    generator = np.random.default_rng(seed)
    n = 4096
    sent, sent_next = np.tanh(generator.normal(size=(2, n, 1)))
    action = np.sign(sent) if action_effect else generator.choice([-1.0, 1.0], size=(n, 1))
    answer = 0.8 * action + (0.8 * sent_next if echo else 0.0) + 0.05 * generator.normal(size=(n, 1))
    features = th.as_tensor(generator.normal(size=(n, 2)), dtype=th.float32)  # my own observation: unrelated
    contexts = partner_contexts(features, th.as_tensor(sent_next, dtype=th.float32), th.zeros(n, 1, 1))
    batch = MocBatch(
        contexts, th.as_tensor(sent, dtype=th.float32), th.as_tensor(answer[:, None], dtype=th.float32), th.ones(n, 1)
    )
    th.manual_seed(seed)
    moc = ModelOfOtherCommunication(contexts.shape[-1], 1, 1, net_arch=[32, 32])
    optimizer = th.optim.Adam(moc.parameters(), lr=3e-3)
    for _ in range(600):
        loss = action_moc_nll(moc, batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    counterfactuals = th.tanh(th.randn(16, n, 1, generator=th.Generator().manual_seed(seed)))
    with th.no_grad():
        influence = action_influence(moc, contexts, batch.own_messages, counterfactuals, th.ones(n, 1))
    return float(influence.mean())


def test_pays_a_changed_action_and_not_an_echo():
    acted = _simulated_influence(action_effect=True, echo=False)
    acted_and_echoed = _simulated_influence(action_effect=True, echo=True)
    only_echoed = _simulated_influence(action_effect=False, echo=True)
    assert acted > 0.5  # about the entropy of the sign of my message: log 2 nats
    assert only_echoed < 0.05  # the echo of what it heard at t+2 is explained by the context
    assert acted_and_echoed <= acted + 0.1


TEAM = dict(n_envs=4, comm_dim=3, seed=0, policy_kwargs=dict(net_arch=[16, 16], message_sees_inbox=False))


def _team(engine: str = "loop", **agent_kwargs) -> FDMARL:
    team = FDMARL(
        "MlpCommPolicy",
        lambda: make("traffic_junction_v1-easy", p_arrive=(0.5, 0.5)),
        engine=engine,
        influence_coef=1.0,
        agent_kwargs=dict(n_steps=6, influence_target="action", **agent_kwargs),
        **copy.deepcopy(TEAM),
    )
    team.learn(0)
    return team


def test_rollout_batches_line_up_the_steps():
    team = _team()
    collect_rollout(team)
    agent = next(iter(team.agents.values()))
    steps = agent.rollout_buffer.with_final()
    batch = build_action_influence_batch(agent.policy, agent.rollout_buffer, steps)
    n_steps, n_envs, d = team.n_steps, team.n_envs, agent.comm_dim
    assert batch.contexts.shape[:2] == (n_steps * n_envs, agent.policy.n_other_agents)
    assert (batch.valid[-1] == 0).all()  # the last step's partners answer in the next rollout
    contexts = batch.contexts.reshape(n_steps, n_envs, *batch.contexts.shape[1:])
    features_dim = agent.policy.features_dim
    own_next = contexts[:-1, :, 0, features_dim : features_dim + d]  # the message the agent sent at t+1
    np.testing.assert_allclose(own_next.numpy(), np.tanh(agent.rollout_buffer.messages[1:]), atol=1e-6)
    moc_batch = build_action_moc_batch(agent.policy, agent.rollout_buffer, steps)
    assert moc_batch is not None
    mask = moc_batch.target_mask.reshape(n_steps, n_envs, -1)
    assert (mask[-2:] == 0).all() and mask[:-2].sum() > 0  # the targets are the messages received at t+3
    influence = agent.compute_influence_rewards()
    assert influence.shape == (n_steps, n_envs) and (influence >= 0).all() and (influence[-1] == 0).all()


def test_built_only_from_the_agents_own_buffer_and_parameters():
    team = _team()
    collect_rollout(team)
    agent_id, *others = team.possible_agents
    agent = team.agents[agent_id]
    before = build_action_influence_batch(agent.policy, agent.rollout_buffer, agent.rollout_buffer.with_final())
    for other in others:  # another agent's observations, actions and parameters change; its messages are not touched
        buffer = team.agents[other].rollout_buffer
        buffer.actions[:] = 1 - buffer.actions
        for value in buffer.observations.values():
            value[:] = np.random.default_rng(0).normal(size=value.shape)
        with th.no_grad():
            for parameter in team.agents[other].policy.parameters():
                parameter.add_(1.0)
    after = build_action_influence_batch(agent.policy, agent.rollout_buffer, agent.rollout_buffer.with_final())
    for first, second in zip(before, after, strict=True):
        if isinstance(first, dict):
            assert all(th.equal(first[key], second[key]) for key in first)
        elif isinstance(first, th.Tensor):
            assert th.equal(first, second)
        else:
            np.testing.assert_array_equal(first, second)


def _saved(team: FDMARL, folder) -> str:
    team.save(str(folder / "team"))
    return str(folder / "team")


def test_the_probe_measures_a_team_trained_without_influence_and_changes_no_policy(tmp_path):
    from sb3_fdmarl.influence_probe import probe_influence

    team = _team(comm_coef=0.0, message_autoencoder_coef=1.0)
    team.learn(2 * team.n_steps * team.n_envs, reset_num_timesteps=False)
    before = {agent_id: copy.deepcopy(agent.policy.state_dict()) for agent_id, agent in team.agents.items()}
    probed = probe_influence(team, n_train_rollouts=3, n_measure_rollouts=2)
    assert set(probed) == {"message", "action", "message_marginal", "action_marginal"}
    assert all(np.isfinite(value) and value >= 0 for value in probed.values())
    for agent_id, agent in team.agents.items():
        assert all(th.equal(value, before[agent_id][name]) for name, value in agent.policy.state_dict().items())
    loaded = FDMARL.load(_saved(team, tmp_path), lambda: make("traffic_junction_v1-easy", p_arrive=(0.5, 0.5)))
    assert np.isfinite(probe_influence(loaded, n_train_rollouts=2, n_measure_rollouts=1)["action"])  # never trained here
    silent = FDMARL("MlpCommPolicy", lambda: make("traffic_junction_v1-easy"), n_envs=2, comm_dim=0, seed=0)
    silent.learn(0)
    assert all(np.isnan(value) for value in probe_influence(silent, n_train_rollouts=1, n_measure_rollouts=1).values())


def test_marginal_counterfactuals_are_messages_the_agent_sent():
    team = _team(comm_coef=0.1, counterfactual_messages="marginal")
    collect_rollout(team)
    agent = next(iter(team.agents.values()))
    buffer = agent.rollout_buffer
    batch = build_action_influence_batch(agent.policy, agent.rollout_buffer, buffer.with_final())
    counterfactuals = agent.sample_counterfactuals(batch.current_obs, batch.actions)
    assert counterfactuals.shape == (agent.n_counterfactuals, team.n_steps * team.n_envs, agent.comm_dim)
    sent = th.tanh(th.as_tensor(buffer.messages[buffer.active > 0]))
    distances = th.cdist(counterfactuals.reshape(-1, agent.comm_dim), sent)
    assert distances.min(1).values.max() < 1e-3  # each one is a message it sent at an active step (cdist rounding)
    assert (agent.compute_influence_rewards() >= 0).all()
    with pytest.raises(ValueError, match="unknown counterfactual_messages 'other'"):
        _team(counterfactual_messages="other")
