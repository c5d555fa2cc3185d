"""GAE of both heads, the callback's reach, and the absent-step mask."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from helpers import collect_rollout, counting_team
from stable_baselines3.common.buffers import DictRolloutBuffer, RolloutBuffer

from sb3_fdmarl import FDMARL, InfluenceRewardCallback
from sb3_fdmarl.buffers import CommRolloutBuffer, compute_gae, compute_returns_of_buffers
from sb3_fdmarl.envs import grid_meet_v0


def _grid_team(**kwargs) -> FDMARL:
    defaults = dict(n_envs=2, comm_dim=3, seed=0, policy_kwargs=dict(net_arch=[16]), agent_kwargs=dict(n_steps=6))
    defaults.update(kwargs)
    return FDMARL("MlpCommPolicy", lambda: grid_meet_v0.parallel_env(size=8), **defaults)


def test_env_gae_is_sb3s():
    rng = np.random.default_rng(0)
    n_steps, n_envs = 7, 3
    obs_space, action_space = spaces.Box(-1, 1, (2,)), spaces.Discrete(2)
    reference = RolloutBuffer(n_steps, obs_space, action_space, gamma=0.97, gae_lambda=0.9, n_envs=n_envs)
    rewards = rng.normal(size=(n_steps, n_envs)).astype(np.float32)
    values = rng.normal(size=(n_steps, n_envs)).astype(np.float32)
    starts = (rng.random((n_steps, n_envs)) < 0.3).astype(np.float32)
    for t in range(n_steps):
        reference.add(
            np.zeros((n_envs, 2)), np.zeros((n_envs, 1)), rewards[t], starts[t], th.tensor(values[t]), th.zeros(n_envs)
        )
    last_values, dones = rng.normal(size=n_envs).astype(np.float32), np.array([True, False, False])
    reference.compute_returns_and_advantage(th.tensor(last_values), dones)
    advantages, returns = compute_gae(rewards, values, starts, last_values, dones, 0.97, 0.9)
    np.testing.assert_array_equal(advantages, reference.advantages)
    np.testing.assert_array_equal(returns, reference.returns)


def _random_buffer(rng, gamma, gae_lambda, comm_dim=2, n_steps=5, n_envs=3) -> tuple[CommRolloutBuffer, DictRolloutBuffer]:
    """A filled CommRolloutBuffer and SB3's DictRolloutBuffer given the same steps."""
    space = spaces.Dict({"obs": spaces.Box(-1, 1, (2,)), "cell": spaces.Discrete(4), "inbox": spaces.Box(-1, 1, (2,))})
    kwargs = dict(gamma=gamma, gae_lambda=gae_lambda, n_envs=n_envs)
    buffer = CommRolloutBuffer(n_steps, space, spaces.Discrete(3), comm_dim=comm_dim, n_other_agents=1, **kwargs)
    reference = DictRolloutBuffer(n_steps, space, spaces.Discrete(3), **kwargs)
    for _ in range(n_steps):
        obs = {"obs": rng.normal(size=(n_envs, 2)), "cell": rng.integers(0, 4, n_envs), "inbox": rng.normal(size=(n_envs, 2))}
        step = [rng.integers(0, 3, (n_envs, 1)), rng.normal(size=n_envs), (rng.random(n_envs) < 0.3).astype(np.float32)]
        value, log_prob = th.as_tensor(rng.normal(size=n_envs)), th.as_tensor(rng.normal(size=n_envs))
        buffer.add(
            obs,
            *step,
            value.numpy(),
            log_prob,
            active=np.ones(n_envs),
            comm_reward=rng.normal(size=n_envs),
            message=rng.normal(size=(n_envs, comm_dim)),
            comm_value=rng.normal(size=n_envs),
            comm_log_prob=rng.normal(size=n_envs),
            inbox_present=np.ones((n_envs, 1)),
        )
        reference.add(obs, *step, value, log_prob)
    return buffer, reference


def test_stored_steps_are_sb3s():
    buffer, reference = _random_buffer(np.random.default_rng(1), 0.99, 0.95)
    assert buffer.full and reference.full and buffer.pos == reference.pos
    for key in reference.observations:
        np.testing.assert_array_equal(buffer.observations[key], reference.observations[key])
    for name in ("actions", "rewards", "episode_starts", "values", "log_probs"):
        np.testing.assert_array_equal(getattr(buffer, name), getattr(reference, name))


def test_gae_of_several_buffers_at_once_is_each_buffers_own():
    rng = np.random.default_rng(2)
    settings = [(0.99, 0.95, 2), (0.99, 0.95, 0), (0.9, 1.0, 2), (0.99, 0.95, 2)]  # (gamma, gae_lambda, comm_dim)
    buffers = [_random_buffer(rng, gamma, lam, comm_dim)[0] for gamma, lam, comm_dim in settings]
    for k, buffer in enumerate(buffers):
        last = np.random.default_rng(k).normal(size=(2, buffer.n_envs))
        buffer.set_last_values(last[0], np.array([True, False, False]), last[1] if buffer.comm_dim else None)
    compute_returns_of_buffers(buffers)
    for buffer in buffers:
        heads = [("", buffer.last_values)] + ([("comm_", buffer.last_comm_values)] if buffer.comm_dim else [])
        for prefix, last_values in heads:
            own = compute_gae(
                getattr(buffer, f"{prefix}rewards"),
                getattr(buffer, f"{prefix}values"),
                buffer.episode_starts,
                last_values,
                buffer.last_dones,
                buffer.gamma,
                buffer.gae_lambda,
            )
            for name, expected in zip(("advantages", "returns"), own, strict=True):
                np.testing.assert_array_equal(getattr(buffer, prefix + name), expected)
                assert getattr(buffer, prefix + name).base is None  # its own array, not a view on the stacked one
    np.testing.assert_array_equal(buffers[1].comm_advantages, 0.0)  # no channel: the comm head is left alone


