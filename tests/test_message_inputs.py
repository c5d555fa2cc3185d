"""``message_sees_inbox=False``: the message head reads the agent's own observation and action, never its inbox."""

import copy

import numpy as np
import pytest
import torch as th
from helpers import collect_rollout
from stable_baselines3.common.utils import obs_as_tensor
from test_stacked_engine import SETTINGS, assert_same_parameters, traffic_junction_env, train_on_the_same_rollouts

from sb3_fdmarl import FDMARL, CommA2C
from sb3_fdmarl.agent_inputs import INBOX_KEY
from sb3_fdmarl.team import LoopEngine


def deaf_team(engine: str, **agent_kwargs) -> FDMARL:
    settings = copy.deepcopy(SETTINGS)
    settings["policy_kwargs"].update(message_sees_inbox=False, comm_mean_gain=1.0)
    settings["agent_kwargs"].update(agent_kwargs)
    team = FDMARL("MlpCommPolicy", traffic_junction_env, engine=engine, influence_coef=1.0, **settings)
    team.learn(0)
    return team


def stored_inputs(team: FDMARL, step: int) -> dict[str, dict[str, np.ndarray]]:
    return {a: {k: v[step] for k, v in agent.rollout_buffer.observations.items()} for a, agent in team.agents.items()}


def test_the_message_ignores_the_inbox_and_the_action_does_not():
    team = deaf_team("loop")
    collect_rollout(team)
    policy = team.agents["car_0"].policy
    obs = obs_as_tensor(stored_inputs(team, 2)["car_0"], "cpu")
    loud = dict(obs, **{INBOX_KEY: th.rand_like(obs[INBOX_KEY]) * 2 - 1})
    actions = th.zeros(len(obs[INBOX_KEY]), dtype=th.long)
    with th.no_grad():
        means = [policy.message_distribution(o, actions).distribution.mean for o in (obs, loud)]
        logits = [policy.get_distribution(o).distribution.logits for o in (obs, loud)]
    assert th.equal(means[0], means[1])
    assert not th.allclose(logits[0], logits[1])
    hearing = FDMARL("MlpCommPolicy", traffic_junction_env, **SETTINGS).agents["car_0"].policy
    hearing.load_state_dict(policy.state_dict())  # same weights, the paper's message inputs
    with th.no_grad():
        heard = [hearing.message_distribution(o, actions).distribution.mean for o in (obs, loud)]
    assert not th.allclose(heard[0], heard[1])


def test_stacked_decisions_influence_and_updates_equal_the_loop_engine():
    stacked = deaf_team("stacked", positive_listening_coef=0.1, positive_signalling_coef=0.1)
    collect_rollout(stacked)
    reference = LoopEngine(stacked.agents)
    stacked.engine.start_rollout()
    inputs = stored_inputs(stacked, 3)
    mine, theirs = stacked.engine.decide(inputs, deterministic=True), reference.decide(inputs, deterministic=True)
    for agent_id in stacked.possible_agents:
        np.testing.assert_array_equal(mine[agent_id].actions, theirs[agent_id].actions)
        np.testing.assert_allclose(mine[agent_id].messages, theirs[agent_id].messages, atol=1e-5)
    for agent in stacked.agents.values():
        with th.no_grad():
            agent.policy.comm_log_std.fill_(-18.0)  # deterministic counterfactuals: both estimates comparable
        agent.kl_estimator = "moment"
    stacked.engine.start_rollout()
    influence = stacked.engine.compute_influence()
    for agent_id, agent in stacked.agents.items():
        np.testing.assert_allclose(influence[agent_id], agent.compute_influence_rewards(), atol=1e-4)

    loop_team = deaf_team("loop", positive_listening_coef=0.1, positive_signalling_coef=0.1)
    stacked_team = deaf_team("stacked", positive_listening_coef=0.1, positive_signalling_coef=0.1)
    assert_same_parameters(loop_team, stacked_team, atol=0)
    train_on_the_same_rollouts(loop_team, stacked_team, n_updates=2)


def test_the_option_is_saved_and_a_non_boolean_is_rejected(tmp_path):
    agent = deaf_team("stacked").agents["car_1"]
    agent.save(tmp_path / "car_1.zip")
    assert CommA2C.load(tmp_path / "car_1.zip").policy.message_sees_inbox is False
    with pytest.raises(ValueError, match="message_sees_inbox must be True or False, got 'no'"):
        FDMARL("MlpCommPolicy", traffic_junction_env, policy_kwargs=dict(message_sees_inbox="no"))
