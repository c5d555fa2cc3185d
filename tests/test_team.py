"""The team trainer: running on many envs, routing, early exits, truncation, save/load and bad input."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from helpers import collect_rollout, counting_team
from mpe2 import simple_reference_v3, simple_speaker_listener_v4
from stable_baselines3.common.callbacks import BaseCallback
from toy_envs import CountingEnv, ReferentialGame, RelayEnv

from sb3_fdmarl import FDMARL, CommA2C, evaluate_team
from sb3_fdmarl.envs import grid_meet_v0
from sb3_fdmarl.envs.registry import make
from sb3_fdmarl.torch_layers import SmallCnnExtractor

TINY = dict(policy_kwargs=dict(net_arch=[16]), agent_kwargs=dict(n_steps=5))


def grid_env():
    return grid_meet_v0.parallel_env(size=8)


def speaker_listener_env():
    return simple_speaker_listener_v4.parallel_env(continuous_actions=False, max_cycles=25)


def reference_env():
    return simple_reference_v3.parallel_env(continuous_actions=False, max_cycles=25)


@pytest.mark.parametrize("policy", ["MlpCommPolicy", "LstmCommPolicy"])
@pytest.mark.parametrize("env_fn", [grid_env, speaker_listener_env, reference_env, CountingEnv], ids=lambda f: f.__name__)
def test_team_learns_and_evaluates(policy, env_fn):
    team = FDMARL(policy, env_fn, n_envs=2, comm_dim=4, seed=0, **TINY)
    team.learn(100)
    assert team.num_timesteps >= 100
    for agent in team.agents.values():
        assert agent.num_timesteps == team.num_timesteps
        assert agent._n_updates == team.num_timesteps // (team.n_envs * team.n_steps)
    result = evaluate_team(team, env_fn, n_episodes=2, seed=0)
    assert set(result["agent_returns"]) == set(team.possible_agents)
    assert np.isfinite(result["episode_return"]["mean"])


def test_heterogeneous_agents_get_their_own_spaces():
    team = FDMARL("MlpCommPolicy", speaker_listener_env, comm_dim=3, **TINY)
    speaker, listener = team.agents["speaker_0"], team.agents["listener_0"]
    assert speaker.observation_space["obs"].shape == (3,) and listener.observation_space["obs"].shape == (11,)
    assert speaker.action_space.n == 3 and listener.action_space.n == 5
    assert speaker.observation_space["inbox"].shape == (3,)


def test_independent_learners_have_no_channel():
    team = FDMARL("MlpCommPolicy", grid_env, comm_dim=0, **TINY)
    for agent in team.agents.values():
        assert set(agent.observation_space.spaces) == {"obs"}
        assert agent.policy.moc is None and not hasattr(agent.policy, "comm_net")
    team.learn(50)
    actions, messages = team.predict({"alpha": np.zeros(11, np.float32), "beta": np.zeros(11, np.float32)})
    assert set(actions) == {"alpha", "beta"} and messages == {}


def test_messages_arrive_one_step_late_and_absent_senders_are_silent():
    team = counting_team()
    team.learn(10)
    sent_log = _record_posts(team)
    collect_rollout(team)
    buffer = team.agents["long"].rollout_buffer  # inbox slots: short, box
    inbox, present = buffer.observations["inbox"][:, 0], buffer.inbox_present[:, 0]
    for t in range(10):
        episode_step = t % 5
        if episode_step == 0:  # first step of an episode: empty inbox
            np.testing.assert_array_equal(inbox[t], 0.0)
            np.testing.assert_array_equal(present[t], 0.0)
            continue
        np.testing.assert_allclose(inbox[t, 2:], sent_log[t - 1]["box"], rtol=1e-6)
        short_alive_at_previous_step = episode_step <= 2  # "short" acts at episode steps 0 and 1
        assert present[t, 0] == float(short_alive_at_previous_step)
        if short_alive_at_previous_step:
            np.testing.assert_allclose(inbox[t, :2], sent_log[t - 1]["short"], rtol=1e-6)
            assert np.abs(inbox[t, :2]).sum() > 0
        else:
            np.testing.assert_array_equal(inbox[t, :2], 0.0)


def _record_posts(team: FDMARL) -> list[dict[str, np.ndarray]]:
    """Log, per step, every agent's delivered message (zeros where it was absent)."""
    sent_log: list[dict[str, np.ndarray]] = []
    original_post_all = team.router.post_all

    def recording_post_all(senders, messages, sent):
        sent_log.append(
            {agent_id: np.where(np.asarray(sent[k])[:, None], messages[k], 0.0)[0] for k, agent_id in enumerate(senders)}
        )
        original_post_all(senders, messages, sent)

    team.router.post_all = recording_post_all
    return sent_log


