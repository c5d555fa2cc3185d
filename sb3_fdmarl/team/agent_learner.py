"""One agent's own half of a team's rollout: its buffer entries, returns, influence rewards and update.

The team's driver (:class:`~sb3_fdmarl.team.rollout.TeamRollout`) owns the env copies, the router and the episode
bookkeeping; everything an agent computes from its own parameters and data is here, as functions of that agent
alone (used by the local engines) and as :class:`AgentLearner`, the agent's side of a rollout in a process of its own
(the Ray engine's actors, :mod:`sb3_fdmarl.team.ray_engine`). Both paths run the same functions, so a team trains the
same on either.
"""

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import Logger

from sb3_fdmarl.buffers import compute_returns_of_buffers
from sb3_fdmarl.callbacks import InfluenceRewardCallback
from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.team.engines import AgentDecision, AgentInputs, LoopEngine
from sb3_fdmarl.team.persistence import SavedAgent, save_agents

LifeInfos = tuple[list[dict[str, Any]], np.ndarray]  # SB3 Monitor-style infos of the lives that ended, and where


def truncation_bootstrap(
    agent: CommA2C, rewards: np.ndarray, bootstrap: np.ndarray, values: np.ndarray | None, comm_values: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """
    The env and comm rewards ``(n_envs,)`` an agent stores: its comm reward is ``r_env_weight * r_env``, and where
    it was truncated (``bootstrap``), ``gamma * V(terminal input)`` of each head is added (SB3 would not bootstrap a
    PettingZoo truncation).

    :param agent: the agent
    :param rewards: its env rewards (0 where it was absent)
    :param bootstrap: where it was truncated
    :param values: its env values of its terminal inputs (``None``: no truncation)
    :param comm_values: its comm values of them (``None`` without a channel)
    """
    rewards = rewards.astype(np.float32, copy=True)
    comm_rewards = np.float32(agent.r_env_weight) * rewards
    if values is not None and bootstrap.any():
        rewards += np.where(bootstrap, agent.gamma * values, 0.0).astype(np.float32)
        if comm_values is not None:
            comm_rewards += np.where(bootstrap, agent.gamma * comm_values, 0.0).astype(np.float32)
    return rewards, comm_rewards


def store_transition(
    agent: CommA2C,
    inputs: AgentInputs,
    inbox_present: np.ndarray | None,
    decision: AgentDecision,
    rewards: np.ndarray,
    comm_rewards: np.ndarray,
    active: np.ndarray,
    episode_starts: np.ndarray,
) -> None:
    """One step of one agent in every env copy, into its own buffer (absent steps with zero values, masked)."""
    actions = decision.actions
    if isinstance(agent.action_space, spaces.Discrete):
        actions = actions.reshape(-1, 1)
    # Absent steps are stored with zero values so that their advantages are exactly zero (they are masked too).
    present = active.astype(np.float32)
    agent.rollout_buffer.add(
        inputs,
        actions,
        rewards,
        episode_starts,
        decision.values * present,
        decision.log_probs,
        active=present,
        comm_reward=comm_rewards,
        message=decision.messages,
        comm_value=None if decision.comm_values is None else decision.comm_values * present,
        comm_log_prob=decision.comm_log_probs,
        inbox_present=inbox_present,
    )


def finish_buffer(
    agent: CommA2C,
    final_inputs: AgentInputs,
    inbox_present: np.ndarray | None,
    values: np.ndarray,
    comm_values: np.ndarray | None,
    episode_starts: np.ndarray,
) -> None:
    """The inputs and values that follow an agent's last stored step (its GAE's bootstrap and influence need them)."""
    agent.rollout_buffer.set_final_observation(final_inputs, inbox_present)
    agent.rollout_buffer.set_last_values(values, episode_starts, comm_values)


def own_values(agent: CommA2C, inputs: AgentInputs) -> tuple[np.ndarray, np.ndarray | None]:
    """An agent's env and comm values ``(n_envs,)`` of its inputs (as :meth:`LoopEngine.values`)."""
    return LoopEngine({"agent": agent}).values({"agent": inputs}, {"agent"})["agent"]


def prepare_update(agent: CommA2C, iteration: int, total_timesteps: int, log_interval: int | None) -> None:
    """
    An agent's bookkeeping before the update that follows rollout ``iteration``: its progress (schedules), its logs
    every ``log_interval`` rollouts, and whether this update computes the channel diagnostics.
    """
    agent._update_current_progress_remaining(agent.num_timesteps, total_timesteps)
    if log_interval is not None and iteration % log_interval == 0:
        agent.dump_logs(iteration)
    # The channel diagnostics (message SNR, listening) cost extra passes: computed only for the update whose logs the
    # next dump writes (the aids that use them as losses compute them every update).
    agent.channel_diagnostics_due = log_interval is not None and (iteration + 1) % log_interval == 0


@dataclass
class Transition:
    """What the driver tells one agent of one lock-step env step, after the step (all arrays ``(n_envs,)``)."""

    rewards: np.ndarray  # its env rewards, 0 where it was absent
    bootstrap: np.ndarray  # where it was truncated (its terminal input follows)
    terminal_inputs: AgentInputs | None  # its terminal inputs, where any copy needs a bootstrap
    episode_ended: np.ndarray  # team episodes that ended (its message counts per episode restart)
    lives: list[LifeInfos] = field(default_factory=list)  # its lives that ended, as SB3's Monitor reports them


class AgentLearner:
    """
    One agent's side of a team's rollouts, in a process of its own: it decides from its own input, stores its own
    transitions, computes its own returns and influence rewards, and updates itself. It never receives another
    agent's observations, rewards or parameters: only its own input (observation and inbox) and its own rewards.

    :param agent: the agent
    """

    def __init__(self, agent: CommA2C):
        self.agent = agent
        self.callback: BaseCallback = CallbackList([])
        self._pending: tuple[AgentInputs, np.ndarray | None, AgentDecision, np.ndarray, np.ndarray] | None = None

    def settings(self) -> dict[str, Any]:
        """What the driver needs of the agent: its rollout length, its receiver-side dropout rate, whether it is private."""
        return {
            "n_steps": self.agent.n_steps,
            "message_dropout": self.agent.message_dropout,
            "private": self.agent.message_mechanism is not None,
        }

    def setup_learn(
        self, total_timesteps: int, num_timesteps: int, reset_num_timesteps: bool, tb_log_name: str, progress_bar: bool
    ) -> None:
        """SB3's ``_setup_learn`` of the agent, with its influence reward callback (it computes its own influence)."""
        self.agent.num_timesteps = num_timesteps
        _, self.callback = self.agent._setup_learn(
            total_timesteps - num_timesteps,
            CallbackList([InfluenceRewardCallback()]),
            reset_num_timesteps=reset_num_timesteps,
            tb_log_name=tb_log_name,
            progress_bar=progress_bar,
        )
        self.callback.on_training_start({}, {})

    def start_rollout(self) -> None:
        self.agent.policy.set_training_mode(False)
        self.agent.rollout_buffer.reset()
        self.callback.on_rollout_start()
        self._pending = None

    def act(
        self,
        inputs: AgentInputs,
        inbox_present: np.ndarray | None,
        active: np.ndarray,
        episode_starts: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """
        The agent's actions in every env copy and its messages as they leave it (through its own Gaussian mechanism
        when it has one; the unnoised message never leaves this process).

        :param inputs: its input (own observation, inbox)
        :param inbox_present: which inbox slots hold a message
        :param active: in which env copies it acts
        :param episode_starts: where its episode starts at this step
        """
        decision = LoopEngine({"agent": self.agent}).decide({"agent": inputs})["agent"]
        self._pending = (inputs, inbox_present, decision, active, episode_starts)
        messages = None if decision.sent is None else self.agent.outgoing_messages(decision.sent)
        if self.agent.message_mechanism is not None:
            self.agent.message_mechanism.count_episode_messages(active)
        return decision.actions, messages

    def store(self, transition: Transition) -> bool:
        """
        Store the step the agent last acted in, book its ended lives, and run its callbacks' ``on_step``.

        :return: False when one of its callbacks asked to stop training
        """
        assert self._pending is not None, "store follows act"
        inputs, inbox_present, decision, active, episode_starts = self._pending
        if self.agent.message_mechanism is not None:
            self.agent.message_mechanism.end_episodes(transition.episode_ended)
        values = comm_values = None
        if transition.terminal_inputs is not None:
            values, comm_values = own_values(self.agent, transition.terminal_inputs)
        rewards, comm_rewards = truncation_bootstrap(self.agent, transition.rewards, transition.bootstrap, values, comm_values)
        store_transition(self.agent, inputs, inbox_present, decision, rewards, comm_rewards, active, episode_starts)
        for infos, ended in transition.lives:
            self.agent._update_info_buffer(infos, ended)
        self.agent.num_timesteps += len(transition.rewards)
        self._pending = None
        return bool(self.callback.on_step())

    def finish_rollout(self, final_inputs: AgentInputs, inbox_present: np.ndarray | None, episode_starts: np.ndarray) -> None:
        """Final values and GAE of its buffer, then its influence rewards (its callbacks' ``on_rollout_end``)."""
        values, comm_values = own_values(self.agent, final_inputs)
        finish_buffer(self.agent, final_inputs, inbox_present, values, comm_values, episode_starts)
        compute_returns_of_buffers([self.agent.rollout_buffer])
        self.callback.on_rollout_end()

    def train(self, iteration: int, total_timesteps: int, log_interval: int | None) -> None:
        """The update that follows rollout ``iteration``, with the logging of ``FDMARL.learn``."""
        prepare_update(self.agent, iteration, total_timesteps, log_interval)
        self.agent.train()

    def build_logger(self, make_logger: Callable[..., Logger], *args: Any) -> None:
        """Give the agent the logger ``make_logger(*args)`` builds here (a logger writes files: it is not sent)."""
        self.agent.set_logger(make_logger(*args))

    def training_end(self) -> None:
        self.callback.on_training_end()

    def save(self, folder: str, agent_id: str) -> SavedAgent:
        """Save the agent's own zip ``<agent_id>.zip`` into ``folder`` (on this process's machine)."""
        return save_agents({agent_id: self.agent}, folder)[agent_id]
