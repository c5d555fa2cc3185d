"""Evaluation on several env copies side by side: FDMARL.predict_batch and evaluate_team / channel_values(n_envs=...)."""

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo import ParallelEnv
from test_evaluation import AGENTS, EchoTeam, SeedEchoEnv
from toy_envs import ReferentialGame, RelayEnv

from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs import traffic_junction_v0
from sb3_fdmarl.evaluation import channel_values, evaluate_team
from sb3_fdmarl.team.inference import TeamPredictor


class BatchEchoTeam(EchoTeam):
    """:class:`EchoTeam` (stateless) with ``predict_batch``: its ``predict`` for every copy in turn."""

    def predict_batch(self, observations, inboxes, deterministic=False, action_masks=None, episode_starts=None):
        decisions = [self.predict(copy, inbox, deterministic) for copy, inbox in zip(observations, inboxes, strict=True)]
        return [actions for actions, _ in decisions], [messages for _, messages in decisions]


def tj_easy():
    return traffic_junction_v0.parallel_env(difficulty="easy")


@pytest.fixture(scope="module")
def tj_team() -> FDMARL:
    team = FDMARL("MlpCommPolicy", tj_easy, n_envs=4, comm_dim=4, seed=0, agent_kwargs=dict(n_steps=8))
    team.learn(4 * 8 * 20)
    return team


def _episodes(result):
    return [
        (episode["return"], episode["length"], episode["agent_returns"], episode["metrics"]) for episode in result["episodes"]
    ]


@pytest.mark.parametrize("n_envs", [2, 7, 50])
def test_deterministic_evaluation_on_several_copies_equals_one_copy(tj_team, n_envs):
    """Cars arrive and leave (absent agents, episodes of different lengths); more copies than episodes at 50."""
    one = channel_values(tj_team, tj_easy, n_episodes=12, seed=3, metric="episode_return")
    several = channel_values(tj_team, tj_easy, n_episodes=12, seed=3, metric="episode_return", n_envs=np.int64(n_envs))
    # Returns are sums of env rewards, equal whenever the actions are: the batched forward pass differs from the
    # one-row pass by float rounding only (~1e-9 on the messages), far from flipping an argmax here.
    for mode in ("live", "zero", "shuffle"):
        assert _episodes(several["evaluations"][mode]) == _episodes(one["evaluations"][mode])
    assert several["content_value"] == one["content_value"]
    assert several["evaluations"]["shuffle"]["n_unshuffled"] == one["evaluations"]["shuffle"]["n_unshuffled"]


class AwkwardEnv(ParallelEnv):
    """
    ``c`` reports no observation, ``d`` is dead with a mask; episodes whose seed is a multiple of 3 end at reset,
    the others last ``2 + seed % 4`` steps; rewards depend on the actions.
    """

    metadata = {"name": "awkward_v0"}
    possible_agents = ["a", "b", "c", "d"]

    def __init__(self):
        self.agents: list[str] = []
        self.seed, self.steps = 0, 0

    def observation_space(self, agent):
        return spaces.Box(-100, 100, (2,), np.float32)

    def action_space(self, agent):
        return spaces.Discrete(3)

    def _observations(self):
        return {agent: np.array([self.seed, self.steps], np.float32) for agent in self.agents if agent != "c"}

    def _infos(self, agents):
        dead = {"alive": False, "action_mask": np.array([1, 0, 0], np.int8)}
        return {agent: dict(dead) if agent == "d" else {"success": float(self.steps)} for agent in agents}

    def reset(self, seed=None, options=None):
        self.seed, self.steps = seed or 0, 0
        self.agents = [] if self.seed % 3 == 0 else list(self.possible_agents)
        return self._observations(), self._infos(self.agents)

    def step(self, actions):
        assert set(actions) == set(self.agents) and actions["d"] == 0, actions
        self.steps += 1
        rewards = {agent: (0.0 if agent in "cd" else float(actions[agent])) + self.steps for agent in self.agents}
        done = self.steps >= 2 + self.seed % 4
        agents = list(self.agents)
        self.agents = [] if done else agents
        flags = dict.fromkeys(agents, done)
        return self._observations(), rewards, flags, dict.fromkeys(agents, False), self._infos(agents)


