"""FDMARL: the team trainer, a thin round-robin orchestrator over one CommA2C per agent."""

import json
import os
import time
from collections import deque
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from pettingzoo import ParallelEnv
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.logger import Logger, configure
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.type_aliases import MaybeCallback, Schedule
from stable_baselines3.common.utils import obs_as_tensor
from stable_baselines3.common.vec_env import VecTransposeImage

import sb3_fdmarl
from sb3_fdmarl.agent_env import AgentSpaceVecEnv
from sb3_fdmarl.callbacks import InfluenceRewardCallback
from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.input_window import InputWindow, windowed_space
from sb3_fdmarl.policies import INBOX_KEY, OBS_KEY, CommActorCriticPolicy, check_comm_dim
from sb3_fdmarl.router import MessageRouter

MANIFEST_FILE = "manifest.json"
MANIFEST_FORMAT = "sb3_fdmarl.team/1"
EnvFn = Callable[[], ParallelEnv]


class AgentDecision(NamedTuple):
    actions: np.ndarray
    values: th.Tensor
    log_probs: th.Tensor
    messages: th.Tensor | None  # pre-squash
    comm_values: th.Tensor | None
    comm_log_probs: th.Tensor | None
    sent: np.ndarray | None  # squashed, what leaves the agent


class AgentInputs(NamedTuple):
    inputs: dict[str, np.ndarray]
    active: np.ndarray
    episode_starts: np.ndarray
    inbox_present: np.ndarray | None


def channels_last_image(space: spaces.Space) -> bool:
    """Whether SB3 would transpose this observation space to channels-first (``VecTransposeImage``)."""
    return isinstance(space, spaces.Box) and is_image_space(space) and not is_image_space_channels_first(space)


def agent_input_space(env_space: spaces.Space, n_other_agents: int, comm_dim: int, window: int) -> spaces.Dict:
    """
    What one agent sees: its own observation and, with a channel, its inbox (optionally windowed).

    Channels-last images are transposed to channels-first, as SB3's ``VecTransposeImage`` does.
    """
    if isinstance(env_space, spaces.Dict):
        raise ValueError(f"Dict env observations are not supported yet (got {env_space}); flatten them with a wrapper")
    if isinstance(env_space, spaces.Box) and channels_last_image(env_space):
        env_space = VecTransposeImage.transpose_space(env_space)
    inputs: dict[str, spaces.Space] = {OBS_KEY: env_space}
    if comm_dim > 0:
        inputs[INBOX_KEY] = spaces.Box(-1.0, 1.0, (n_other_agents * comm_dim,), dtype=np.float32)
    if window > 1:
        inputs = {key: windowed_space(space, window) for key, space in inputs.items()}
    return spaces.Dict(inputs)


def resolve_policy_class(policy: str | type[CommActorCriticPolicy]) -> type[CommActorCriticPolicy]:
    if isinstance(policy, str):
        if policy not in CommA2C.policy_aliases:
            raise ValueError(f"unknown policy {policy!r}; allowed: {sorted(CommA2C.policy_aliases)}")
        return CommA2C.policy_aliases[policy]  # type: ignore[return-value]
    if not (isinstance(policy, type) and issubclass(policy, CommActorCriticPolicy)):
        raise ValueError(
            f"policy must be one of {sorted(CommA2C.policy_aliases)} or a CommActorCriticPolicy subclass, got {policy!r}"
        )
    return policy


