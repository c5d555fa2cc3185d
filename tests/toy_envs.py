"""Small PettingZoo parallel envs built for the tests."""

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class ReferentialGame(ParallelEnv):
    """
    One-step referential game: the speaker sees a private bit, the listener sees nothing and must output
    the bit. Both get +1 when the listener is right. Only a message can carry the bit.
    """

    metadata = {"name": "referential_v0"}

    def __init__(self):
        self.possible_agents = ["speaker", "listener"]
        self.agents: list[str] = []
        self._spaces = {
            "speaker": (spaces.Box(0.0, 1.0, (2,), dtype=np.float32), spaces.Discrete(2)),
            "listener": (spaces.Box(0.0, 1.0, (1,), dtype=np.float32), spaces.Discrete(2)),
        }
        self._rng = np.random.default_rng()
        self.bit = 0
        self.phase = 0

    def observation_space(self, agent: str) -> spaces.Space:
        return self._spaces[agent][0]

    def action_space(self, agent: str) -> spaces.Space:
        return self._spaces[agent][1]

    def _obs(self) -> dict[str, np.ndarray]:
        return {"speaker": np.eye(2, dtype=np.float32)[self.bit], "listener": np.zeros(1, dtype=np.float32)}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self.bit = int(self._rng.integers(2))
        self.phase = 0
        return self._obs(), {agent: {} for agent in self.agents}

    def step(self, actions: dict[str, Any]):
        # Phase 0: the speaker talks (its message reaches the listener next step); phase 1: the listener answers.
        self.phase += 1
        if self.phase == 1:
            rewards = dict.fromkeys(self.agents, 0.0)
            done = False
            infos: dict[str, dict] = {agent: {} for agent in self.agents}
        else:
            correct = float(int(actions["listener"]) == self.bit)
            rewards = dict.fromkeys(self.agents, correct)
            done = True
            infos = {agent: {"success": correct} for agent in self.agents}
        observations = self._obs()
        terminations = dict.fromkeys(self.agents, done)
        truncations = dict.fromkeys(self.agents, False)
        if done:
            self.agents = []
        return observations, rewards, terminations, truncations, infos


class CountingEnv(ParallelEnv):
    """
    Deterministic env for plumbing tests. Agent ``i`` observes ``[step, i]``; agent ``short`` terminates after
    ``short_life`` steps while the others are truncated at ``max_steps``. Rewards are ``1`` per step.
    Action spaces differ per agent (Discrete, MultiDiscrete, Box).
    """

    metadata = {"name": "counting_v0"}

    def __init__(self, max_steps: int = 5, short_life: int = 2, rename_at: int | None = None):
        self.possible_agents = ["long", "short", "box"]
        self.max_steps = max_steps
        self.short_life = short_life
        self.rename_at = rename_at
        self.agents: list[str] = []
        self._obs_space = spaces.Box(-100.0, 100.0, (2,), dtype=np.float32)
        self._action_spaces = {
            "long": spaces.Discrete(3),
            "short": spaces.MultiDiscrete([2, 3]),
            "box": spaces.Box(-1.0, 1.0, (2,), dtype=np.float32),
        }
        self.steps = 0
        self.received_actions: list[dict[str, Any]] = []

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_spaces[agent]

    def _obs(self) -> dict[str, np.ndarray]:
        return {agent: np.array([self.steps, self.possible_agents.index(agent)], dtype=np.float32) for agent in self.agents}

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.agents = list(self.possible_agents)
        self.steps = 0
        return self._obs(), {agent: {} for agent in self.agents}

    def step(self, actions: dict[str, Any]):
        self.received_actions.append(dict(actions))
        self.steps += 1
        rewards = dict.fromkeys(self.agents, 1.0)
        terminations = {agent: agent == "short" and self.steps >= self.short_life for agent in self.agents}
        truncations = {agent: self.steps >= self.max_steps for agent in self.agents}
        observations = self._obs()
        if self.rename_at is not None and self.steps >= self.rename_at:
            observations["intruder"] = observations.pop("long")
        infos: dict[str, dict] = {agent: {} for agent in self.agents}
        self.agents = [agent for agent in self.agents if not (terminations[agent] or truncations[agent])]
        return observations, rewards, terminations, truncations, infos


class RelayEnv(ParallelEnv):
    """
    Slot ``runner`` hosts a new life every 2 steps, revived in the very step the previous one left
    (``info["new_life"]``, as Traffic Junction does); ``watcher`` lives the whole 6-step episode.
    Rewards: 1 per step to both.
    """

    metadata = {"name": "relay_v0"}

    def __init__(self):
        self.possible_agents = ["runner", "watcher"]
        self.agents: list[str] = []
        self._obs_space = spaces.Box(-10.0, 10.0, (1,), dtype=np.float32)
        self._action_space = spaces.Discrete(2)
        self.steps = 0

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_space

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.agents = list(self.possible_agents)
        self.steps = 0
        observations = {agent: np.zeros(1, dtype=np.float32) for agent in self.agents}
        return observations, {agent: {"alive": True, "new_life": True} for agent in self.agents}

    def step(self, actions: dict[str, Any]):
        self.steps += 1
        observations = {agent: np.array([self.steps % 2], dtype=np.float32) for agent in self.agents}
        rewards = dict.fromkeys(self.agents, 1.0)
        done = self.steps >= 6
        infos = {
            "runner": {"alive": True, "new_life": self.steps % 2 == 0 and not done},
            "watcher": {"alive": True, "new_life": False},
        }
        terminations = dict.fromkeys(self.agents, False)
        truncations = dict.fromkeys(self.agents, done)
        if done:
            self.agents = []
        return observations, rewards, terminations, truncations, infos


class SharedSpaceReferentialGame(ReferentialGame):
    """:class:`ReferentialGame` with one observation space for both agents (what one shared network needs):
    the speaker sees ``[bit one-hot, 0]``, the listener ``[0, 0, 1]``."""

    metadata = {"name": "referential_shared_v0"}

    def __init__(self):
        super().__init__()
        shared = (spaces.Box(0.0, 1.0, (3,), dtype=np.float32), spaces.Discrete(2))
        self._spaces = {"speaker": shared, "listener": shared}

    def _obs(self) -> dict[str, np.ndarray]:
        return {
            "speaker": np.append(np.eye(2, dtype=np.float32)[self.bit], 0.0).astype(np.float32),
            "listener": np.array([0.0, 0.0, 1.0], dtype=np.float32),
        }
