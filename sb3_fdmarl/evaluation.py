"""Evaluation of a trained team on fresh episodes."""

from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_fdmarl.team import FDMARL, EnvFn

DEFAULT_METRIC_KEYS = ("success", "is_success", "trajectory_difference", "collective_return")


def _summary(values: Sequence[float]) -> dict[str, float]:
    array = np.asarray(values, dtype=np.float64)
    if array.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {"mean": float(array.mean()), "std": float(array.std()), "n": int(array.size)}


def evaluate_team(
    team: FDMARL,
    env_fn: EnvFn,
    n_episodes: int = 10,
    deterministic: bool = True,
    seed: int | None = None,
    metric_keys: Sequence[str] = DEFAULT_METRIC_KEYS,
) -> dict[str, Any]:
    """
    Run ``n_episodes`` episodes with the team's policies and messages, on a fresh env.

    Episode metrics are read from the infos of each agent's last step: every key in ``metric_keys`` that
    an env reports there (for example ``success`` or ``trajectory_difference``) is averaged over the
    episodes that report it (``success`` and ``is_success`` both count as ``success``).

    :param team: the trained team
    :param env_fn: builds the evaluation env (separate from the training copies)
    :param n_episodes: number of episodes
    :param deterministic: use the modes of the action and message distributions
    :param seed: seed of the first reset (episode ``i`` is reset with ``seed + i``)
    :param metric_keys: info keys reported as episode metrics
    :return: ``{"episode_return": {"mean", "std", "n"}, "agent_returns": {agent: {...}},
        "episode_length": {...}, "metrics": {key: {...}}, "n_episodes": n, "episodes": [per episode:
        {"return", "length", "agent_returns", "metrics"}]}``
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    env = env_fn()
    agent_returns: dict[str, list[float]] = {agent_id: [] for agent_id in team.possible_agents}
    team_returns: list[float] = []
    lengths: list[int] = []
    metrics: dict[str, list[float]] = {}
    episodes: list[dict[str, Any]] = []
    for episode in range(n_episodes):
        observations, infos = env.reset(seed=None if seed is None else seed + episode)
        returns = dict.fromkeys(team.possible_agents, 0.0)
        last_infos: dict[str, dict] = {}
        inbox: dict[str, np.ndarray] | None = None
        length = 0
        while env.agents:
            acting = {a: observations[a] for a in env.agents if a in observations and infos.get(a, {}).get("alive", True)}
            actions, messages = team.predict(acting, inbox, deterministic=deterministic, episode_start=length == 0)
            for agent_id in env.agents:
                if agent_id not in actions:  # present in the env but not alive: its action is ignored
                    actions[agent_id] = env.action_space(agent_id).sample()
            observations, rewards, terminations, truncations, infos = env.step(actions)
            inbox = messages
            for agent_id, reward in rewards.items():
                returns[agent_id] += float(reward)
            last_infos.update({agent_id: info for agent_id, info in infos.items() if info})
            length += 1
        for agent_id, value in returns.items():
            agent_returns[agent_id].append(value)
        team_returns.append(sum(returns.values()))
        lengths.append(length)
        episode_metrics: dict[str, float] = {}
        for key in metric_keys:
            reported = [info[key] for info in last_infos.values() if key in info]
            if reported:
                episode_metrics.setdefault("success" if key == "is_success" else key, float(reported[0]))
        for name, value in episode_metrics.items():
            metrics.setdefault(name, []).append(value)
        episodes.append(
            {"return": team_returns[-1], "length": length, "agent_returns": dict(returns), "metrics": episode_metrics}
        )
    env.close()
    return {
        "n_episodes": n_episodes,
        "episode_return": _summary(team_returns),
        "agent_returns": {agent_id: _summary(values) for agent_id, values in agent_returns.items()},
        "episode_length": _summary(lengths),
        "metrics": {key: _summary(values) for key, values in metrics.items()},
        "episodes": episodes,
    }
