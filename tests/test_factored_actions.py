"""The factored categorical action head: joint log-probabilities, validation, both engines alike."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from mpe2 import simple_reference_v3
from test_stacked_engine import make_team, train_on_the_same_rollouts

from sb3_fdmarl import CommA2C
from sb3_fdmarl.factored_actions import FactoredActionNet, check_action_factors, joint_log_probs
from sb3_fdmarl.team import LoopEngine

FACTORS = [10, 5]  # mpe2's moving speakers: action = say * 5 + move


def simple_reference_env():
    return simple_reference_v3.parallel_env(continuous_actions=False, max_cycles=25)


def test_joint_log_probs_are_the_product_of_the_factors_in_mixed_radix_order():
    logits = th.randn(7, sum(FACTORS))
    joint = joint_log_probs(logits, FACTORS)
    assert joint.shape == (7, 50)
    np.testing.assert_allclose(joint.exp().sum(-1).numpy(), 1.0, atol=1e-6)
    say, move = logits[:, :10].softmax(-1), logits[:, 10:].softmax(-1)
    for action in (0, 4, 5, 23, 49):
        expected = say[:, action // 5] * move[:, action % 5]
        np.testing.assert_allclose(joint[:, action].exp().numpy(), expected.numpy(), rtol=1e-5)
    three = joint_log_probs(th.randn(2, 2 + 3 + 4), [2, 3, 4])
    np.testing.assert_allclose(three.exp().sum(-1).numpy(), 1.0, atol=1e-6)


@pytest.mark.parametrize(
    ("factors", "space"),
    [([10, 4], spaces.Discrete(50)), ([50], spaces.Discrete(50)), ([1, 50], spaces.Discrete(50)), ([2, 2], spaces.Box(0, 1))],
)
def test_bad_factors_are_rejected(factors, space):
    with pytest.raises(ValueError, match="action_factors"):
        check_action_factors(factors, space)


def test_a_policy_with_factors_has_a_factored_head_that_saves_and_loads(tmp_path):
    team = make_team(simple_reference_env, "loop", dict(action_factors=FACTORS))
    agent = team.agents[team.possible_agents[0]]
    assert isinstance(agent.policy.action_net, FactoredActionNet)
    obs = {key: th.as_tensor(space.sample()[None]) for key, space in agent.observation_space.spaces.items()}
    probs = agent.policy.get_distribution(obs).distribution.probs
    assert probs.shape == (1, 50)
    latent_pi = agent.policy.mlp_extractor.forward_actor(agent.policy.moc_features(obs))
    factor_logits = agent.policy.action_net.linear(latent_pi)
    expected = joint_log_probs(factor_logits, FACTORS)
    np.testing.assert_allclose(probs.log().detach().numpy(), expected.detach().numpy(), atol=1e-5)
    agent.save(tmp_path / "agent")
    loaded = CommA2C.load(tmp_path / "agent")
    assert loaded.policy.action_factors == FACTORS
    for name, value in agent.policy.state_dict().items():
        assert th.equal(value, loaded.policy.state_dict()[name]), name


def test_factored_heads_stack_and_equal_the_loop_engine():
    overrides = dict(action_factors=FACTORS)
    stacked_team = make_team(simple_reference_env, "stacked", overrides)
    assert [len(ids) for ids, _ in stacked_team.engine.groups] == [2]
    inputs = {
        agent_id: {key: space.sample()[None].repeat(4, 0) for key, space in agent.observation_space.spaces.items()}
        for agent_id, agent in stacked_team.agents.items()
    }
    stacked_team.engine.start_rollout()
    stacked = stacked_team.engine.decide(inputs, deterministic=True)
    looped = LoopEngine(stacked_team.agents).decide(inputs, deterministic=True)
    for agent_id in stacked_team.possible_agents:
        np.testing.assert_array_equal(stacked[agent_id].actions, looped[agent_id].actions)
        np.testing.assert_allclose(stacked[agent_id].log_probs, looped[agent_id].log_probs, atol=1e-5)
    train_on_the_same_rollouts(make_team(simple_reference_env, "loop", overrides), stacked_team, n_updates=3)
