"""The team's rollout: every agent's own input, the lock-step env step, the router and every agent's buffer.

This is where a reader learns how FD-MARL runs: :meth:`TeamRollout.collect_rollouts` is one short loop; the
engine (:mod:`sb3_fdmarl.team.engines`) computes the agents' decisions, values and influence rewards.
"""

from collections import deque

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback

from sb3_fdmarl.agent_inputs import ACTION_MASK_KEY, INBOX_KEY, OBS_KEY
from sb3_fdmarl.buffers import compute_returns_of_buffers
from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.envs.batched import BatchedParallelEnv, BatchedStep
from sb3_fdmarl.input_window import InputWindow
from sb3_fdmarl.router import MessageRouter
from sb3_fdmarl.team.agent_learner import Transition, finish_buffer, store_transition, truncation_bootstrap
from sb3_fdmarl.team.engines import AgentInputs, LoopEngine, StackedEngine
from sb3_fdmarl.team.episodes import EpisodeRecorder, LifeSink
from sb3_fdmarl.team.ray_engine import RayEngine


class TeamRollout:
    """
    Rollout collection of :class:`~sb3_fdmarl.team.trainer.FDMARL` (which sets the attributes below up).

    Per step: each agent's input (own observation, its inbox), the engine's decisions, one batched env step, the
    messages posted to the router (delivered at the next step), truncation bootstraps, one buffer entry per
    agent, and the episode bookkeeping. At rollout end: final values and GAE, then the influence rewards.
    """

    possible_agents: list[str]
    agents: dict[str, CommA2C]
    engine: LoopEngine | StackedEngine | RayEngine
    vec_env: BatchedParallelEnv
    router: MessageRouter
    n_envs: int
    n_steps: int
    comm_dim: int
    window: int
    seed: int | None
    num_timesteps: int
    ep_info_buffer: deque[dict[str, float]]
    masked_actions: dict[str, int]
    message_dropout: dict[str, float]
    _state_ready: bool

    @property
    def local_engine(self) -> LoopEngine | StackedEngine:
        """The engine, when it runs the agents in this process (not ``engine="ray"``)."""
        assert not isinstance(self.engine, RayEngine), "the Ray engine collects its own rollouts"
        return self.engine

    @property
    def has_rollout_state(self) -> bool:
        """Whether the episode state of the env copies is set up (by a first ``learn``, even ``learn(0)``)."""
        return self._state_ready

    def agent_spaces(self, agent_id: str, window: int | None = None) -> tuple[spaces.Dict, spaces.Space]:
        raise NotImplementedError

    def agent_observations(self, agent_id: str, observations: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def life_sinks(self) -> list[LifeSink]:
        """Per agent, what takes its finished lives (its own ``ep_info_buffer``, in its actor on the Ray engine)."""
        if isinstance(self.engine, RayEngine):
            return self.engine.life_sinks()
        return [agent._update_info_buffer for agent in self.agents.values()]

    # ----------------------------------------------------------- episode state
    def _reset_state(self) -> None:
        shape = (len(self.possible_agents), self.n_envs)
        reset = self.vec_env.reset(seed=self.seed)
        self.router.clear(slice(None))
        self._obs = {
            agent_id: self.agent_observations(agent_id, reset.observations[agent_id]) for agent_id in self.possible_agents
        }
        self._active = reset.present.copy()
        self._set_masks(reset.action_masks)
        self._episode_starts = np.ones(shape, dtype=np.float32)
        self._episodes = EpisodeRecorder(self.life_sinks(), self.n_envs)
        self._dropout_rng = np.random.default_rng(self.seed)
        self._windows: dict[str, InputWindow] = {}
        if self.window > 1:
            for agent_id in self.possible_agents:
                self._windows[agent_id] = InputWindow(self.agent_spaces(agent_id, window=1)[0], self.window, self.n_envs)
        self._state_ready = True

    def _set_masks(self, masks: dict[str, np.ndarray] | None) -> None:
        missing = set(self.masked_actions) - set(masks or {})
        if missing:
            raise ValueError(f"the batched env returned no action masks for {sorted(missing)}, whose infos report one")
        self._masks = {agent_id: (masks or {})[agent_id].astype(np.float32) for agent_id in self.masked_actions}

    def _latest_inputs(self, agent_id: str, observations: np.ndarray) -> AgentInputs:
        inputs = {OBS_KEY: observations}
        if self.comm_dim > 0:
            inputs[INBOX_KEY] = self.router.inbox(agent_id)
        if agent_id in self._masks:
            inputs[ACTION_MASK_KEY] = self._masks[agent_id]
        return inputs

    def _agent_inputs(self, slot: int, agent_id: str) -> tuple[AgentInputs, np.ndarray | None]:
        """
        The training input of one agent (own observation and inbox, nothing of any other agent) and which inbox
        slots hold a message; with the agent's ``message_dropout``, each slot is dropped (zeroed) at that rate.
        """
        inputs = self._latest_inputs(agent_id, self._obs[agent_id])
        present = self._inbox_present(agent_id)
        dropout = self.message_dropout[agent_id]
        if dropout > 0 and present is not None:
            kept = self._dropout_rng.random(present.shape) >= dropout
            inputs[INBOX_KEY] = inputs[INBOX_KEY] * np.repeat(kept, self.comm_dim, axis=1)
            present = present * kept
        if self.window > 1:
            inputs = self._windows[agent_id].push(inputs, self._episode_starts[slot])
        return inputs, present

    def _agent_inputs_peek(self, slot: int, agent_id: str, observations: np.ndarray, new_life: np.ndarray) -> AgentInputs:
        """An input of an agent without advancing its window (the window resets where ``new_life``)."""
        inputs = self._latest_inputs(agent_id, observations)
        if self.window == 1:
            return inputs
        return self._windows[agent_id].peek(inputs, new_life=new_life)

    def _inbox_present(self, agent_id: str) -> np.ndarray | None:
        return self.router.inbox_present(agent_id) if self.comm_dim > 0 else None

    # ----------------------------------------------------------------- rollout
    def collect_rollouts(self, agent_callbacks: dict[str, BaseCallback], callback: BaseCallback) -> bool:
        """
        Collect ``n_steps`` lock-step transitions in every env copy into every agent's own buffer.

        :return: False when a callback asked to stop training
        """
        for agent_id, agent in self.agents.items():
            agent.policy.set_training_mode(False)
            agent.rollout_buffer.reset()
            agent_callbacks[agent_id].on_rollout_start()
        callback.on_rollout_start()
        engine = self.local_engine
        engine.start_rollout()

        private = [
            (slot, agent.message_mechanism) for slot, agent in enumerate(self.agents.values()) if agent.message_mechanism
        ]
        for _ in range(self.n_steps):
            inputs, inbox_present = {}, {}
            for slot, agent_id in enumerate(self.possible_agents):
                inputs[agent_id], inbox_present[agent_id] = self._agent_inputs(slot, agent_id)
            decisions = engine.decide(inputs)
            step = self.vec_env.step({agent_id: decision.actions for agent_id, decision in decisions.items()})
            messages = {  # each through its sender's own mechanism (differentially private messages), if it has one
                slot: self.agents[agent_id].outgoing_messages(message)
                for slot, agent_id in enumerate(self.possible_agents)
                if (message := decisions[agent_id].sent) is not None
            }
            for slot, mechanism in private:  # each private sender's episode counts (differentially private messages)
                mechanism.count_episode_messages(self._active[slot])
                mechanism.end_episodes(step.episode_ended)
            if messages:
                senders = list(messages)
                self.router.post_all(
                    [self.possible_agents[slot] for slot in senders], np.stack(list(messages.values())), self._active[senders]
                )
            env_rewards = np.where(self._active, step.rewards, 0.0).astype(np.float32)
            bootstrap = self._truncated(step)
            values = self._terminal_values(step, bootstrap)
            for slot, (agent_id, agent) in enumerate(self.agents.items()):
                rewards, comm_rewards = truncation_bootstrap(
                    agent, env_rewards[slot], bootstrap[slot], *values.get(agent_id, (None, None))
                )
                store_transition(
                    agent,
                    inputs[agent_id],
                    inbox_present[agent_id],
                    decisions[agent_id],
                    rewards,
                    comm_rewards,
                    self._active[slot],
                    self._episode_starts[slot],
                )
            self._advance(step, env_rewards)
            self.num_timesteps += self.n_envs
            for agent in self.agents.values():
                agent.num_timesteps += self.n_envs
            callback.update_locals({"step": step, "decisions": decisions})
            keep_going = [agent_callbacks[agent_id].on_step() for agent_id in self.possible_agents] + [callback.on_step()]
            if not all(keep_going):
                return False

        self._finish_rollout(agent_callbacks)
        callback.on_rollout_end()
        return True

    def collect_remote_rollouts(self, callback: BaseCallback) -> bool:
        """
        :meth:`collect_rollouts` with every agent in a Ray actor of its own (``engine="ray"``): the driver's side.
        Per step, one call per actor (in parallel) stores the agent's previous transition and returns its actions and
        outgoing messages; at rollout end each actor computes its own returns and influence rewards.

        :return: False when a callback asked to stop training
        """
        engine = self.engine
        assert isinstance(engine, RayEngine)
        engine.call_all("start_rollout")
        callback.on_rollout_start()
        for _ in range(self.n_steps):
            calls = {}
            for slot, agent_id in enumerate(self.possible_agents):
                inputs, inbox_present = self._agent_inputs(slot, agent_id)
                calls[agent_id] = (
                    engine.pending[agent_id],
                    inputs,
                    inbox_present,
                    self._active[slot],
                    self._episode_starts[slot],
                )
            replies = dict(zip(self.possible_agents, engine.call_all("step", per_agent=calls), strict=True))
            engine.pending = dict.fromkeys(self.possible_agents)  # stored now
            if not all(keep_going for keep_going, _, _ in replies.values()) or engine.stop_requested:
                return False
            step = self.vec_env.step({agent_id: actions for agent_id, (_, actions, _) in replies.items()})
            senders = [slot for slot, agent_id in enumerate(self.possible_agents) if replies[agent_id][2] is not None]
            if senders:
                messages = np.stack([replies[self.possible_agents[slot]][2] for slot in senders])
                self.router.post_all([self.possible_agents[slot] for slot in senders], messages, self._active[senders])
            env_rewards = np.where(self._active, step.rewards, 0.0).astype(np.float32)
            bootstrap = self._truncated(step)
            truncated = [agent_id for slot, agent_id in enumerate(self.possible_agents) if bootstrap[slot].any()]
            terminal = self.terminal_inputs(step, truncated)
            self._advance(step, env_rewards)
            for slot, agent_id in enumerate(self.possible_agents):  # stored with the next call (or a save's flush)
                engine.pending[agent_id] = Transition(
                    env_rewards[slot], bootstrap[slot], terminal.get(agent_id), step.episode_ended, engine.take_lives(agent_id)
                )
            self.num_timesteps += self.n_envs
            callback.update_locals({"step": step, "decisions": None})
            if not callback.on_step():
                return False

        last = {
            agent_id: (
                engine.pending[agent_id],
                self._agent_inputs_peek(slot, agent_id, self._obs[agent_id], self._episode_starts[slot]),
                self._inbox_present(agent_id),
                self._episode_starts[slot],
            )
            for slot, agent_id in enumerate(self.possible_agents)
        }
        keep_going = all(engine.call_all("end_rollout", per_agent=last))
        engine.pending = dict.fromkeys(self.possible_agents)
        callback.on_rollout_end()
        return keep_going

    def _truncated(self, step: BatchedStep) -> np.ndarray:
        """``(n_agents, n_envs)``: where an agent was truncated (PettingZoo truncations: SB3 would not bootstrap them)."""
        return self._active & step.truncated & ~step.terminated & step.observed_alive & ~step.new_life

    def terminal_inputs(self, step: BatchedStep, agent_ids: list[str]) -> dict[str, AgentInputs]:
        """The inputs of ``agent_ids`` at their terminal observations of ``step`` (their windows not advanced)."""
        no_new_life = np.zeros(self.n_envs)
        return {
            agent_id: self._agent_inputs_peek(
                slot, agent_id, self.agent_observations(agent_id, step.terminal_observations[agent_id]), no_new_life
            )
            for slot, agent_id in enumerate(self.possible_agents)
            if agent_id in agent_ids
        }

    def _terminal_values(self, step: BatchedStep, bootstrap: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray | None]]:
        """Env and comm values of the terminal inputs of the agents truncated somewhere (``{}`` if none was)."""
        if not bootstrap.any():
            return {}
        needed = {agent_id for slot, agent_id in enumerate(self.possible_agents) if bootstrap[slot].any()}
        # every agent's terminal input: the stacked engine evaluates a group whole
        return self.local_engine.values(self.terminal_inputs(step, self.possible_agents), needed)

    def _advance(self, step: BatchedStep, rewards: np.ndarray) -> None:
        """Book the step's episodes and move every agent to its next input (auto-reset copies start afresh)."""
        was_active = self._active
        ended = was_active & (step.terminated | step.truncated | ~step.step_present | step.new_life)
        self._episodes.record_step(rewards, was_active, ended, step.success)
        self._obs = {
            agent_id: self.agent_observations(agent_id, step.observations[agent_id]) for agent_id in self.possible_agents
        }
        self._episode_starts = (ended | ~was_active).astype(np.float32)
        self._active = step.present.copy()
        self._set_masks(step.action_masks)
        for env_index in np.flatnonzero(step.episode_ended):
            self._episodes.finish_team_episode(int(env_index), self.ep_info_buffer)
            self._episode_starts[:, env_index] = 1.0
            self.router.clear(int(env_index))

    def _finish_rollout(self, agent_callbacks: dict[str, BaseCallback]) -> None:
        """Final values and GAE of every buffer, then the influence rewards through each agent's callbacks."""
        final = {
            agent_id: self._agent_inputs_peek(slot, agent_id, self._obs[agent_id], self._episode_starts[slot])
            for slot, agent_id in enumerate(self.possible_agents)
        }
        values = self.local_engine.values(final, set(self.possible_agents))
        for slot, (agent_id, agent) in enumerate(self.agents.items()):
            env_values, comm_values = values[agent_id]
            starts = self._episode_starts[slot]
            finish_buffer(agent, final[agent_id], self._inbox_present(agent_id), env_values, comm_values, starts)
        compute_returns_of_buffers([agent.rollout_buffer for agent in self.agents.values()])
        self._influence = self.local_engine.compute_influence()
        for agent_id in self.possible_agents:
            agent_callbacks[agent_id].on_rollout_end()

    def _precomputed_influence(self, agent_id: str, agent: CommA2C) -> np.ndarray | None:
        return self._influence.get(agent_id)
