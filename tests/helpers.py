"""Helpers shared by the tests."""

from stable_baselines3.common.callbacks import CallbackList

from sb3_fdmarl import FDMARL


def collect_rollout(team: FDMARL) -> None:
    """Collect one rollout into every agent's buffer without training on it (the buffers keep their (T, E) layout)."""
    if not team._state_ready:
        team.learn(team.n_steps * team.n_envs)  # sets up loggers and env state
    callbacks = {agent_id: CallbackList([]) for agent_id in team.possible_agents}
    for agent_id, callback in callbacks.items():
        callback.init_callback(team.agents[agent_id])
    team.collect_rollouts(callbacks, team._init_callback(None))