class AwkwardTeam:
    """Acts and speaks from its observation and inbox; ``predict_batch`` is ``predict`` for every copy in turn."""

    possible_agents = AwkwardEnv.possible_agents
    comm_dim = 1

    def predict(self, observations, inbox=None, deterministic=False, episode_start=False, action_masks=None):
        assert "c" not in observations and "d" not in observations
        heard = sum(float(message[0]) for message in (inbox or {}).values())
        actions = {agent: int(observation.sum() + 10 * heard) % 3 for agent, observation in observations.items()}
        return actions, {agent: np.array([0.1 * (observation[1] % 3)]) for agent, observation in observations.items()}

    def predict_batch(self, observations, inboxes, deterministic=False, action_masks=None, episode_starts=None):
        decisions = [self.predict(copy, inbox) for copy, inbox in zip(observations, inboxes, strict=True)]
        return [actions for actions, _ in decisions], [messages for _, messages in decisions]


@pytest.mark.parametrize("messages", ["live", "zero", "shuffle"])
def test_silent_dead_and_empty_episodes_on_several_copies(messages):
    one = evaluate_team(AwkwardTeam(), AwkwardEnv, n_episodes=10, seed=0, messages=messages)
    several = evaluate_team(AwkwardTeam(), AwkwardEnv, n_episodes=10, seed=0, messages=messages, n_envs=3)
    assert several == one
    lengths = [episode["length"] for episode in one["episodes"]]
    assert lengths[0] == lengths[3] == lengths[6] == 0 and len(set(lengths)) > 2


@pytest.mark.parametrize("n_envs", [3, 16])
def test_windowed_lstm_teams_keep_a_window_per_copy(n_envs):
    """Cars leave and new ones take their slots: an absent agent's window starts again, per copy."""
    team = FDMARL("LstmCommPolicy", tj_easy, n_envs=2, comm_dim=2, seed=0, agent_kwargs=dict(n_steps=8))
    team.learn(2 * 8 * 10)
    one = channel_values(team, tj_easy, n_episodes=8, seed=1, metric="episode_return")
    several = channel_values(team, tj_easy, n_episodes=8, seed=1, metric="episode_return", n_envs=n_envs)
    for mode in ("live", "zero", "shuffle"):
        assert _episodes(several["evaluations"][mode]) == _episodes(one["evaluations"][mode])


def test_predict_batch_windows_equal_one_predictor_per_copy():
    """Agents leave and return, episodes start at different steps: each copy's windows are its own."""
    team = FDMARL("LstmCommPolicy", tj_easy, n_envs=2, comm_dim=2, seed=0, policy_kwargs=dict(window=3))
    agents, space = team.possible_agents, team.envs[0].observation_space(team.possible_agents[0])
    rng = np.random.default_rng(0)
    n_copies, batched, one_per_copy = 3, TeamPredictor(team), [TeamPredictor(team) for _ in range(3)]
    inboxes: list = [None] * n_copies
    for step in range(12):
        observations = [
            {agent: rng.uniform(0, 1, space.shape).astype(np.float32) for agent in agents if rng.random() < 0.7}
            for _ in range(n_copies)
        ]
        starts = [step == 0 or rng.random() < 0.15 for _ in range(n_copies)]
        inboxes = [None if start else inbox for start, inbox in zip(starts, inboxes, strict=True)]
        actions, messages = batched.predict_batch(observations, inboxes, True, episode_starts=starts)
        for copy in range(n_copies):
            expected_actions, expected_messages = one_per_copy[copy].predict(
                observations[copy], inboxes[copy], deterministic=True, episode_start=starts[copy]
            )
            assert actions[copy] == expected_actions
            assert set(messages[copy]) == set(expected_messages)
            for agent, message in expected_messages.items():
                np.testing.assert_allclose(messages[copy][agent], message, atol=1e-5)
        inboxes = messages


def test_an_env_fn_that_returns_one_env_twice_is_an_error():
    shared = AwkwardEnv()
    with pytest.raises(ValueError, match="n_envs=3 needs env_fn to build a new env at each call"):
        evaluate_team(AwkwardTeam(), lambda: shared, n_episodes=4, n_envs=3)


