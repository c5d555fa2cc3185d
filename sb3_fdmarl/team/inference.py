"""Acting in one env with a trained team: each agent's own policy on its own observation and inbox."""

from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_fdmarl.envs.batched import env_action
from sb3_fdmarl.input_window import InputWindow
from sb3_fdmarl.policies import INBOX_KEY, OBS_KEY
from sb3_fdmarl.router import MessageRouter

if TYPE_CHECKING:
    from sb3_fdmarl.team.trainer import FDMARL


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
    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        team = self.team
        team._check_agent_ids(observations, "predict() observations")
        team._check_agent_ids(inbox or {}, "predict() inbox")
        router = MessageRouter(team.possible_agents, team.comm_dim, 1)
        for sender, received in (inbox or {}).items():
            router.post(sender, np.asarray(received).reshape(1, -1), np.array([True]))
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
            if team.window > 1:
                if agent_id not in self.windows:
                    self.windows[agent_id] = InputWindow(team.agent_spaces(agent_id, window=1)[0], team.window, 1)
                inputs = self.windows[agent_id].push(inputs, np.zeros(1))
            action, message = agent.policy.predict_with_message(inputs, deterministic=deterministic)
            actions[agent_id] = env_action(agent.action_space, action[0])
            if message is not None:
                messages[agent_id] = message[0]
        return actions, messages