def test_early_exit_truncation_bootstrap_and_episode_info():
    team = counting_team(gamma=0.9)
    team.learn(10)
    assert [episode["r"] for episode in team.agents["short"].ep_info_buffer] == [2.0, 2.0]
    assert [episode["l"] for episode in team.agents["long"].ep_info_buffer] == [5, 5]
    assert [episode["r"] for episode in team.ep_info_buffer] == [12.0, 12.0]
    sent_log = _record_posts(team)
    collect_rollout(team)
    short, long = team.agents["short"].rollout_buffer, team.agents["long"].rollout_buffer
    np.testing.assert_array_equal(short.active[:, 0], [1, 1, 0, 0, 0] * 2)
    np.testing.assert_array_equal(short.rewards[:, 0], [1, 1, 0, 0, 0] * 2)  # terminated: no bootstrap
    np.testing.assert_array_equal(short.episode_starts[:, 0], [1, 0, 1, 1, 1] * 2)
    np.testing.assert_array_equal(long.active[:, 0], 1)
    np.testing.assert_array_equal(long.episode_starts[:, 0], [1, 0, 0, 0, 0] * 2)
    np.testing.assert_array_equal(long.rewards[[0, 1, 2, 3], 0], 1.0)
    # Truncated at the 5th step: reward 1 + gamma * V(terminal obs, inbox of the messages sent at that step).
    terminal_input = {
        "obs": np.array([[5.0, 0.0]], np.float32),
        "inbox": np.concatenate([sent_log[4]["short"], sent_log[4]["box"]])[None],
    }
    policy = team.agents["long"].policy
    with th.no_grad():
        value, comm_value = policy.predict_all_values(policy.obs_to_tensor(terminal_input)[0])
    assert long.rewards[4, 0] == pytest.approx(1.0 + 0.9 * value.item(), rel=1e-5)
    assert long.comm_rewards[4, 0] == pytest.approx(1.0 + 0.9 * comm_value.item(), rel=1e-5)


def test_env_receives_actions_in_its_own_spaces():
    env = CountingEnv()
    team = FDMARL("MlpCommPolicy", lambda: env, comm_dim=2, seed=0, **TINY)
    team.learn(10)
    for actions in env.received_actions:
        for agent_id, action in actions.items():
            assert env.action_space(agent_id).contains(np.asarray(action, dtype=env.action_space(agent_id).dtype))