def test_shuffle_on_several_copies_draws_the_same_sender_from_other_episodes():
    team = BatchEchoTeam()
    n_episodes = 4
    result = evaluate_team(team, SeedEchoEnv, n_episodes=n_episodes, seed=100, messages="shuffle", shuffle_seed=0, n_envs=3)
    assert result["n_unshuffled"] == 0 and len(team.inboxes) == 2 * n_episodes * 5
    shuffled = team.inboxes[n_episodes * 5 :]
    assert any(inbox for _, _, inbox in shuffled)
    for seed, _, inbox in shuffled:
        for sender, (sender_code, episode_seed, _) in inbox.items():
            assert sender_code == AGENTS.index(sender) + 1, "only the same sender's messages"
            assert episode_seed != seed and 100 <= episode_seed < 100 + n_episodes, "from another evaluation episode"
    one = BatchEchoTeam()
    evaluate_team(one, SeedEchoEnv, n_episodes=n_episodes, seed=100, messages="shuffle", shuffle_seed=0)

    def by_episode(inboxes):
        return sorted(((seed, step, sorted((k, v.tolist()) for k, v in inbox.items())) for seed, step, inbox in inboxes))

    assert by_episode(team.inboxes) == by_episode(one.inboxes), "each episode's draws are the same for any n_envs"


def test_predict_batch_equals_predict_env_by_env():
    team = FDMARL("MlpCommPolicy", ReferentialGame, comm_dim=2, seed=0, policy_kwargs=dict(net_arch=[8]))
    rng = np.random.default_rng(0)
    observations = [ReferentialGame().reset(seed=seed)[0] for seed in range(5)]
    observations[2] = {"listener": observations[2]["listener"]}  # the speaker is absent from copy 2
    inboxes = [None, *({"speaker": rng.uniform(-1, 1, 2).astype(np.float32)} for _ in range(4))]
    actions, messages = team.predict_batch(observations, inboxes, deterministic=True)
    for index, (copy, inbox) in enumerate(zip(observations, inboxes, strict=True)):
        expected_actions, expected_messages = team.predict(copy, inbox, deterministic=True)
        assert actions[index] == expected_actions
        assert set(messages[index]) == set(expected_messages) == set(copy)
        for agent_id, message in expected_messages.items():
            np.testing.assert_allclose(messages[index][agent_id], message, atol=1e-6)


def test_bad_batched_calls_fail_early_on_one_line():
    team = FDMARL("MlpCommPolicy", ReferentialGame, comm_dim=2, seed=0, policy_kwargs=dict(net_arch=[8]))
    observations = [ReferentialGame().reset(seed=seed)[0] for seed in range(3)]
    bad = [dict(copy) for copy in observations]
    bad[2]["listener"] = np.full_like(bad[2]["listener"], np.nan)
    with pytest.raises(ValueError, match=r"observation of 'listener' in env copy 2 holds NaN or inf"):
        team.predict_batch(bad, [None] * 3)
    with pytest.raises(ValueError, match=r"the inbox message from 'speaker' in env copy 1 has shape \(3,\)"):
        team.predict_batch(observations, [None, {"speaker": np.zeros(3)}, None])
    without_inboxes = team.predict_batch(observations, None, deterministic=True)
    assert without_inboxes[0] == team.predict_batch(observations, [None] * 3, deterministic=True)[0]
    with pytest.raises(ValueError, match=r"predict_batch\(\) observations must be a list with one dict per env copy"):
        team.predict_batch(observations[0], None)
    with pytest.raises(ValueError, match="got 3 observation dicts, 2 inboxes, 3 action-mask dicts and 3 episode starts"):
        team.predict_batch(observations, [None] * 2)
    with pytest.raises(ValueError, match=r"predict_batch\(\) observations of env copy 1 names agents \['nobody'\]"):
        team.predict_batch([observations[0], {"nobody": np.zeros(3)}], [None, None])
    windowed = FDMARL("LstmCommPolicy", RelayEnv, comm_dim=2, seed=0, policy_kwargs=dict(window=2))
    with pytest.raises(ValueError, match=r"policies see 2 steps; give episode_starts"):
        windowed.predict_batch([{}], [None])
    with pytest.raises(ValueError, match="2 observation dicts, 2 inboxes, 2 action-mask dicts and 3 episode starts"):
        windowed.predict_batch([{}, {}], None, episode_starts=[True] * 3)
    for n_envs in (0, 2.0, True):
        with pytest.raises(ValueError, match="n_envs must be an integer >= 1"):
            evaluate_team(team, ReferentialGame, n_episodes=2, n_envs=n_envs)
    with pytest.raises(ValueError, match=r"n_envs=2 needs a team with predict_batch\(\).*EchoTeam has only predict\(\)"):
        channel_values(EchoTeam(), SeedEchoEnv, n_episodes=2, n_envs=2)