def test_comm_gae_matches_a_hand_computation():
    gamma, lam = 0.9, 0.5
    space = spaces.Dict({"obs": spaces.Box(-1, 1, (1,)), "inbox": spaces.Box(-1, 1, (2,))})
    buffer = CommRolloutBuffer(
        3, space, spaces.Discrete(2), gamma=gamma, gae_lambda=lam, n_envs=1, comm_dim=2, n_other_agents=1
    )
    comm_rewards, comm_values, starts = [1.0, 2.0, 3.0], [0.5, 1.0, -1.0], [1.0, 0.0, 1.0]
    obs = {"obs": np.zeros((1, 1)), "inbox": np.zeros((1, 2))}
    for t in range(3):
        buffer.add(
            obs,
            np.zeros((1, 1)),
            np.zeros(1),
            np.array([starts[t]]),
            th.zeros(1),
            th.zeros(1),
            active=np.ones(1),
            comm_reward=np.array([comm_rewards[t]]),
            message=th.zeros(1, 2),
            comm_value=th.tensor([comm_values[t]]),
            comm_log_prob=th.zeros(1),
            inbox_present=np.ones((1, 1)),
        )
    buffer.compute_returns_and_advantage(th.zeros(1), np.array([False]), last_comm_values=th.tensor([2.0]))
    # Episode boundary before step 2: step 1 does not bootstrap from step 2.
    delta2 = 3.0 + gamma * 2.0 - (-1.0)  # 4.8
    delta1 = 2.0 - 1.0  # 1.0, terminal
    delta0 = 1.0 + gamma * 1.0 - 0.5  # 1.4
    expected_adv = [delta0 + gamma * lam * delta1, delta1, delta2]
    np.testing.assert_allclose(buffer.comm_advantages[:, 0], expected_adv, rtol=1e-6)
    np.testing.assert_allclose(buffer.comm_returns[:, 0], np.add(expected_adv, comm_values), rtol=1e-6)
    np.testing.assert_array_equal(buffer.advantages, 0.0)


def test_influence_callback_changes_only_comm_fields():
    team = _grid_team(influence_coef=0.7)
    collect_rollout(team)
    agent = team.agents["alpha"]
    buffer = agent.rollout_buffer
    untouched = {name: getattr(buffer, name).copy() for name in ("rewards", "values", "returns", "advantages", "log_probs")}
    env_part = buffer.comm_rewards.copy()
    callback = InfluenceRewardCallback()
    callback.init_callback(agent)
    callback.on_rollout_end()
    for name, before in untouched.items():
        assert np.array_equal(getattr(buffer, name), before), name
    assert buffer.influence_rewards.max() > 0.0
    np.testing.assert_allclose(buffer.comm_rewards, env_part + 0.7 * buffer.influence_rewards, rtol=1e-6)
    expected_adv, expected_ret = compute_gae(
        buffer.comm_rewards,
        buffer.comm_values,
        buffer.episode_starts,
        buffer.last_comm_values,
        buffer.last_dones,
        agent.gamma,
        agent.gae_lambda,
    )
    np.testing.assert_array_equal(buffer.comm_advantages, expected_adv)
    np.testing.assert_array_equal(buffer.comm_returns, expected_ret)


def test_influence_schedule_follows_progress():
    team = _grid_team(influence_coef=lambda progress_remaining: 2.0 * progress_remaining)
    agent = team.agents["alpha"]
    agent._current_progress_remaining = 0.25
    assert agent.current_influence_coef() == pytest.approx(0.5)


def test_absent_steps_get_no_gradient():
    team = counting_team(n_envs=2)
    collect_rollout(team)
    agent = team.agents["short"]
    buffer = agent.rollout_buffer
    assert 0 < buffer.active.mean() < 1  # "short" is absent for 3 of every 5 steps
    np.testing.assert_array_equal(buffer.advantages[buffer.active == 0], 0.0)
    np.testing.assert_array_equal(buffer.comm_advantages[buffer.active == 0], 0.0)

    def gradients(data) -> list[th.Tensor]:
        agent.policy.optimizer.zero_grad()
        agent.compute_loss(data)[0].backward()
        return [p.grad.clone() for p in agent.policy.policy_parameters() if p.grad is not None]

    data = next(buffer.get())
    reference = gradients(data)
    absent = data.active == 0
    garbled = data._replace(
        advantages=th.where(absent, th.full_like(data.advantages, 1e3), data.advantages),
        returns=th.where(absent, th.full_like(data.returns, -1e3), data.returns),
        comm_advantages=th.where(absent, th.full_like(data.comm_advantages, 1e3), data.comm_advantages),
        comm_returns=th.where(absent, th.full_like(data.comm_returns, 1e3), data.comm_returns),
    )
    for expected, got in zip(reference, gradients(garbled), strict=True):
        th.testing.assert_close(got, expected)
    only_absent = data._replace(active=th.zeros_like(data.active))
    loss, _ = agent.compute_loss(only_absent)
    assert loss.item() == 0.0