def test_save_load_round_trip(tmp_path):
    team = FDMARL(
        "MlpCommPolicy",
        speaker_listener_env,
        n_envs=2,
        comm_dim=3,
        seed=0,
        policy_kwargs=dict(net_arch=[16], comm_net_arch=[12], moc_net_arch=[10]),
        agent_kwargs=dict(n_steps=5),
    )
    team.learn(100)
    team.save(tmp_path / "team")
    assert sorted(p.name for p in (tmp_path / "team").iterdir()) == ["listener_0.zip", "manifest.json", "speaker_0.zip"]
    loaded = FDMARL.load(tmp_path / "team", speaker_listener_env)
    assert loaded.num_timesteps == team.num_timesteps and loaded.comm_dim == 3
    assert loaded.influence_coef == team.influence_coef == 0.1
    rng = np.random.default_rng(0)
    for _ in range(5):
        observations = {
            "speaker_0": rng.normal(size=3).astype(np.float32),
            "listener_0": rng.normal(size=11).astype(np.float32),
        }
        inbox = {"speaker_0": np.tanh(rng.normal(size=3)), "listener_0": np.tanh(rng.normal(size=3))}
        expected = team.predict(observations, inbox, deterministic=True)
        got = loaded.predict(observations, inbox, deterministic=True)
        assert expected[0] == got[0]
        for agent_id in expected[1]:
            np.testing.assert_array_equal(expected[1][agent_id], got[1][agent_id])
    policy = loaded.agents["speaker_0"].policy
    assert (policy.comm_dim, policy.comm_net_arch, policy.moc_net_arch) == (3, [12], [10])
    for agent_id in team.possible_agents:
        for p_saved, p_loaded in zip(
            team.agents[agent_id].policy.moc.parameters(), loaded.agents[agent_id].policy.moc.parameters(), strict=True
        ):
            assert th.equal(p_saved, p_loaded)
    # Each agent is an ordinary SB3 zip, loadable alone by its owner.
    alone = CommA2C.load(tmp_path / "team" / "listener_0.zip")
    assert alone.policy.comm_dim == 3
    loaded.learn(50, reset_num_timesteps=False)
    assert loaded.num_timesteps >= team.num_timesteps + 50


class WiderListenerGame(ReferentialGame):
    def __init__(self):
        super().__init__()
        self._spaces["listener"] = (spaces.Box(0.0, 1.0, (3,), dtype=np.float32), spaces.Discrete(2))


def test_load_rejects_mismatched_envs(tmp_path):
    FDMARL("MlpCommPolicy", ReferentialGame, comm_dim=2, **TINY).save(tmp_path / "team")
    with pytest.raises(ValueError, match="listener.*Observation spaces do not match"):
        FDMARL.load(tmp_path / "team", WiderListenerGame)
    with pytest.raises(ValueError, match=r"do not match the saved team's agents \['speaker', 'listener'\]"):
        FDMARL.load(tmp_path / "team", grid_env)
    with pytest.raises(ValueError, match="not an FD-MARL team folder"):
        FDMARL.load(tmp_path, grid_env)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(policy="MlpPolicy"), r"unknown policy 'MlpPolicy'; allowed: \['LstmCommPolicy', 'MlpCommPolicy'\]"),
        (dict(comm_dim=-1), "comm_dim must be an integer >= 0"),
        (dict(comm_dim=2.5), "comm_dim must be an integer >= 0"),
        (dict(n_envs=0), "n_envs must be an integer >= 1, got 0"),
        (dict(n_envs=2.5), "n_envs must be an integer >= 1, got 2.5"),
        (dict(env_fn=grid_env()), "env_fn must be a callable that builds one env"),
        (dict(seed=-1), "seed must be None or an integer >= 0, got -1"),
        (dict(seed=True), "seed must be None or an integer >= 0, got True"),
        (dict(seed=2**32 - 1), r"seed=4294967295 is too large: 2 seeds are derived from it"),
        (dict(policy_kwargs=dict(net_arch=[-2])), r"net_arch must be a list of layer widths, integers >= 1.*got \[-2\]"),
        (dict(policy_kwargs=dict(net_arch=dict(pi=[8], vf=[0]))), r"net_arch\['vf'\] must be a list of layer widths"),
        (dict(policy_kwargs=dict(moc_net_arch=[8, "a"])), "moc_net_arch must be a list of layer widths"),
        (dict(agent_kwargs=dict(n_steps=0)), "n_steps must be an integer >= 1, got 0"),
        (
            dict(agent_kwargs=dict(n_steps=4, seed=3, comm_dim=4)),
            r"agent_kwargs \['comm_dim', 'seed'\] are FDMARL's own arguments.*FDMARL\(policy, env_fn, comm_dim=...\)",
        ),
    ],
)
def test_bad_arguments_are_rejected_early(kwargs, message):
    arguments = dict(policy="MlpCommPolicy", env_fn=grid_env, comm_dim=2)
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=message):
        FDMARL(**arguments)


