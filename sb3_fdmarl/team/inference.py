"""Acting in one env with a trained team: each agent's own policy on its own observation and inbox."""

from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

from sb3_fdmarl.agent_inputs import ACTION_MASK_KEY, INBOX_KEY, OBS_KEY
from sb3_fdmarl.envs.batched import env_action
from sb3_fdmarl.input_window import InputWindow
from sb3_fdmarl.router import MessageRouter

if TYPE_CHECKING:
    from sb3_fdmarl.team.trainer import FDMARL


def _checked_array(value: Any, space: spaces.Space, what: str) -> np.ndarray:
    """``value`` as an array, or a one-line ``ValueError`` when it does not fit the Box ``space`` (dtype kind, shape,
    finite values)."""
    array = np.asarray(value)
    if not isinstance(space, spaces.Box):
        return array
    if not (np.issubdtype(array.dtype, np.number) or array.dtype == np.bool_) or np.iscomplexobj(array):
        raise ValueError(f"predict(): the {what} has dtype {array.dtype}; expected numbers for {space}")
    if array.shape != space.shape:
        raise ValueError(f"predict(): the {what} has shape {array.shape}; expected {space.shape} ({space}), one step")
    if np.issubdtype(array.dtype, np.floating) and not np.isfinite(array).all():
        raise ValueError(f"predict(): the {what} holds NaN or inf at indices {np.flatnonzero(~np.isfinite(array)).tolist()}")
    return array


def _checked_mask(mask: Any, n_actions: int, agent_id: str) -> np.ndarray:
    array = np.asarray(mask)
    if array.shape != (n_actions,) or not (np.issubdtype(array.dtype, np.number) or array.dtype == np.bool_):
        raise ValueError(f"predict(): the action mask of {agent_id!r} must be {n_actions} numbers, got {array!r}")
    if not (array > 0).any():
        raise ValueError(f"predict(): the action mask of {agent_id!r} allows no action: {array!r}")
    return (array > 0).astype(np.float32)


class TeamPredictor:
    """
    ``FDMARL.predict``: routes the given inbox, keeps each agent's window of past inputs (windowed-LSTM trunks)
    across calls, and asks every present agent's own policy.

    :param team: the team whose agents act
    """

    def __init__(self, team: "FDMARL"):
        self.team = team
        self.windows: dict[str, InputWindow] = {}

    def predict(
        self,
        observations: dict[str, np.ndarray],
        inbox: dict[str, np.ndarray] | None,
        deterministic: bool,
        episode_start: bool,
        action_masks: dict[str, np.ndarray] | None = None,
    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        team = self.team
        masks = self._checked_masks(observations, action_masks or {})
        team._check_agent_ids(observations, "predict() observations")
        team._check_agent_ids(inbox or {}, "predict() inbox")
        if inbox and team.comm_dim == 0:
            raise ValueError(f"predict() inbox given for agents {sorted(inbox)}, but the team has no channel (comm_dim=0)")
        observations = {
            agent_id: _checked_array(observation, team.envs[0].observation_space(agent_id), f"observation of {agent_id!r}")
            for agent_id, observation in observations.items()
        }
        router = MessageRouter(team.possible_agents, team.comm_dim, 1)
        message_space = spaces.Box(-1.0, 1.0, (team.comm_dim,), dtype=np.float32)
        for sender, received in (inbox or {}).items():
            sent = _checked_array(received, message_space, f"inbox message from {sender!r}")
            router.post(sender, sent.reshape(1, -1), np.array([True]))
        if episode_start:
            self.windows = {}
        for absent in set(self.windows) - set(observations):  # a returning agent starts a new life
            del self.windows[absent]
        actions: dict[str, Any] = {}
        messages: dict[str, np.ndarray] = {}
        for agent_id, observation in observations.items():
            agent = team.agents[agent_id]
            inputs: dict[str, np.ndarray] = {OBS_KEY: team._agent_observations(agent_id, np.asarray(observation)[None])}
            if team.comm_dim > 0:
                inputs[INBOX_KEY] = router.inbox(agent_id)
            if agent_id in masks:
                inputs[ACTION_MASK_KEY] = masks[agent_id][None]
            if team.window > 1:
                if agent_id not in self.windows:
                    self.windows[agent_id] = InputWindow(team.agent_spaces(agent_id, window=1)[0], team.window, 1)
                inputs = self.windows[agent_id].push(inputs, np.zeros(1))
            action, message = agent.policy.predict_with_message(inputs, deterministic=deterministic)
            actions[agent_id] = env_action(agent.action_space, action[0])
            if message is not None:
                messages[agent_id] = message[0]
        return actions, messages

    def _checked_masks(self, observations: dict[str, Any], action_masks: dict[str, Any]) -> dict[str, np.ndarray]:
        """The action masks of the acting agents that have one (each required), checked."""
        masked = self.team.masked_actions
        unknown = sorted(set(action_masks) - set(masked))
        if unknown:
            raise ValueError(f"predict(): action masks given for {unknown}, whose env reports none (masked: {sorted(masked)})")
        missing = sorted(agent_id for agent_id in observations if agent_id in masked and agent_id not in action_masks)
        if missing:
            raise ValueError(
                f"predict(): agents {missing} act with action masks: pass action_masks={{agent: infos[agent]['action_mask']}}"
            )
        return {
            agent_id: _checked_mask(action_masks[agent_id], masked[agent_id], agent_id)
            for agent_id in observations
            if agent_id in masked
        }
