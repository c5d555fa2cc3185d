"""evaluate_team's message modes (live, zero, shuffle) and channel_values."""

from typing import Any

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo import ParallelEnv
from toy_envs import ReferentialGame

from sb3_fdmarl import FDMARL
from sb3_fdmarl.evaluation import MessageBank, channel_values, evaluate_team

AGENTS = ("a", "b", "short")


class SeedEchoEnv(ParallelEnv):
    """Three agents observe ``[reset seed, step]``; ``short`` terminates after 2 steps, the others run 5 steps."""

    metadata = {"name": "seed_echo_v0"}

    def __init__(self):
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self._observation_space = spaces.Box(-1e6, 1e6, (2,), dtype=np.float32)
        self._action_space = spaces.Discrete(2)
        self.seed, self.steps = -1, 0

    def observation_space(self, agent: str) -> spaces.Space:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_space

    def _observations(self) -> dict[str, np.ndarray]:
        return {agent: np.array([self.seed, self.steps], dtype=np.float32) for agent in self.agents}

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.seed, self.steps = seed if seed is not None else -1, 0
        self.agents = list(AGENTS)
        return self._observations(), {agent: {} for agent in self.agents}

    def step(self, actions: dict[str, Any]):
        self.steps += 1
        terminations = {agent: agent == "short" and self.steps >= 2 for agent in self.agents}
        truncations = {agent: self.steps >= 5 for agent in self.agents}
        done = self.steps >= 5
        infos = {agent: {"success": float(done)} if done else {} for agent in self.agents}
        rewards = dict.fromkeys(self.agents, 1.0)
        self.agents = [agent for agent in self.agents if not (terminations[agent] or truncations[agent])]
        return self._observations(), rewards, terminations, truncations, infos


class EchoTeam:
    """
    A scripted team: agent ``k`` sends ``[k + 1, seed, step]`` (so a message names its sender, episode and step),
    acts 1 when its inbox holds anything non-zero, and records every inbox it is given.
    """

    possible_agents = list(AGENTS)
    comm_dim = 3

    def __init__(self) -> None:
        self.inboxes: list[tuple[int, int, dict[str, np.ndarray]]] = []  # (seed, step, inbox)

    def predict(self, observations, inbox=None, deterministic=False, episode_start=False):
        if observations:
            seed, step = (int(value) for value in next(iter(observations.values())))
            self.inboxes.append((seed, step, {sender: np.array(message) for sender, message in (inbox or {}).items()}))
        heard = any(np.any(message != 0) for message in (inbox or {}).values())
        actions = dict.fromkeys(observations, int(heard))
        messages = {
            agent: np.array([AGENTS.index(agent) + 1, *observation], dtype=np.float32)
            for agent, observation in observations.items()
        }
        return actions, messages


def test_live_delivers_the_previous_step_messages():
    team = EchoTeam()
    result = evaluate_team(team, SeedEchoEnv, n_episodes=2, seed=10)
    assert result["messages"] == "live" and result["metrics"]["success"]["mean"] == 1.0
    for seed, step, inbox in team.inboxes:
        expected_senders = set(AGENTS) if step in (1, 2) else ({"a", "b"} if step > 2 else set())
        assert set(inbox) == expected_senders  # "short" terminated at step 2: its slot stays empty afterwards
        for sender, message in inbox.items():
            np.testing.assert_array_equal(message, [AGENTS.index(sender) + 1, seed, step - 1])


def test_live_is_the_default_behaviour():
    team = FDMARL("MlpCommPolicy", ReferentialGame, comm_dim=2, seed=0, policy_kwargs=dict(net_arch=[8]))
    default = evaluate_team(team, ReferentialGame, n_episodes=5, seed=3)
    live = evaluate_team(team, ReferentialGame, n_episodes=5, seed=3, messages="live")
    assert default["episodes"] == live["episodes"]


def test_zero_really_zeroes_what_the_policies_receive():
    team = FDMARL("MlpCommPolicy", ReferentialGame, comm_dim=2, seed=0, policy_kwargs=dict(net_arch=[8]))
    seen: list[np.ndarray] = []
    policy = team.agents["listener"].policy
    original = policy.predict_with_message

    def recording(inputs, *args, **kwargs):
        seen.append(np.array(inputs["inbox"]))
        return original(inputs, *args, **kwargs)

    policy.predict_with_message = recording  # type: ignore[method-assign]
    evaluate_team(team, ReferentialGame, n_episodes=3, seed=0, messages="live")
    assert any(np.any(inbox != 0) for inbox in seen), "the speaker's live messages reach the listener"
    seen.clear()
    evaluate_team(team, ReferentialGame, n_episodes=3, seed=0, messages="zero")
    assert len(seen) == 6 and all(np.all(inbox == 0) for inbox in seen)

    echo = EchoTeam()
    evaluate_team(echo, SeedEchoEnv, n_episodes=2, seed=0, messages="zero")
    assert all(np.all(message == 0) for _, _, inbox in echo.inboxes for message in inbox.values())