def test_largest_seed_and_unusual_layers_are_accepted():
    assert FDMARL("MlpCommPolicy", grid_env, comm_dim=2, seed=2**32 - 2).seed == 2**32 - 2  # two agents, one copy
    team = FDMARL("MlpCommPolicy", grid_env, comm_dim=2, policy_kwargs=dict(net_arch=dict(pi=[8], vf=[4, 4])))
    assert team.agents["alpha"].policy.mlp_extractor.latent_dim_vf == 4


def test_bad_learn_and_predict_arguments_are_named():
    team = FDMARL("MlpCommPolicy", grid_env, comm_dim=2, **TINY)
    with pytest.raises(ValueError, match="log_interval must be None or an integer >= 1, got 0"):
        team.learn(16, log_interval=0)
    observation = grid_env().reset(seed=0)[0]["alpha"]
    with pytest.raises(ValueError, match=r"predict\(\) observations must be a dict \{agent_id: array\}, got ndarray"):
        team.predict(observation)
    with pytest.raises(ValueError, match=r"predict\(\) inbox must be a dict \{agent_id: array\}, got list"):
        team.predict({"alpha": observation}, inbox=[observation])
    with pytest.raises(ValueError, match=r"predict\(\) inbox names agents \['gamma'\], which are not in possible_agents"):
        team.predict({"alpha": observation}, inbox={"gamma": np.zeros(2)})


def test_an_inbox_outside_the_message_range_is_named():
    team = FDMARL("MlpCommPolicy", grid_env, comm_dim=2, **TINY)
    observation = grid_env().reset(seed=0)[0]["alpha"]
    with pytest.raises(
        ValueError, match=r"predict\(\): the inbox message from 'beta' has values outside \[-1, 1\] at indices \[1\]"
    ):
        team.predict({"alpha": observation}, inbox={"beta": np.array([0.5, 3.0])})
    inboxes = [{"beta": np.zeros(2)}, {"beta": np.array([-2.0, 0.0])}]
    with pytest.raises(ValueError, match=r"predict_batch\(\): the inbox message from 'beta' in env copy 1 has values outside"):
        team.predict_batch([{"alpha": observation}] * 2, inboxes)
    actions, _ = team.predict({"alpha": observation}, inbox={"beta": np.array([-1.0, 1.0])})  # the bounds are allowed
    assert set(actions) == {"alpha"}


def test_agents_renamed_mid_episode_are_rejected():
    team = FDMARL("MlpCommPolicy", lambda: CountingEnv(max_steps=5, rename_at=3), comm_dim=2, **TINY)
    with pytest.raises(ValueError, match=r"\['intruder'\].*not in possible_agents"):
        team.learn(20)


def test_non_finite_messages_are_rejected():
    team = FDMARL("MlpCommPolicy", grid_env, comm_dim=2, engine="loop", **TINY)
    policy = team.agents["alpha"].policy
    honest_forward = policy.forward_with_messages

    def nan_speaking_forward(*args, **kwargs):
        actions, values, log_probs, messages, comm_values, comm_log_probs = honest_forward(*args, **kwargs)
        return actions, values, log_probs, th.full_like(messages, float("nan")), comm_values, comm_log_probs

    policy.forward_with_messages = nan_speaking_forward
    with pytest.raises(ValueError, match=r"agent 'alpha' sent a non-finite message \(NaN or inf\) in env copies \[0\]"):
        team.learn(10)
    with pytest.raises(ValueError, match=r"the inbox message from 'beta' holds NaN or inf at indices \[0\]"):
        team.predict({"alpha": np.zeros(11, np.float32)}, inbox={"beta": np.array([np.nan, 0.0])})


