"""Episodes of a trained team on one env copy or several stepped side by side (the players of :mod:`.evaluation`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, cast

import numpy as np
from pettingzoo import ParallelEnv

from sb3_fdmarl.argument_checks import check_env_fn

EnvFn = Callable[[], ParallelEnv]
Inbox = dict[str, np.ndarray]


class Team(Protocol):
    """What evaluation needs from a team (``FDMARL`` is one): its agent ids, message size and ``predict``."""

    @property
    def possible_agents(self) -> Sequence[str]: ...

    @property
    def comm_dim(self) -> int: ...

    def predict(
        self,
        observations: dict[str, np.ndarray],
        inbox: dict[str, np.ndarray] | None = None,
        deterministic: bool = False,
        episode_start: bool = False,
        action_masks: dict[str, np.ndarray] | None = None,
    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]: ...


class BatchTeam(Team, Protocol):
    """A :class:`Team` that also decides for several envs in one call (``FDMARL.predict_batch``), for ``n_envs > 1``."""

    def predict_batch(
        self,
        observations: Sequence[dict[str, np.ndarray]],
        inboxes: Sequence[dict[str, np.ndarray] | None] | None = None,
        deterministic: bool = False,
        action_masks: Sequence[dict[str, np.ndarray] | None] | None = None,
        episode_starts: Sequence[bool] | None = None,
    ) -> tuple[list[dict[str, Any]], list[dict[str, np.ndarray]]]: ...


@dataclass
class RunningEpisode:
    """An episode in progress on one env copy."""

    episode: int
    observations: dict[str, Any]
    infos: dict[str, dict]
    returns: dict[str, float]
    inbox: Inbox | None = None
    length: int = 0
    last_infos: dict[str, dict] = field(default_factory=dict)

    def acting(self, env: ParallelEnv) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The observations and action masks of the agents that act now (present and alive)."""
        observations, infos = self.observations, self.infos
        acting = {a: observations[a] for a in env.agents if a in observations and infos.get(a, {}).get("alive", True)}
        return acting, {a: infos[a]["action_mask"] for a in acting if "action_mask" in infos.get(a, {})}


EpisodeResult = tuple[dict[str, float], int, dict[str, dict]]  # returns, length, last infos


def play_episodes(
    team: Team | BatchTeam,
    env_fn: EnvFn,
    seeds: list[int | None],
    deterministic: bool,
    deliver: Callable[[Inbox, int], Inbox],
    n_envs: int,
) -> list[EpisodeResult]:
    """
    Play episode ``i`` reset with ``seeds[i]``, on ``n_envs`` env copies stepped in lockstep: a copy that finishes
    starts the next episode. One copy asks ``team.predict`` (as a sequential loop would), several ask
    ``team.predict_batch`` once per step.

    :param team: the team (a :class:`BatchTeam` when ``n_envs > 1``)
    :param env_fn: builds one env copy, a new object at each call
    :param seeds: the episodes' reset seeds
    :param deterministic: use the modes of the action and message distributions
    :param deliver: ``deliver(sent, i)`` turns the messages sent at a step of episode ``i`` into its next inbox
    :param n_envs: env copies (at most ``len(seeds)`` are built)
    :return: per episode, in the order of ``seeds``: the agents' returns, the length and each agent's last infos
    """
    check_env_fn(env_fn)
    envs = [env_fn() for _ in range(min(n_envs, len(seeds)))]
    try:
        if len({id(env) for env in envs}) < len(envs):
            raise ValueError(f"n_envs={n_envs} needs env_fn to build a new env at each call; it returned one env twice")
        return _play(team, envs, seeds, deterministic, deliver)
    finally:
        for env in envs:
            env.close()


def _play(
    team: Team | BatchTeam,
    envs: list[ParallelEnv],
    seeds: list[int | None],
    deterministic: bool,
    deliver: Callable[[Inbox, int], Inbox],
) -> list[EpisodeResult]:
    results: list[EpisodeResult | None] = [None] * len(seeds)
    running: list[RunningEpisode | None] = [None] * len(envs)
    episodes = iter(range(len(seeds)))

    def start(copy: int) -> None:
        running[copy] = None
        for episode in episodes:
            observations, infos = envs[copy].reset(seed=seeds[episode])
            if envs[copy].agents:
                running[copy] = RunningEpisode(episode, observations, infos, dict.fromkeys(team.possible_agents, 0.0))
                return
            results[episode] = (dict.fromkeys(team.possible_agents, 0.0), 0, {})

    for copy in range(len(envs)):
        start(copy)
    while any(state is not None for state in running):
        decisions = _decide(team, envs, running, deterministic)
        for copy, state in enumerate(running):
            if state is None:
                continue
            actions, messages = decisions[copy]
            env = envs[copy]
            for agent_id in env.agents:
                if agent_id not in actions:  # present in the env but not alive: its action is ignored
                    mask = state.infos.get(agent_id, {}).get("action_mask")
                    actions[agent_id] = env.action_space(agent_id).sample(mask=mask)
            state.observations, rewards, _, _, state.infos = env.step(actions)
            state.inbox = deliver(messages, state.episode)
            for agent_id, reward in rewards.items():
                state.returns[agent_id] += float(reward)
            state.last_infos.update({agent_id: info for agent_id, info in state.infos.items() if info})
            state.length += 1
            if not env.agents:
                results[state.episode] = (state.returns, state.length, state.last_infos)
                start(copy)
    assert all(result is not None for result in results)
    return results  # type: ignore[return-value]


def _decide(
    team: Team | BatchTeam, envs: list[ParallelEnv], running: list[RunningEpisode | None], deterministic: bool
) -> list[tuple[dict[str, Any], Inbox]]:
    """
    Every copy's actions and messages: one ``predict`` for a single copy, else one ``predict_batch`` over all copies
    in a fixed order (a finished copy asks nothing), so that windowed policies keep each copy's windows.
    """
    requests = [({}, {}) if state is None else state.acting(env) for env, state in zip(envs, running, strict=True)]
    if len(envs) == 1:
        state, (acting, masks) = running[0], requests[0]
        assert state is not None
        mask_argument = {"action_masks": masks} if masks else {}  # teams written before masks keep working
        return [
            team.predict(acting, state.inbox, deterministic=deterministic, episode_start=state.length == 0, **mask_argument)
        ]
    actions, messages = cast("BatchTeam", team).predict_batch(
        [acting for acting, _ in requests],
        [None if state is None else state.inbox for state in running],
        deterministic=deterministic,
        action_masks=[masks for _, masks in requests],
        episode_starts=[state is not None and state.length == 0 for state in running],
    )
    return list(zip(actions, messages, strict=True))
