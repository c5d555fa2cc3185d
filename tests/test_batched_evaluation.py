"""Evaluation on several env copies side by side: FDMARL.predict_batch and evaluate_team / channel_values(n_envs=...)."""

import numpy as np
import pytest
from test_evaluation import AGENTS, EchoTeam, SeedEchoEnv
from toy_envs import CountingEnv, ReferentialGame, RelayEnv

from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs import traffic_junction_v0
from sb3_fdmarl.evaluation import channel_values, evaluate_team


class BatchEchoTeam(EchoTeam):
    """:class:`EchoTeam` (stateless) with ``predict_batch``: its ``predict`` for every copy in turn."""

    def predict_batch(self, observations, inboxes, deterministic=False, action_masks=None):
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
    several = channel_values(tj_team, tj_easy, n_episodes=12, seed=3, metric="episode_return", n_envs=n_envs)
    for mode in ("live", "zero"):
        assert _episodes(several["evaluations"][mode]) == _episodes(one["evaluations"][mode])
    shuffle = several["evaluations"]["shuffle"]
    assert shuffle["n_episodes"] == 12 and shuffle["n_unshuffled"] < sum(e["length"] for e in shuffle["episodes"]) * 5


def test_agents_that_leave_early_and_sampled_actions(tj_team):
    team = FDMARL("MlpCommPolicy", CountingEnv, comm_dim=2, seed=0, policy_kwargs=dict(net_arch=[8]))
    one = evaluate_team(team, CountingEnv, n_episodes=5, seed=0)
    several = evaluate_team(team, CountingEnv, n_episodes=5, seed=0, n_envs=3)
    assert _episodes(several) == _episodes(one)
    sampled = evaluate_team(tj_team, tj_easy, n_episodes=6, seed=0, deterministic=False, n_envs=4)
    assert sampled["n_episodes"] == 6 and sampled["episode_length"]["n"] == 6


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
    again = BatchEchoTeam()
    evaluate_team(again, SeedEchoEnv, n_episodes=n_episodes, seed=100, messages="shuffle", shuffle_seed=0, n_envs=3)
    assert all(
        first[:2] == second[:2] and all(np.array_equal(first[2][k], second[2][k]) for k in first[2])
        for first, second in zip(team.inboxes, again.inboxes, strict=True)
    ), "seeded shuffles on a given number of copies are reproducible"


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
    with pytest.raises(ValueError, match="got 3 observation dicts, 2 inboxes and 3 action-mask dicts"):
        team.predict_batch(observations, [None] * 2)
    with pytest.raises(ValueError, match=r"agents \['nobody'\] from predict_batch\(\) observations of env copy 1"):
        team.predict_batch([observations[0], {"nobody": np.zeros(3)}], [None, None])
    windowed = FDMARL("LstmCommPolicy", RelayEnv, comm_dim=2, seed=0, policy_kwargs=dict(window=2))
    with pytest.raises(ValueError, match=r"predict_batch\(\) keeps no input windows.*window > 1"):
        windowed.predict_batch([{}], [None])
    for n_envs in (0, 2.0, True):
        with pytest.raises(ValueError, match="n_envs must be an integer >= 1"):
            evaluate_team(team, ReferentialGame, n_episodes=2, n_envs=n_envs)
    with pytest.raises(ValueError, match=r"n_envs=2 needs a team with predict_batch\(\).*EchoTeam has only predict\(\)"):
        channel_values(EchoTeam(), SeedEchoEnv, n_episodes=2, n_envs=2)