@pytest.mark.parametrize(
    "engine, error",
    [("loop", "the policy of agent 'beta' failed on its input"), ("stacked", "agent 'beta' sent a non-finite message")],
)
def test_a_broken_message_head_is_named(engine, error):
    team = FDMARL("MlpCommPolicy", grid_env, comm_dim=2, engine=engine, **TINY)
    with th.no_grad():
        team.agents["beta"].policy.comm_net.bias.fill_(float("nan"))
    with pytest.raises(ValueError, match=error):
        team.learn(10)


def test_a_channel_needs_partners():
    class Solo(ReferentialGame):
        def __init__(self):
            super().__init__()
            self.possible_agents = ["speaker"]

    with pytest.raises(ValueError, match="needs at least 2 agents"):
        FDMARL("MlpCommPolicy", Solo, comm_dim=2)


def cleanup_duo_env():
    return make("cleanup", n_agents=2, max_cycles=10)


def cleanup_duo_team() -> FDMARL:
    return FDMARL(
        "MlpCommPolicy",
        cleanup_duo_env,
        comm_dim=2,
        seed=0,
        policy_kwargs=dict(features_extractor_class=SmallCnnExtractor, net_arch=[]),
        agent_kwargs=dict(n_steps=4),
    )


def test_image_observations_reach_the_agents_channels_first():
    env_fn = cleanup_duo_env
    team = cleanup_duo_team()
    agent_id = team.possible_agents[0]
    assert team.agents[agent_id].observation_space["obs"].shape == (3, 15, 15)
    team.learn(4)
    env = env_fn()
    observations, _ = env.reset(seed=0)  # the team's first env copy was reset with the same seed
    first_input = team.agents[agent_id].rollout_buffer.observations["obs"][0]
    np.testing.assert_array_equal(first_input, np.transpose(observations[agent_id], (2, 0, 1)))


def test_a_slot_revived_in_the_same_step_starts_a_new_life():
    team = FDMARL(
        "MlpCommPolicy",
        RelayEnv,
        comm_dim=2,
        seed=0,
        policy_kwargs=dict(net_arch=[8]),
        agent_kwargs=dict(n_steps=6, gamma=0.9),
    )
    team.learn(6)
    assert [episode["l"] for episode in team.agents["runner"].ep_info_buffer] == [2, 2, 2]
    assert [episode["l"] for episode in team.agents["watcher"].ep_info_buffer] == [6]
    collect_rollout(team)
    runner = team.agents["runner"].rollout_buffer
    np.testing.assert_array_equal(runner.episode_starts[:, 0], [1, 0, 1, 0, 1, 0])
    np.testing.assert_array_equal(runner.active[:, 0], 1)
    np.testing.assert_array_equal(runner.rewards[[0, 1, 2, 3, 4], 0], 1.0)  # lives that end by a new life: no bootstrap
    assert runner.rewards[5, 0] != 1.0  # the last life is truncated with the episode: bootstrapped


def test_lstm_policy_windows_restart_with_each_life():
    team = FDMARL(
        "LstmCommPolicy", RelayEnv, comm_dim=2, seed=0, policy_kwargs=dict(net_arch=[8]), agent_kwargs=dict(n_steps=6)
    )
    team.learn(6)
    collect_rollout(team)
    windows = team.agents["runner"].rollout_buffer.observations["obs"][:, 0, :, 0]  # (steps, window)
    # obs is step % 2; each life has 2 steps, so a window never holds more than the current life's 2 inputs.
    np.testing.assert_array_equal(windows[1], [0, 0, 0, 1])
    np.testing.assert_array_equal(windows[2], [0, 0, 0, 0])
    np.testing.assert_array_equal(windows[3], [0, 0, 0, 1])
    with pytest.raises(ValueError, match="LstmCommPolicy needs a window of at least 2 inputs, got window=1"):
        FDMARL("LstmCommPolicy", RelayEnv, comm_dim=2, policy_kwargs=dict(window=1))


