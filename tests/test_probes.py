"""The signalling probe: scripted senders whose messages carry their position (or nothing), and the episode split."""

import numpy as np
import pytest

from sb3_fdmarl.envs import grid_meet_v0, traffic_junction_v0
from sb3_fdmarl.probes import collect_messages, message_sources, private_variable_fn, signalling_probe


class ScriptedTeam:
    """Random moves; each agent sends ``encode(position)`` (its normalised position, the last 2 observation entries)."""

    possible_agents = ("alpha", "beta")
    comm_dim = 3

    def __init__(self, encode, seed: int = 0):
        self.encode = encode
        self.rng = np.random.default_rng(seed)

    def predict(self, observations, inbox=None, deterministic=False, episode_start=False):
        actions = {agent_id: int(self.rng.integers(5)) for agent_id in observations}
        return actions, {agent_id: self.encode(obs[-2:], self.rng) for agent_id, obs in observations.items()}


MIX = np.array([[1.2, -0.4], [0.3, 0.9], [-0.7, 0.5]])


def linear(position, rng):
    return np.clip(MIX @ position - 0.4, -1, 1).astype(np.float32)


def noise(position, rng):
    return rng.uniform(-1, 1, 3).astype(np.float32)


def env_fn():
    return grid_meet_v0.parallel_env(size=8)


@pytest.fixture(scope="module")
def linear_samples():
    return collect_messages(ScriptedTeam(linear), env_fn, private_variable_fn(env_fn()), n_episodes=12, seed=0)


def test_collect_messages_records_each_sender_step(linear_samples):
    assert set(linear_samples) == {"alpha", "beta"}
    for samples in linear_samples.values():
        assert samples.messages.shape == (len(samples.targets), 3) and samples.targets.shape[1] == 2
        assert set(samples.episodes) == set(range(12)) and np.all(np.diff(samples.episodes) >= 0)
        assert ((samples.targets >= 0) & (samples.targets <= 1)).all()
        np.testing.assert_allclose(samples.messages, np.clip(samples.targets @ MIX.T - 0.4, -1, 1), atol=1e-6)


def test_linear_messages_are_recovered_and_the_null_is_not(linear_samples):
    for samples in linear_samples.values():
        result = signalling_probe(samples.messages, samples.targets, samples.episodes, n_shuffles=3, seed=1)
        assert result["r2"].shape == (2,) and result["null_r2"].shape == (3, 2)
        assert result["r2_mean"] > 0.95 and (result["r2"] > 0.9).all()
        assert result["null_mean"] <= 0.1 and (result["null_r2"] <= 0.1).all()


def test_noise_messages_carry_nothing():
    samples = collect_messages(ScriptedTeam(noise), env_fn, private_variable_fn(env_fn()), n_episodes=20, seed=0)
    for sender in samples.values():
        result = signalling_probe(sender.messages, sender.targets, sender.episodes, seed=0)
        assert abs(result["r2_mean"]) < 0.1 and (np.abs(result["r2"]) < 0.15).all()


def test_split_is_by_episode(linear_samples):
    samples = linear_samples["alpha"]
    for seed in range(3):
        result = signalling_probe(samples.messages, samples.targets, samples.episodes, test_fraction=0.25, seed=seed)
        train, test = set(result["train_episodes"]), set(result["test_episodes"])
        assert not train & test and train | test == set(range(12)) and len(test) == 3
        assert result["n_train"] == np.isin(samples.episodes, list(train)).sum()
        assert result["n_test"] == np.isin(samples.episodes, list(test)).sum()
        assert result["n_train"] + result["n_test"] == len(samples.episodes)


def test_too_few_samples_raise():
    rng = np.random.default_rng(0)
    messages, targets = rng.normal(size=(6, 2)), rng.normal(size=6)
    with pytest.raises(ValueError, match="2 episodes"):
        signalling_probe(messages, targets, np.zeros(6))
    with pytest.raises(ValueError, match="too few samples"):
        signalling_probe(messages, targets, np.array([0, 0, 0, 0, 0, 1]))
    with pytest.raises(ValueError, match="expected"):
        signalling_probe(messages, targets[:5], np.zeros(6))


def test_a_team_without_channel_sends_nothing():
    class Silent(ScriptedTeam):
        comm_dim = 0

        def predict(self, observations, inbox=None, deterministic=False, episode_start=False):
            return super().predict(observations)[0], {}

    assert collect_messages(Silent(linear), env_fn, private_variable_fn(env_fn()), n_episodes=2) == {}


def test_traffic_junction_private_variable_is_route_and_location():
    env = traffic_junction_v0.parallel_env(vision=1)
    private_fn = private_variable_fn(env)
    observations, infos = env.reset(seed=3)
    base, checked = env.unwrapped, 0
    for _ in range(15):
        cells = base._car_cells()
        for index, agent_id in enumerate(env.possible_agents):
            if infos[agent_id]["alive"]:
                row, col = divmod(int(cells[index]), base.size)
                expected = [base.route_id[index] / (base.n_routes - 1), row / (base.size - 1), col / (base.size - 1)]
                np.testing.assert_allclose(private_fn(agent_id, observations[agent_id]), expected, atol=1e-6)
                checked += 1
        observations, _, _, _, infos = env.step({agent_id: 0 for agent_id in env.agents})  # gas
    assert checked > 0
    with pytest.raises(ValueError, match="no private variable"):
        private_variable_fn(type("Other", (), {"unwrapped": object()})())


class EchoTeam(ScriptedTeam):
    """``beta`` sends ``encode(position)``; ``alpha`` resends what it heard from ``beta`` (zeros on the first step)."""

    def predict(self, observations, inbox=None, deterministic=False, episode_start=False):
        actions, messages = super().predict(observations)
        if "alpha" in messages:
            messages["alpha"] = np.asarray((inbox or {}).get("beta", np.zeros(3)), np.float32)
        return actions, messages


def test_message_sources_tell_an_echo_from_a_message_about_the_sender(linear_samples):
    samples = collect_messages(EchoTeam(noise), env_fn, private_variable_fn(env_fn()), n_episodes=20, seed=0)
    for sender in samples.values():
        assert sender.observations.shape == (len(sender.messages), env_fn().observation_space("alpha").shape[0])
        assert sender.inboxes.shape == (len(sender.messages), 3)  # the other agent's message
    np.testing.assert_allclose(samples["alpha"].messages[1:20], samples["alpha"].inboxes[1:20], atol=1e-6)
    echo, noise_sender = message_sources(samples["alpha"]), message_sources(samples["beta"])
    assert echo["inbox"] > 0.95 and echo["observation"] < 0.1
    assert noise_sender["inbox"] < 0.1 and noise_sender["observation"] < 0.1
    for speaker in (message_sources(samples) for samples in linear_samples.values()):
        assert speaker["observation"] > 0.95 and speaker["both"] > 0.95