def test_shuffle_keeps_presence_and_uses_the_same_sender_from_other_episodes():
    team = EchoTeam()
    n_episodes = 4
    result = evaluate_team(team, SeedEchoEnv, n_episodes=n_episodes, seed=100, messages="shuffle", shuffle_seed=0)
    assert result["messages"] == "shuffle" and result["n_unshuffled"] == 0
    assert len(team.inboxes) == 2 * n_episodes * 5  # the live first pass, then the shuffled episodes
    shuffled = team.inboxes[n_episodes * 5 :]
    live = team.inboxes[: n_episodes * 5]
    sent_steps = {AGENTS.index(s) + 1: {0, 1} if s == "short" else set(range(5)) for s in AGENTS}
    drawn_seeds = set()
    for (seed, _, inbox), (_, _, live_inbox) in zip(shuffled, live, strict=True):
        assert set(inbox) == set(live_inbox), "exactly the present senders' slots are filled"
        for sender, (sender_code, episode_seed, sent_step) in inbox.items():
            assert sender_code == AGENTS.index(sender) + 1, "only the same sender's messages"
            assert episode_seed != seed and 100 <= episode_seed < 100 + n_episodes, "from another evaluation episode"
            assert sent_step in sent_steps[sender_code]
            drawn_seeds.add(episode_seed)
    assert len(drawn_seeds) == n_episodes
    again = EchoTeam()
    evaluate_team(again, SeedEchoEnv, n_episodes=n_episodes, seed=100, messages="shuffle", shuffle_seed=0)
    assert all(
        first[:2] == second[:2] and all(np.array_equal(first[2][k], second[2][k]) for k in first[2])
        for first, second in zip(team.inboxes, again.inboxes, strict=True)
    ), "seeded shuffles are reproducible"


def test_message_bank_draws_only_from_other_episodes():
    bank = MessageBank(3)
    for episode in (2, 0, 1, 0):
        bank.add(episode, {"x": np.array([episode], dtype=np.float32)})
    bank.add(1, {"lonely": np.zeros(1)})
    rng = np.random.default_rng(0)
    for episode in range(3):
        draws = {float(bank.draw("x", episode, rng)[0]) for _ in range(200)}
        assert draws == set(map(float, range(3))) - {episode}
    assert bank.draw("lonely", 1, rng) is None and bank.draw("nobody", 0, rng) is None
    assert float(bank.draw("lonely", 0, rng)[0]) == 0.0


class ReferentialTeam:
    """Scripted referential game: the speaker sends +1 / -1 for its bit, the listener answers 1 for a positive message."""

    possible_agents = ["speaker", "listener"]
    comm_dim = 1

    def predict(self, observations, inbox=None, deterministic=False, episode_start=False):
        heard = (inbox or {}).get("speaker", np.zeros(1))
        actions = {"speaker": 0, "listener": int(heard[0] > 0)}
        bit = int(np.argmax(observations["speaker"]))
        return actions, {"speaker": np.array([2.0 * bit - 1.0], dtype=np.float32), "listener": np.zeros(1, dtype=np.float32)}


def test_channel_values():
    values = channel_values(ReferentialTeam(), ReferentialGame, n_episodes=400, seed=0)
    bits = [ReferentialGame().reset(seed=seed)[0]["speaker"][1] for seed in range(400)]
    assert values["metric"] == "success" and values["live"] == 1.0
    assert values["zero"] == pytest.approx(1.0 - np.mean(bits)), "a zero message reads as bit 0"
    assert 0.4 < values["shuffle"] < 0.6, "another episode's bit is right half the time"
    assert values["channel_value"] == pytest.approx(1.0 - values["zero"])
    assert values["content_value"] == pytest.approx(1.0 - values["shuffle"])
    assert {mode: evaluation["messages"] for mode, evaluation in values["evaluations"].items()} == {
        "live": "live",
        "zero": "zero",
        "shuffle": "shuffle",
    }
    shuffled = evaluate_team(ReferentialTeam(), ReferentialGame, n_episodes=400, seed=0, messages="shuffle")
    assert shuffled["metrics"]["success"]["mean"] == values["shuffle"], "channel_values' shuffle is evaluate_team's"

    echo = channel_values(EchoTeam(), SeedEchoEnv, n_episodes=3, metric="episode_return", seed=0)
    assert echo["live"] == echo["zero"] == echo["shuffle"] == 12.0  # one reward per present agent and step
    assert echo["channel_value"] == echo["content_value"] == 0.0

    team = FDMARL("MlpCommPolicy", ReferentialGame, comm_dim=0, seed=0, policy_kwargs=dict(net_arch=[8]))
    silent = channel_values(team, ReferentialGame, n_episodes=4)
    assert silent["live"] == silent["zero"] == silent["shuffle"] and silent["content_value"] == 0.0
    with pytest.raises(ValueError, match="metric='nope'.*available: 'episode_return', 'success'"):
        channel_values(team, ReferentialGame, n_episodes=2, metric="nope")


def test_bad_arguments():
    for n_episodes in (0, 2.5, 2.0, "3", True):
        with pytest.raises(ValueError, match=f"n_episodes must be an integer >= 1, got {n_episodes!r}"):
            evaluate_team(EchoTeam(), SeedEchoEnv, n_episodes=n_episodes)
    assert evaluate_team(EchoTeam(), SeedEchoEnv, n_episodes=np.int64(2), seed=3)["n_episodes"] == 2
    with pytest.raises(ValueError, match="seed must be None or an integer >= 0, got -1"):
        evaluate_team(EchoTeam(), SeedEchoEnv, n_episodes=2, seed=-1)
    with pytest.raises(ValueError, match="shuffle_seed must be None or an integer >= 0, got -2"):
        channel_values(EchoTeam(), SeedEchoEnv, n_episodes=2, shuffle_seed=-2)
    with pytest.raises(ValueError, match="env_fn must be a callable that builds one env"):
        evaluate_team(EchoTeam(), SeedEchoEnv(), n_episodes=2)
    with pytest.raises(ValueError, match="messages='zeros' is not a message mode; allowed: 'live', 'zero', 'shuffle'"):
        evaluate_team(EchoTeam(), SeedEchoEnv, n_episodes=2, messages="zeros")
    with pytest.raises(ValueError, match="n_episodes must be >= 2"):
        evaluate_team(EchoTeam(), SeedEchoEnv, n_episodes=1, messages="shuffle")