def test_normalized_advantages_with_a_single_active_step_stay_finite():
    team = FDMARL(
        "MlpCommPolicy",
        lambda: CountingEnv(max_steps=5, short_life=1),
        comm_dim=2,
        seed=0,
        policy_kwargs=dict(net_arch=[8]),
        agent_kwargs=dict(n_steps=3, normalize_advantage=True),
    )
    team.learn(6)
    for agent in team.agents.values():
        assert all(th.isfinite(p).all() for p in agent.policy.parameters())


class StopAfter(BaseCallback):
    def __init__(self, n_calls: int):
        super().__init__()
        self.stop_at = n_calls

    def _on_step(self) -> bool:
        return self.n_calls < self.stop_at


def test_stopping_early_leaves_a_consistent_team():
    env = CountingEnv(max_steps=5, short_life=2)
    team = FDMARL(
        "MlpCommPolicy", lambda: env, comm_dim=2, seed=0, policy_kwargs=dict(net_arch=[8]), agent_kwargs=dict(n_steps=10)
    )
    team.learn(100, callback=StopAfter(5))  # stops right after the 5th step, which ends the episode
    assert team.num_timesteps == 5
    assert all(agent.num_timesteps == 5 for agent in team.agents.values())
    team.learn(10, reset_num_timesteps=False)
    assert all(actions for actions in env.received_actions)  # a finished env was never stepped with no actions
    assert [episode["l"] for episode in team.ep_info_buffer] == [5, 5, 5]


def test_evaluate_team_reports_episode_metrics_from_final_infos():
    env_fn = cleanup_duo_env
    team = cleanup_duo_team()
    result = evaluate_team(team, env_fn, n_episodes=3, deterministic=False, seed=0)
    assert result["metrics"]["collective_return"]["n"] == 3
    np.testing.assert_allclose(
        [episode["metrics"]["collective_return"] for episode in result["episodes"]],
        [episode["return"] for episode in result["episodes"]],
    )
    assert [episode["length"] for episode in result["episodes"]] == [10, 10, 10]
    grid = evaluate_team(FDMARL("MlpCommPolicy", grid_env, comm_dim=2, **TINY), grid_env, n_episodes=4, seed=0)
    assert grid["metrics"]["success"]["n"] == 4
    successes = [episode["metrics"]["success"] for episode in grid["episodes"]]
    assert grid["metrics"].get("trajectory_difference", {"n": 0})["n"] == sum(successes)


class ThreadCount(BaseCallback):
    """Records torch's thread count at every step of training."""

    def __init__(self):
        super().__init__()
        self.seen: set[int] = set()

    def _on_step(self) -> bool:
        self.seen.add(th.get_num_threads())
        return True


@pytest.mark.parametrize(("n_threads", "expected"), [(1, 1), (None, 2)])
def test_learn_runs_on_the_teams_torch_threads_and_restores_them(n_threads, expected):
    before = th.get_num_threads()
    th.set_num_threads(2)
    try:
        team = FDMARL("MlpCommPolicy", lambda: make("grid_meet_v1-8x8"), n_envs=2, seed=0, n_threads=n_threads)
        counter = ThreadCount()
        team.learn(64, callback=counter)
        assert counter.seen == {expected} and th.get_num_threads() == 2
    finally:
        th.set_num_threads(before)


def test_bad_thread_counts_and_budgets_are_rejected():
    with pytest.raises(ValueError, match="n_threads must be None or an integer >= 1, got 0"):
        FDMARL("MlpCommPolicy", lambda: make("grid_meet_v1-8x8"), n_threads=0)
    team = FDMARL("MlpCommPolicy", lambda: make("grid_meet_v1-8x8"), seed=0)
    with pytest.raises(ValueError, match="total_timesteps must be an integer >= 0, got -5"):
        team.learn(-5)
