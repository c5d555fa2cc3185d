"""CommActorCriticPolicy: SB3's contracts kept, the message head added."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.utils import ConstantSchedule

from sb3_fdmarl import CommA2C, CommActorCriticPolicy, LstmCommPolicy
from sb3_fdmarl.agent_env import AgentSpaceVecEnv
from sb3_fdmarl.agent_inputs import ACTION_MASK_KEY
from sb3_fdmarl.input_window import InputWindow

INPUT_SPACE = spaces.Dict({"obs": spaces.Box(-1, 1, (4,), np.float32), "inbox": spaces.Box(-1, 1, (6,), np.float32)})
ACTION_SPACES = [spaces.Discrete(3), spaces.MultiDiscrete([2, 4]), spaces.Box(-2, 2, (2,), np.float32), spaces.MultiBinary(3)]


def _policy(action_space, **kwargs) -> CommActorCriticPolicy:
    return CommActorCriticPolicy(INPUT_SPACE, action_space, ConstantSchedule(1e-3), comm_dim=3, net_arch=[16], **kwargs)


@pytest.mark.parametrize("action_space", ACTION_SPACES, ids=lambda s: type(s).__name__)
def test_sb3_contract_and_messages(action_space):
    policy = _policy(action_space)
    observation = INPUT_SPACE.sample()
    action, state = policy.predict(observation)
    assert action_space.contains(np.asarray(action, dtype=action_space.dtype)) and state is None
    action, message = policy.predict_with_message(observation)
    assert message.shape == (3,) and np.all(np.abs(message) <= 1.0)
    batch = {key: np.stack([INPUT_SPACE[key].sample() for _ in range(5)]) for key in INPUT_SPACE.spaces}
    obs_tensor = policy.obs_to_tensor(batch)[0]
    actions, values, log_prob = policy(obs_tensor)
    assert values.shape == (5, 1) and log_prob.shape == (5,)
    values, log_prob, entropy = policy.evaluate_actions(obs_tensor, actions)
    actions, _, _, messages, comm_values, comm_log_prob = policy.forward_with_messages(obs_tensor)
    assert messages.shape == (5, 3) and comm_values.shape == (5, 1) and comm_log_prob.shape == (5,)
    evaluated = policy.evaluate_actions_and_messages(obs_tensor, actions, messages)
    th.testing.assert_close(evaluated[4], comm_log_prob)


def test_message_head_sees_the_chosen_action():
    policy = _policy(spaces.Discrete(3), ortho_init=False)
    obs_tensor = policy.obs_to_tensor({key: space.sample()[None] for key, space in INPUT_SPACE.spaces.items()})[0]
    means = [policy.message_distribution(obs_tensor, th.tensor([action])).distribution.mean for action in range(3)]
    assert not th.allclose(means[0], means[1]) and not th.allclose(means[1], means[2])


def test_policy_save_load_keeps_comm_settings(tmp_path):
    policy = _policy(spaces.Discrete(3), comm_net_arch=[7], comm_log_std_init=-0.5, moc_net_arch=[9], moc_learning_rate=3e-4)
    policy.save(tmp_path / "policy.pth")
    loaded = CommActorCriticPolicy.load(tmp_path / "policy.pth")
    for name in ("comm_dim", "comm_net_arch", "comm_log_std_init", "moc_net_arch", "moc_learning_rate", "n_other_agents"):
        assert getattr(loaded, name) == getattr(policy, name), name
    for expected, got in zip(policy.state_dict().values(), loaded.state_dict().values(), strict=True):
        assert th.equal(expected, got)


def test_lstm_policy_runs_over_a_window():
    window_space = spaces.Dict(
        {key: spaces.Box(-1, 1, (4, *space.shape), np.float32) for key, space in INPUT_SPACE.spaces.items()}
    )
    policy = LstmCommPolicy(window_space, spaces.Discrete(2), ConstantSchedule(1e-3), comm_dim=3, net_arch=[16])
    assert policy.window == 4
    batch = {key: th.as_tensor(np.stack([window_space[key].sample() for _ in range(3)])) for key in window_space.spaces}
    actions, values, _, messages, _, _ = policy.forward_with_messages(batch)
    assert actions.shape == (3,) and messages.shape == (3, 3)
    # Only the window matters, and the oldest input still changes the output.
    changed = {key: value.clone() for key, value in batch.items()}
    changed["obs"][:, 0] += 1.0
    assert not th.allclose(policy.predict_values(batch), policy.predict_values(changed))


def test_lstm_policy_masks_actions_with_the_latest_mask_only():
    window_space = spaces.Dict(
        {
            **{key: spaces.Box(-1, 1, (4, *space.shape), np.float32) for key, space in INPUT_SPACE.spaces.items()},
            ACTION_MASK_KEY: spaces.Box(0.0, 1.0, (5,), np.float32),
        }
    )
    policy = LstmCommPolicy(window_space, spaces.Discrete(5), ConstantSchedule(1e-3), comm_dim=3, net_arch=[16])
    assert ACTION_MASK_KEY not in policy.pi_features_extractor.scales  # the mask is not a feature
    rng = np.random.default_rng(0)
    n = 2048
    masks = (rng.random((n, 5)) < 0.4).astype(np.float32)
    masks[np.arange(n), rng.integers(0, 5, n)] = 1.0
    batch = {key: th.as_tensor(np.stack([window_space[key].sample() for _ in range(n)])) for key in INPUT_SPACE.spaces}
    batch[ACTION_MASK_KEY] = th.as_tensor(masks)
    with th.no_grad():
        for deterministic in (False, True):
            actions = policy.forward_with_messages(batch, deterministic=deterministic)[0].numpy().astype(int)
            assert (masks[np.arange(n), actions] > 0).all()
        features = {key: value for key, value in batch.items() if key != ACTION_MASK_KEY}
        unmasked = policy.get_distribution({**features, ACTION_MASK_KEY: th.ones(n, 5)}).distribution.probs
        masked = policy.get_distribution(batch).distribution.probs
    expected = unmasked * th.as_tensor(masks)
    th.testing.assert_close(masked, expected / expected.sum(-1, keepdim=True))


def test_input_window_passes_the_latest_action_mask_through():
    input_space = spaces.Dict(
        {"obs": spaces.Box(-1, 1, (2,), np.float32), ACTION_MASK_KEY: spaces.Box(0.0, 1.0, (3,), np.float32)}
    )
    window = InputWindow(input_space, window=3, n_envs=2)
    assert ACTION_MASK_KEY not in window.history
    for step in range(4):
        inputs = {"obs": np.full((2, 2), step, np.float32), ACTION_MASK_KEY: np.eye(3, dtype=np.float32)[[step % 3, 0]]}
        peeked = window.peek(inputs, new_life=np.array([0, 1]))
        pushed = window.push(inputs, new_life=np.zeros(2))
        for got in (peeked, pushed):
            np.testing.assert_array_equal(got[ACTION_MASK_KEY], inputs[ACTION_MASK_KEY])
        assert pushed["obs"].shape == (2, 3, 2)
    np.testing.assert_array_equal(pushed["obs"][0, :, 0], [1, 2, 3])
    np.testing.assert_array_equal(peeked["obs"][1, :, 0], [0, 0, 3])  # a new life empties the window


@pytest.mark.parametrize("share", [None, True])
def test_lstm_policy_gives_actor_and_critic_an_lstm_each_unless_shared(share: bool | None):
    window_space = spaces.Dict(
        {key: spaces.Box(-1, 1, (4, *space.shape), np.float32) for key, space in INPUT_SPACE.spaces.items()}
    )
    kwargs = {} if share is None else dict(share_features_extractor=share)
    policy = LstmCommPolicy(window_space, spaces.Discrete(2), ConstantSchedule(1e-3), comm_dim=3, net_arch=[16], **kwargs)
    assert policy.share_features_extractor is bool(share)
    assert (policy.pi_features_extractor is policy.vf_features_extractor) is bool(share)
    batch = {key: th.as_tensor(np.stack([window_space[key].sample() for _ in range(3)])) for key in window_space.spaces}
    # The value loss reaches the actor's LSTM only when the two share it.
    policy.predict_values(batch).sum().backward()
    actor_grads = [p.grad for p in policy.pi_features_extractor.parameters()]
    assert all(g is not None and g.abs().sum() > 0 for g in actor_grads) is bool(share)
    loaded = LstmCommPolicy(**policy._get_constructor_parameters())  # as SB3 rebuilds a saved policy
    assert loaded.share_features_extractor is bool(share)


@pytest.mark.parametrize(
    "space, comm_dim, message",
    [
        (spaces.Box(-1, 1, (4,)), 2, "need a Dict observation space with key 'obs'"),
        (spaces.Dict({"obs": spaces.Box(-1, 1, (4,))}), 2, "the 'inbox' key must be a Box"),
        (spaces.Dict({"obs": spaces.Box(-1, 1, (4,)), "inbox": spaces.Box(-1, 1, (5,))}), 2, "multiple of comm_dim"),
    ],
)
def test_bad_input_spaces(space, comm_dim, message):
    with pytest.raises(ValueError, match=message):
        CommActorCriticPolicy(space, spaces.Discrete(2), ConstantSchedule(1e-3), comm_dim=comm_dim)


def test_comm_a2c_rejects_bad_settings():
    env = AgentSpaceVecEnv(INPUT_SPACE, spaces.Discrete(2), 1)
    with pytest.raises(ValueError, match=r"unknown policy 'CnnPolicy'"):
        CommA2C("CnnPolicy", env, comm_dim=3)
    with pytest.raises(ValueError, match="unknown kl_estimator 'exact'"):
        CommA2C("MlpCommPolicy", env, comm_dim=3, kl_estimator="exact")
    with pytest.raises(ValueError, match="n_counterfactuals must be an integer >= 1, got 0"):
        CommA2C("MlpCommPolicy", env, comm_dim=3, n_counterfactuals=0)
    with pytest.raises(ValueError, match="moc_gradient_steps must be an integer >= 0, got -1"):
        CommA2C("MlpCommPolicy", env, comm_dim=3, moc_gradient_steps=-1)
    with pytest.raises(ValueError, match="influence_clip must be > 0"):
        CommA2C("MlpCommPolicy", env, comm_dim=3, influence_clip=0.0)
    with pytest.raises(ValueError, match="use_sde=True is not supported"):
        CommA2C("MlpCommPolicy", env, comm_dim=3, use_sde=True)
    with pytest.raises(RuntimeError, match="does not step its own env"):
        env.step(np.zeros(1))
    with pytest.raises(RuntimeError, match="train it inside a team"):
        CommA2C("MlpCommPolicy", env, comm_dim=3).learn(10)
