"""Monitor-style episode bookkeeping of a team: every agent's lives and every env copy's team episodes."""

import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

LifeSink = Callable[[list[dict[str, Any]], np.ndarray], None]


class EpisodeRecorder:
    """
    Returns and lengths of every agent's current life and of every copy's team episode; a finished life goes to
    its agent as SB3's ``Monitor`` would report it (into its ``ep_info_buffer``: ``rollout/ep_rew_mean`` works), a
    finished team episode into ``team_episodes``.

    :param life_sinks: per agent, in slot order, what takes its finished lives (``CommA2C._update_info_buffer``)
    :param n_envs: number of env copies
    """

    def __init__(self, life_sinks: Sequence[LifeSink], n_envs: int):
        self.life_sinks = list(life_sinks)
        self.n_envs = n_envs
        self.returns = np.zeros((len(self.life_sinks), n_envs))
        self.lengths = np.zeros((len(self.life_sinks), n_envs), dtype=np.int64)
        self.team_return = np.zeros(n_envs)
        self.team_length = np.zeros(n_envs, dtype=np.int64)
        self.start_time = time.time()

    def record_step(self, rewards: np.ndarray, acted: np.ndarray, ended: np.ndarray, success: np.ndarray) -> None:
        """
        :param rewards: ``(n_agents, n_envs)`` env rewards of the agents that acted (0 elsewhere)
        :param acted: ``(n_agents, n_envs)`` bool
        :param ended: ``(n_agents, n_envs)`` bool, lives that ended at this step
        :param success: ``(n_agents, n_envs)`` the env's success flags, NaN where not reported
        """
        self.returns += rewards * acted
        self.lengths += acted
        for slot in np.flatnonzero(ended.any(axis=1)):
            self._finish_lives(int(slot), ended[slot], np.where(acted[slot], success[slot], np.nan))
        self.team_return += rewards.sum(axis=0)
        self.team_length += 1

    def _finish_lives(self, slot: int, ended: np.ndarray, success: np.ndarray) -> None:
        infos: list[dict[str, Any]] = [{} for _ in range(self.n_envs)]
        for env_index in np.flatnonzero(ended):
            infos[env_index]["episode"] = {
                "r": float(self.returns[slot, env_index]),
                "l": int(self.lengths[slot, env_index]),
                "t": round(time.time() - self.start_time, 6),
            }
            if not np.isnan(success[env_index]):
                infos[env_index]["is_success"] = bool(success[env_index])
        self.returns[slot, ended] = 0.0
        self.lengths[slot, ended] = 0
        self.life_sinks[slot](infos, ended)

    def finish_team_episode(self, env_index: int, team_episodes: deque[dict[str, float]]) -> None:
        """Book copy ``env_index``'s team episode (it was reset) and start afresh there."""
        team_episodes.append({"r": float(self.team_return[env_index]), "l": int(self.team_length[env_index])})
        self.team_return[env_index] = 0.0
        self.team_length[env_index] = 0
        self.returns[:, env_index] = 0.0
        self.lengths[:, env_index] = 0