class FDMARL:
    """
    Fully decentralized team of communicating A2C agents (FD-MARL).

    One :class:`CommA2C` per agent, no parameter sharing; the only data that crosses agents are the messages
    routed with a one-step delay by :class:`MessageRouter`. The trainer steps ``n_envs`` copies of a
    PettingZoo ``ParallelEnv`` in lock-step, feeds each agent its own observation and inbox, and calls every
    agent's own SB3 machinery (buffer, callbacks, ``train``, logger).

    :param policy: ``"MlpCommPolicy"``, ``"LstmCommPolicy"`` or a ``CommActorCriticPolicy`` subclass
    :param env_fn: builds one PettingZoo ``ParallelEnv`` (called ``n_envs`` times)
    :param n_envs: number of env copies stepped in lock-step
    :param comm_dim: message length; 0 gives independent A2C learners (no channel)
    :param influence_coef: weight (float or schedule) of the influence reward; 0 is the no-influence ablation
    :param seed: agents are seeded with ``seed + index``, env copy ``i`` with ``seed + i`` at its first reset
    :param verbose: SB3 verbosity of every agent
    :param tensorboard_log: TensorBoard root; every agent logs into its own run folder
    :param device: torch device of every agent
    :param policy_kwargs: forwarded to every agent's policy
    :param agent_kwargs: forwarded to every ``CommA2C`` (``n_steps``, ``learning_rate``, ``ent_coef``, ...)
    """

    def __init__(
        self,
        policy: str | type[CommActorCriticPolicy],
        env_fn: EnvFn,
        n_envs: int = 1,
        comm_dim: int = 8,
        influence_coef: float | Schedule = 0.1,
        seed: int | None = None,
        verbose: int = 0,
        tensorboard_log: str | None = None,
        device: th.device | str = "cpu",
        policy_kwargs: dict[str, Any] | None = None,
        agent_kwargs: dict[str, Any] | None = None,
        _init_setup_model: bool = True,
    ):
        comm_dim = check_comm_dim(comm_dim)
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        self.policy = policy
        self.policy_class = resolve_policy_class(policy)
        self.env_fn = env_fn
        self.n_envs = n_envs
        self.comm_dim = comm_dim
        self.influence_coef = influence_coef
        self.seed = seed
        self.verbose = verbose
        self.tensorboard_log = tensorboard_log
        self.device = device
        self.policy_kwargs = dict(policy_kwargs or {})
        self.agent_kwargs = dict(agent_kwargs or {})
        self.window = int(self.policy_kwargs.get("window", self.policy_class.default_window))
        self.envs = [env_fn() for _ in range(n_envs)]
        self.possible_agents = self._check_env(self.envs[0])
        if self.comm_dim > 0 and len(self.possible_agents) < 2:
            raise ValueError(f"a message channel needs at least 2 agents, the env has {self.possible_agents}; use comm_dim=0")
        self.router = MessageRouter(self.possible_agents, self.comm_dim, n_envs)
        self._transpose_image = {a: channels_last_image(self.envs[0].observation_space(a)) for a in self.possible_agents}
        self.num_timesteps = 0
        self.logger: Logger = configure(None, [])
        self.ep_info_buffer: deque[dict[str, float]] = deque(maxlen=100)
        self._state_ready = False
        self.agents: dict[str, CommA2C] = {}
        if _init_setup_model:
            self.agents = {agent_id: self._make_agent(agent_id, index) for index, agent_id in enumerate(self.possible_agents)}
            self._check_agents()

    # ------------------------------------------------------------------ set-up
    def _check_env(self, env: ParallelEnv) -> list[str]:
        if not (hasattr(env, "possible_agents") and hasattr(env, "observation_space") and hasattr(env, "action_space")):
            raise ValueError(f"env_fn must build a PettingZoo ParallelEnv, got {type(env).__name__}")
        possible_agents = list(env.possible_agents)
        if len(set(possible_agents)) != len(possible_agents) or not possible_agents:
            raise ValueError(f"possible_agents must be a non-empty list of unique ids, got {possible_agents}")
        return possible_agents

    def agent_spaces(self, agent_id: str, window: int | None = None) -> tuple[spaces.Dict, spaces.Space]:
        """Input space (of ``window`` stacked inputs, default the policy's) and action space of one agent."""
        env = self.envs[0]
        window = self.window if window is None else window
        input_space = agent_input_space(env.observation_space(agent_id), len(self.possible_agents) - 1, self.comm_dim, window)
        return input_space, env.action_space(agent_id)

    def _agent_observation(self, agent_id: str, observation: Any) -> np.ndarray:
        """An env observation in the agent's layout (channels-first for images)."""
        observation = np.asarray(observation)
        return VecTransposeImage.transpose_image(observation) if self._transpose_image[agent_id] else observation

    def _make_agent(self, agent_id: str, index: int) -> CommA2C:
        observation_space, action_space = self.agent_spaces(agent_id)
        return CommA2C(
            self.policy,
            AgentSpaceVecEnv(observation_space, action_space, self.n_envs),
            comm_dim=self.comm_dim,
            influence_coef=self.influence_coef,
            seed=None if self.seed is None else self.seed + index,
            verbose=self.verbose,
            tensorboard_log=self.tensorboard_log,
            device=self.device,
            policy_kwargs=self.policy_kwargs,
            **self.agent_kwargs,
        )

    def _check_agents(self) -> None:
        n_steps = {agent.n_steps for agent in self.agents.values()}
        if len(n_steps) != 1:
            raise ValueError(f"all agents must collect rollouts of the same length, got n_steps {sorted(n_steps)}")
        self.n_steps = n_steps.pop()

    # ----------------------------------------------------------- episode state
    def _check_agent_ids(self, agent_ids: Any, where: str) -> None:
        unknown = [agent_id for agent_id in agent_ids if agent_id not in self.possible_agents]
        if unknown:
            raise ValueError(
                f"the env returned agents {unknown} from {where}, which are not in possible_agents {self.possible_agents}; "
                "agents must keep the names declared in possible_agents for the whole episode"
            )

    @staticmethod
    def _is_present(env: ParallelEnv, agent_id: str, observations: dict, infos: dict) -> bool:
        return agent_id in env.agents and agent_id in observations and bool(infos.get(agent_id, {}).get("alive", True))

    def _reset_env(self, env_index: int, seed: int | None = None) -> None:
        env = self.envs[env_index]
        observations, infos = env.reset(seed=seed)
        self._check_agent_ids(observations, "reset()")
        self._check_agent_ids(env.agents, "env.agents")
        self.router.clear(env_index)
        for agent_id in self.possible_agents:
            present = self._is_present(env, agent_id, observations, infos)
            self._obs[agent_id][env_index] = self._agent_observation(agent_id, observations[agent_id]) if present else 0
            self._active[agent_id][env_index] = present
            self._episode_starts[agent_id][env_index] = 1.0
            self._episode_return[agent_id][env_index] = 0.0
            self._episode_length[agent_id][env_index] = 0

    def _reset_state(self) -> None:
        self._obs: dict[str, np.ndarray] = {}
        self._windows: dict[str, InputWindow] = {}
        for agent_id in self.possible_agents:
            step_space = self.agent_spaces(agent_id, window=1)[0]
            obs_space = step_space[OBS_KEY]
            self._obs[agent_id] = np.zeros((self.n_envs, *obs_space.shape), dtype=obs_space.dtype)  # type: ignore[misc]
            if self.window > 1:
                self._windows[agent_id] = InputWindow(step_space, self.window, self.n_envs)
        self._active = {agent_id: np.zeros(self.n_envs, dtype=bool) for agent_id in self.possible_agents}
        self._episode_starts = {agent_id: np.ones(self.n_envs, dtype=np.float32) for agent_id in self.possible_agents}
        self._episode_return = {agent_id: np.zeros(self.n_envs) for agent_id in self.possible_agents}
        self._episode_length = {agent_id: np.zeros(self.n_envs, dtype=np.int64) for agent_id in self.possible_agents}
        self._team_return = np.zeros(self.n_envs)
        self._team_length = np.zeros(self.n_envs, dtype=np.int64)
        for env_index in range(self.n_envs):
            self._reset_env(env_index, seed=None if self.seed is None else self.seed + env_index)
        self._state_ready = True

    def _latest_inputs(self, agent_id: str, observations: np.ndarray) -> dict[str, np.ndarray]:
        inputs = {OBS_KEY: observations}
        if self.comm_dim > 0:
            inputs[INBOX_KEY] = self.router.inbox(agent_id)
        return inputs

    def _agent_inputs(self, agent_id: str) -> AgentInputs:
        """The input of one agent: own observation and inbox, nothing of any other agent."""
        inputs = self._latest_inputs(agent_id, self._obs[agent_id])
        if self.window > 1:
            inputs = self._windows[agent_id].push(inputs, self._episode_starts[agent_id])
        return AgentInputs(
            inputs, self._active[agent_id].copy(), self._episode_starts[agent_id].copy(), self._inbox_present(agent_id)
        )

    def _inbox_present(self, agent_id: str) -> np.ndarray | None:
        return self.router.inbox_present(agent_id) if self.comm_dim > 0 else None

    # ----------------------------------------------------------------- rollout
    def _decide(self, agent_id: str, inputs: AgentInputs) -> AgentDecision:
        agent = self.agents[agent_id]
        with th.no_grad():
            obs_tensor = obs_as_tensor(inputs.inputs, agent.device)
            try:
                outputs = agent.policy.forward_with_messages(obs_tensor)
            except ValueError as error:  # e.g. torch's check of NaN distribution parameters
                raise ValueError(f"the policy of agent {agent_id!r} failed on its input: {error}") from error
            actions, values, log_probs, messages, comm_values, comm_log_probs = outputs
        sent = None if messages is None else th.tanh(messages).cpu().numpy()
        return AgentDecision(actions.cpu().numpy(), values, log_probs, messages, comm_values, comm_log_probs, sent)

    @staticmethod
    def _env_action(action_space: spaces.Space, action: np.ndarray) -> Any:
        if isinstance(action_space, spaces.Discrete):
            return int(action)
        if isinstance(action_space, spaces.Box):
            return np.clip(action, action_space.low, action_space.high)
        return action

    def _step_envs(self, decisions: dict[str, AgentDecision]) -> dict[str, dict[str, np.ndarray]]:
        """Step every env copy with the present agents' actions; per agent: reward, life end, truncation, next obs."""
        out = {
            agent_id: {
                "rewards": np.zeros(self.n_envs, dtype=np.float32),
                "ended": np.zeros(self.n_envs, dtype=bool),
                "bootstrap": np.zeros(self.n_envs, dtype=bool),
                "next_present": np.zeros(self.n_envs, dtype=bool),
                "next_obs": np.zeros_like(self._obs[agent_id]),
                "success": np.full(self.n_envs, np.nan),
            }
            for agent_id in self.possible_agents
        }
        for env_index, env in enumerate(self.envs):
            self._check_agent_ids(env.agents, "env.agents")
            actions = {
                agent_id: self._env_action(env.action_space(agent_id), decisions[agent_id].actions[env_index])
                for agent_id in env.agents
            }
            observations, rewards, terminations, truncations, infos = env.step(actions)
            self._check_agent_ids(observations, "step()")
            for agent_id in self.possible_agents:
                agent_out = out[agent_id]
                was_active = self._active[agent_id][env_index]
                present = self._is_present(env, agent_id, observations, infos)
                terminated = bool(terminations.get(agent_id, False))
                truncated = bool(truncations.get(agent_id, False))
                if agent_id in observations:
                    agent_out["next_obs"][env_index] = self._agent_observation(agent_id, observations[agent_id])
                info = infos.get(agent_id, {})
                if was_active:
                    # A new life in the same slot (info["new_life"]) ends the previous one without a bootstrap.
                    new_life = bool(info.get("new_life", False))
                    agent_out["rewards"][env_index] = rewards.get(agent_id, 0.0)
                    agent_out["ended"][env_index] = terminated or truncated or not present or new_life
                    # Truncated agents leave env.agents; bootstrap them unless their last observation is a dead slot's.
                    observed_alive = agent_id in observations and bool(info.get("alive", True))
                    agent_out["bootstrap"][env_index] = truncated and not terminated and observed_alive and not new_life
                    success = info.get("is_success", info.get("success"))
                    if success is not None:
                        agent_out["success"][env_index] = float(success)
                agent_out["next_present"][env_index] = present
        return out

    def _bootstrap_truncated(
        self, agent_id: str, agent: CommA2C, step: dict[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Env and comm rewards with ``gamma * V(terminal input)`` added where the agent was truncated."""
        rewards = step["rewards"].copy()
        comm_rewards = agent.r_env_weight * step["rewards"]
        if step["bootstrap"].any():
            terminal = self._latest_inputs(agent_id, step["next_obs"])
            if self.window > 1:
                terminal = self._windows[agent_id].peek(terminal, new_life=np.zeros(self.n_envs))
            with th.no_grad():
                values, comm_values = agent.policy.predict_all_values(obs_as_tensor(terminal, agent.device))
            mask = step["bootstrap"]
            rewards[mask] += agent.gamma * values.cpu().numpy().flatten()[mask]
            if comm_values is not None:
                comm_rewards[mask] += agent.gamma * comm_values.cpu().numpy().flatten()[mask]
        return rewards, comm_rewards

    def _record_episodes(self, agent_id: str, agent: CommA2C, step: dict[str, np.ndarray], was_active: np.ndarray) -> None:
        """Monitor-style ``info["episode"]`` for every finished life, so SB3's ``rollout/ep_rew_mean`` works."""
        self._episode_return[agent_id] += step["rewards"] * was_active
        self._episode_length[agent_id] += was_active
        infos: list[dict[str, Any]] = [{} for _ in range(self.n_envs)]
        for env_index in np.flatnonzero(step["ended"]):
            infos[env_index]["episode"] = {
                "r": float(self._episode_return[agent_id][env_index]),
                "l": int(self._episode_length[agent_id][env_index]),
                "t": round(time.time() - self._start_time, 6),
            }
            if not np.isnan(step["success"][env_index]):
                infos[env_index]["is_success"] = bool(step["success"][env_index])
            self._episode_return[agent_id][env_index] = 0.0
            self._episode_length[agent_id][env_index] = 0
        agent._update_info_buffer(infos, step["ended"])

    def _store_step(self, agent_id: str, inputs: AgentInputs, decision: AgentDecision, step: dict[str, np.ndarray]) -> None:
        agent = self.agents[agent_id]
        rewards, comm_rewards = self._bootstrap_truncated(agent_id, agent, step)
        actions = decision.actions
        if isinstance(agent.action_space, spaces.Discrete):
            actions = actions.reshape(-1, 1)
        # Absent steps are stored with zero values so that their advantages are exactly zero (they are masked too).
        active = th.as_tensor(inputs.active, dtype=th.float32, device=agent.device).reshape(-1, 1)
        agent.rollout_buffer.add(
            inputs.inputs,
            actions,
            rewards,
            inputs.episode_starts,
            decision.values * active,
            decision.log_probs,
            active=inputs.active.astype(np.float32),
            comm_reward=comm_rewards,
            message=decision.messages,
            comm_value=None if decision.comm_values is None else decision.comm_values * active,
            comm_log_prob=decision.comm_log_probs,
            inbox_present=inputs.inbox_present,
        )
        self._record_episodes(agent_id, agent, step, inputs.active)
        self._obs[agent_id] = np.where(
            step["next_present"].reshape(-1, *([1] * (step["next_obs"].ndim - 1))), step["next_obs"], 0
        ).astype(self._obs[agent_id].dtype)
        self._episode_starts[agent_id] = (step["ended"] | ~inputs.active).astype(np.float32)
        self._active[agent_id] = step["next_present"]

    def _reset_finished_envs(self) -> None:
        for env_index, env in enumerate(self.envs):
            if not env.agents:
                self._record_team_episode(env_index)
                self._reset_env(env_index)

    def _record_team_episode(self, env_index: int) -> None:
        self.ep_info_buffer.append({"r": float(self._team_return[env_index]), "l": int(self._team_length[env_index])})
        self._team_return[env_index] = 0.0
        self._team_length[env_index] = 0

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

        for _ in range(self.n_steps):
            inputs = {agent_id: self._agent_inputs(agent_id) for agent_id in self.possible_agents}
            decisions = {agent_id: self._decide(agent_id, inputs[agent_id]) for agent_id in self.possible_agents}
            steps = self._step_envs(decisions)
            for agent_id, decision in decisions.items():
                if decision.sent is not None:
                    self.router.post(agent_id, decision.sent, inputs[agent_id].active)
            for agent_id in self.possible_agents:
                self._store_step(agent_id, inputs[agent_id], decisions[agent_id], steps[agent_id])
                self._team_return += steps[agent_id]["rewards"]
            self._team_length += 1
            self._reset_finished_envs()
            self.num_timesteps += self.n_envs
            for agent in self.agents.values():
                agent.num_timesteps += self.n_envs
            callback.update_locals({"steps": steps, "decisions": decisions})
            keep_going = [agent_callbacks[agent_id].on_step() for agent_id in self.possible_agents] + [callback.on_step()]
            if not all(keep_going):
                return False

        for agent_id, agent in self.agents.items():
            final = self._agent_inputs_peek(agent_id)
            with th.no_grad():
                values, comm_values = agent.policy.predict_all_values(obs_as_tensor(final, agent.device))
            buffer = agent.rollout_buffer
            buffer.set_final_observation(final, self._inbox_present(agent_id))
            buffer.compute_returns_and_advantage(values, self._episode_starts[agent_id], comm_values)
            agent_callbacks[agent_id].on_rollout_end()
        callback.on_rollout_end()
        return True

    def _agent_inputs_peek(self, agent_id: str) -> dict[str, np.ndarray]:
        """The next input of an agent without advancing its window (the window resets on a new life)."""
        inputs = self._latest_inputs(agent_id, self._obs[agent_id])
        if self.window == 1:
            return inputs
        return self._windows[agent_id].peek(inputs, new_life=self._episode_starts[agent_id])

    # ------------------------------------------------------------------- learn
    def _init_callback(self, callback: MaybeCallback) -> BaseCallback:
        if isinstance(callback, list):
            callback = CallbackList(callback)
        elif callback is None:
            callback = CallbackList([])
        elif not isinstance(callback, BaseCallback):
            callback = ConvertCallback(callback)
        callback.init_callback(self)  # type: ignore[arg-type]
        return callback

    def learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "FDMARL",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> "FDMARL":
        """
        Train every agent for ``total_timesteps`` env steps (summed over env copies, as in SB3).

        :param callback: team callback(s): SB3 ``BaseCallback`` objects whose ``model`` is this team
        :param log_interval: dump every agent's logs every ``log_interval`` rollouts
        :param tb_log_name: TensorBoard run name; each agent logs to ``<tb_log_name>_<agent_id>``
        :param reset_num_timesteps: start counting from 0 (False continues a loaded or earlier run)
        :param progress_bar: show SB3's progress bar (tqdm + rich)
        """
        self._start_time = time.time()
        if reset_num_timesteps:
            self.num_timesteps = 0
        else:
            total_timesteps += self.num_timesteps
        agent_callbacks: dict[str, BaseCallback] = {}
        for index, (agent_id, agent) in enumerate(self.agents.items()):
            agent.num_timesteps = self.num_timesteps
            _, agent_callbacks[agent_id] = agent._setup_learn(
                total_timesteps - self.num_timesteps,
                CallbackList([InfluenceRewardCallback()]),
                reset_num_timesteps=reset_num_timesteps,
                tb_log_name=f"{tb_log_name}_{agent_id}",
                progress_bar=progress_bar and index == 0,
            )
        team_callback = self._init_callback(callback)
        if reset_num_timesteps or not self._state_ready:
            self._reset_state()
        for agent_callback in agent_callbacks.values():
            agent_callback.on_training_start(locals(), globals())
        team_callback.on_training_start(locals(), globals())

        iteration = 0
        while self.num_timesteps < total_timesteps:
            if not self.collect_rollouts(agent_callbacks, team_callback):
                break
            iteration += 1
            for agent in self.agents.values():
                agent._update_current_progress_remaining(agent.num_timesteps, total_timesteps)
                if log_interval is not None and iteration % log_interval == 0:
                    agent.dump_logs(iteration)
                agent.train()

        for agent_callback in agent_callbacks.values():
            agent_callback.on_training_end()
        team_callback.on_training_end()
        return self

    def get_env(self) -> None:
        """Team callbacks get no VecEnv: the team steps PettingZoo envs (``team.envs``)."""
        return None

    def get_vec_normalize_env(self) -> None:
        return None

    def set_logger(self, logger: Logger) -> None:
        """Logger of team-level metrics (team callbacks write here); each agent keeps its own logger."""
        self.logger = logger

    # --------------------------------------------------------------- inference
    def predict(
        self,
        observations: dict[str, np.ndarray],
        inbox: dict[str, np.ndarray] | None = None,
        deterministic: bool = False,
        episode_start: bool = False,
    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """
        Actions and messages of the agents present in ``observations`` (one env, not batched).

        :param observations: ``{agent_id: observation}`` of the agents that act now
        :param inbox: ``{sender_id: message}`` sent at the previous step (missing senders count as silent);
            ``None`` at the first step of an episode
        :param deterministic: use the modes of the action and message distributions
        :param episode_start: True at the first step of an episode (empties LSTM windows)
        :return: ``({agent_id: env action}, {agent_id: message to deliver at the next step})``
        """
        self._check_agent_ids(observations, "predict() observations")
        self._check_agent_ids(inbox or {}, "predict() inbox")
        router = MessageRouter(self.possible_agents, self.comm_dim, 1)
        for sender, received in (inbox or {}).items():
            router.post(sender, np.asarray(received).reshape(1, -1), np.array([True]))
        if episode_start or not hasattr(self, "_predict_windows"):
            self._predict_windows: dict[str, InputWindow] = {}
        for absent in set(self._predict_windows) - set(observations):  # a returning agent starts a new life
            del self._predict_windows[absent]
        actions: dict[str, Any] = {}
        messages: dict[str, np.ndarray] = {}
        for agent_id, observation in observations.items():
            agent = self.agents[agent_id]
            inputs: dict[str, np.ndarray] = {OBS_KEY: self._agent_observation(agent_id, observation)[None]}
            if self.comm_dim > 0:
                inputs[INBOX_KEY] = router.inbox(agent_id)
            if self.window > 1:
                if agent_id not in self._predict_windows:
                    self._predict_windows[agent_id] = InputWindow(self.agent_spaces(agent_id, window=1)[0], self.window, 1)
                inputs = self._predict_windows[agent_id].push(inputs, np.zeros(1))
            action, message = agent.policy.predict_with_message(inputs, deterministic=deterministic)
            actions[agent_id] = self._env_action(agent.action_space, action[0])
            if message is not None:
                messages[agent_id] = message[0]
        return actions, messages

    # -------------------------------------------------------------- save/load
    def save(self, path: str | os.PathLike) -> None:
        """Save the team as a folder: one ordinary SB3 zip per agent plus ``manifest.json``."""
        os.makedirs(path, exist_ok=True)
        agent_files = {}
        for agent_id, agent in self.agents.items():
            agent_files[agent_id] = f"{agent_id}.zip"
            agent.save(os.path.join(path, agent_files[agent_id]))
        manifest = {
            "format": MANIFEST_FORMAT,
            "sb3_fdmarl_version": sb3_fdmarl.__version__,
            "policy": self.policy if isinstance(self.policy, str) else f"{self.policy.__module__}.{self.policy.__qualname__}",
            "possible_agents": self.possible_agents,
            "agent_files": agent_files,
            "comm_dim": self.comm_dim,
            "window": self.window,
            "n_envs": self.n_envs,
            "num_timesteps": self.num_timesteps,
            "seed": self.seed,
            "observation_spaces": {agent_id: repr(agent.observation_space) for agent_id, agent in self.agents.items()},
            "action_spaces": {agent_id: repr(agent.action_space) for agent_id, agent in self.agents.items()},
        }
        with open(os.path.join(path, MANIFEST_FILE), "w") as file:
            json.dump(manifest, file, indent=2)

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        env_fn: EnvFn,
        n_envs: int | None = None,
        device: th.device | str = "cpu",
        tensorboard_log: str | None = None,
        verbose: int = 0,
    ) -> "FDMARL":
        """
        Load a team saved by :meth:`save` onto ``env_fn``'s environment.

        :raises ValueError: when the env's agents or spaces do not match the saved ones
        """
        manifest_path = os.path.join(path, MANIFEST_FILE)
        if not os.path.isfile(manifest_path):
            raise ValueError(f"{path!s} is not an FD-MARL team folder: {MANIFEST_FILE} is missing")
        with open(manifest_path) as file:
            manifest = json.load(file)
        if manifest.get("format") != MANIFEST_FORMAT:
            raise ValueError(
                f"unsupported team format {manifest.get('format')!r} in {manifest_path}; expected {MANIFEST_FORMAT!r}"
            )
        policy = manifest["policy"]
        if policy not in CommA2C.policy_aliases:
            raise ValueError(f"team saved with custom policy {policy!r}: load its agents with CommA2C.load instead")
        team = cls(
            policy,
            env_fn,
            n_envs=n_envs or manifest["n_envs"],
            comm_dim=manifest["comm_dim"],
            seed=manifest["seed"],
            verbose=verbose,
            tensorboard_log=tensorboard_log,
            device=device,
            policy_kwargs={"window": manifest["window"]},
            _init_setup_model=False,
        )
        if team.possible_agents != manifest["possible_agents"]:
            raise ValueError(
                f"the env's agents {team.possible_agents} do not match the saved team's agents {manifest['possible_agents']}"
            )
        for agent_id in team.possible_agents:
            observation_space, action_space = team.agent_spaces(agent_id)
            try:
                team.agents[agent_id] = CommA2C.load(
                    os.path.join(path, manifest["agent_files"][agent_id]),
                    env=AgentSpaceVecEnv(observation_space, action_space, team.n_envs),
                    device=device,
                    tensorboard_log=tensorboard_log,
                    verbose=verbose,
                )
            except ValueError as error:
                raise ValueError(f"cannot load agent {agent_id!r} onto this env: {error}") from error
        team._check_agents()
        team.influence_coef = team.agents[team.possible_agents[0]].influence_coef  # each agent keeps its own settings
        team.num_timesteps = manifest["num_timesteps"]
        return team
