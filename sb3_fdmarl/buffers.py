"""Rollout buffer of one communicating agent: SB3's Dict rollout buffer plus the message head's data."""

from collections.abc import Generator
from typing import NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictRolloutBuffer
from stable_baselines3.common.type_aliases import TensorDict


class CommRolloutBufferSamples(NamedTuple):
    observations: TensorDict
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    messages: th.Tensor
    old_comm_values: th.Tensor
    old_comm_log_prob: th.Tensor
    comm_advantages: th.Tensor
    comm_returns: th.Tensor
    active: th.Tensor


class StepsWithFinal(NamedTuple):
    """Stored per-step arrays followed by the entry of the step after the rollout: ``(n_steps + 1, n_envs, ...)``."""

    observations: dict[str, np.ndarray]
    episode_starts: np.ndarray
    inbox_present: np.ndarray


def compute_gae(
    rewards: np.ndarray,
    values: np.ndarray,
    episode_starts: np.ndarray,
    last_values: np.ndarray,
    dones: np.ndarray,
    gamma: float,
    gae_lambda: float,
) -> tuple[np.ndarray, np.ndarray]:
    """
    GAE(lambda) advantages and TD(lambda) returns, exactly as SB3's ``RolloutBuffer`` computes them.

    :param rewards: ``(T, n_envs)``
    :param values: ``(T, n_envs)`` value estimates of the stored states
    :param episode_starts: ``(T, n_envs)``, 1 where the stored state begins an episode
    :param last_values: ``(n_envs,)`` value of the state after the last stored step
    :param dones: ``(n_envs,)`` whether the last stored step ended an episode
    :return: advantages and returns, each ``(T, n_envs)`` float32
    """
    n_steps = rewards.shape[0]
    advantages = np.zeros_like(rewards, dtype=np.float32)
    last_gae_lam = np.zeros_like(last_values, dtype=np.float32)
    for step in reversed(range(n_steps)):
        if step == n_steps - 1:
            next_non_terminal = 1.0 - dones.astype(np.float32)
            next_values = last_values
        else:
            next_non_terminal = 1.0 - episode_starts[step + 1]
            next_values = values[step + 1]
        delta = rewards[step] + gamma * next_values * next_non_terminal - values[step]
        last_gae_lam = delta + gamma * gae_lambda * next_non_terminal * last_gae_lam
        advantages[step] = last_gae_lam
    return advantages, (advantages + values).astype(np.float32)


def _as_array(values: th.Tensor | np.ndarray) -> np.ndarray:
    return values.detach().cpu().numpy() if isinstance(values, th.Tensor) else np.asarray(values)


class CommRolloutBuffer(DictRolloutBuffer):
    """
    ``DictRolloutBuffer`` that also stores, per step, the pre-squash message, its log-prob, the comm value,
    the communication reward, the influence reward, the comm returns/advantages, the ``active`` mask (0 where
    the agent was absent: dead or not yet spawned; such steps give no gradient) and which inbox slots held a
    real message.

    :param comm_dim: message length (0: the comm fields stay empty)
    :param n_other_agents: number of inbox slots
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        gae_lambda: float = 1,
        gamma: float = 0.99,
        n_envs: int = 1,
        comm_dim: int = 0,
        n_other_agents: int = 0,
    ):
        self.comm_dim = comm_dim
        self.n_other_agents = n_other_agents
        super().__init__(
            buffer_size, observation_space, action_space, device, gae_lambda=gae_lambda, gamma=gamma, n_envs=n_envs
        )

    def reset(self) -> None:
        shape = (self.buffer_size, self.n_envs)
        self.messages = np.zeros((*shape, self.comm_dim), dtype=np.float32)
        self.comm_log_probs = np.zeros(shape, dtype=np.float32)
        self.comm_values = np.zeros(shape, dtype=np.float32)
        self.comm_rewards = np.zeros(shape, dtype=np.float32)
        self.influence_rewards = np.zeros(shape, dtype=np.float32)
        self.comm_returns = np.zeros(shape, dtype=np.float32)
        self.comm_advantages = np.zeros(shape, dtype=np.float32)
        self.active = np.zeros(shape, dtype=np.float32)
        self.inbox_present = np.zeros((*shape, self.n_other_agents), dtype=np.float32)
        self.final_observations: dict[str, np.ndarray] | None = None
        self.final_inbox_present = np.zeros((self.n_envs, self.n_other_agents), dtype=np.float32)
        self.last_values = np.zeros(self.n_envs, dtype=np.float32)
        self.last_comm_values = np.zeros(self.n_envs, dtype=np.float32)
        self.last_dones = np.zeros(self.n_envs, dtype=np.float32)
        super().reset()

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        episode_start: np.ndarray,
        value: th.Tensor | np.ndarray,
        log_prob: th.Tensor | np.ndarray,
        *,
        active: np.ndarray,
        comm_reward: np.ndarray | None = None,
        message: th.Tensor | np.ndarray | None = None,
        comm_value: th.Tensor | np.ndarray | None = None,
        comm_log_prob: th.Tensor | np.ndarray | None = None,
        inbox_present: np.ndarray | None = None,
    ) -> None:
        """
        Add one step; the keyword-only comm fields are required when ``comm_dim > 0``.

        :param active: ``(n_envs,)``, 1 where the agent was present and acted
        :param comm_reward: ``(n_envs,)`` the env part of the communication reward (influence comes later)
        :param message: ``(n_envs, comm_dim)`` pre-squash messages
        :param inbox_present: ``(n_envs, n_other_agents)``, 1 for inbox slots holding a real message
        """
        pos = self.pos
        self.active[pos] = active
        if self.comm_dim > 0:
            assert message is not None and comm_value is not None and comm_log_prob is not None and comm_reward is not None
            self.messages[pos] = _as_array(message).reshape(self.n_envs, self.comm_dim)
            self.comm_values[pos] = _as_array(comm_value).flatten()
            self.comm_log_probs[pos] = _as_array(comm_log_prob).flatten()
            self.comm_rewards[pos] = comm_reward
        if self.n_other_agents > 0 and inbox_present is not None:
            self.inbox_present[pos] = inbox_present
        # SB3's DictRolloutBuffer.add without its copies (this runs once per agent and env step)
        for key, observations in self.observations.items():
            observations[pos] = np.reshape(obs[key], (self.n_envs, *self.obs_shape[key]))
        self.actions[pos] = np.reshape(action, (self.n_envs, self.action_dim))
        self.rewards[pos] = reward
        self.episode_starts[pos] = episode_start
        self.values[pos] = _as_array(value).reshape(self.n_envs)
        self.log_probs[pos] = _as_array(log_prob).reshape(self.n_envs)
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True

    def set_final_observation(self, obs: dict[str, np.ndarray], inbox_present: np.ndarray | None = None) -> None:
        """Keep the inputs that follow the last stored step (the influence of that step needs them)."""
        self.final_observations = {key: np.array(value) for key, value in obs.items()}
        if inbox_present is not None:
            self.final_inbox_present = np.array(inbox_present, dtype=np.float32)

    def with_final(self) -> StepsWithFinal:
        """Inputs, episode starts and inbox flags including those that follow the last stored step."""
        assert self.final_observations is not None, "set_final_observation() must be called first"
        return StepsWithFinal(
            observations={
                key: np.concatenate([obs, self.final_observations[key][None]]) for key, obs in self.observations.items()
            },
            episode_starts=np.concatenate([self.episode_starts, self.last_dones[None]]),
            inbox_present=np.concatenate([self.inbox_present, self.final_inbox_present[None]]),
        )

    def compute_returns_and_advantage(  # type: ignore[override]
        self, last_values: th.Tensor, dones: np.ndarray, last_comm_values: th.Tensor | None = None
    ) -> None:
        """GAE for the env head and, with a channel, for the comm head."""
        self.set_last_values(_as_array(last_values), dones, None if last_comm_values is None else _as_array(last_comm_values))
        compute_returns_of_buffers([self])

    def set_last_values(self, last_values: np.ndarray, dones: np.ndarray, last_comm_values: np.ndarray | None) -> None:
        """Keep the values of the state after the last stored step and its done flags (the GAE's bootstrap)."""
        self.last_values = np.asarray(last_values, dtype=np.float32).reshape(self.n_envs)
        self.last_dones = np.asarray(dones, dtype=np.float32)
        if self.comm_dim > 0:
            assert last_comm_values is not None
            self.last_comm_values = np.asarray(last_comm_values, dtype=np.float32).reshape(self.n_envs)

    def compute_comm_returns_and_advantage(self) -> None:
        """(Re)compute the comm head's returns and advantages only, e.g. after influence was added."""
        self.comm_advantages, self.comm_returns = compute_gae(
            self.comm_rewards,
            self.comm_values,
            self.episode_starts,
            self.last_comm_values,
            self.last_dones,
            self.gamma,
            self.gae_lambda,
        )

    def get(self, batch_size: int | None = None) -> Generator[CommRolloutBufferSamples, None, None]:  # type: ignore[override]
        assert self.full, "the rollout buffer must be full before sampling"
        indices = np.random.permutation(self.buffer_size * self.n_envs)
        if not self.generator_ready:
            for key, obs in self.observations.items():
                self.observations[key] = self.swap_and_flatten(obs)
            for name in (
                "actions",
                "values",
                "log_probs",
                "advantages",
                "returns",
                "messages",
                "comm_values",
                "comm_log_probs",
                "comm_advantages",
                "comm_returns",
                "active",
            ):
                self.__dict__[name] = self.swap_and_flatten(self.__dict__[name])
            self.generator_ready = True
        if batch_size is None:
            batch_size = self.buffer_size * self.n_envs
        start_idx = 0
        while start_idx < self.buffer_size * self.n_envs:
            yield self._get_samples(indices[start_idx : start_idx + batch_size])
            start_idx += batch_size

    def _get_samples(self, batch_inds: np.ndarray, env: None = None) -> CommRolloutBufferSamples:  # type: ignore[override]
        return CommRolloutBufferSamples(
            observations={key: self.to_torch(obs[batch_inds]) for key, obs in self.observations.items()},
            actions=self.to_torch(self.actions[batch_inds].astype(np.float32, copy=False)),
            old_values=self.to_torch(self.values[batch_inds].flatten()),
            old_log_prob=self.to_torch(self.log_probs[batch_inds].flatten()),
            advantages=self.to_torch(self.advantages[batch_inds].flatten()),
            returns=self.to_torch(self.returns[batch_inds].flatten()),
            messages=self.to_torch(self.messages[batch_inds]),
            old_comm_values=self.to_torch(self.comm_values[batch_inds].flatten()),
            old_comm_log_prob=self.to_torch(self.comm_log_probs[batch_inds].flatten()),
            comm_advantages=self.to_torch(self.comm_advantages[batch_inds].flatten()),
            comm_returns=self.to_torch(self.comm_returns[batch_inds].flatten()),
            active=self.to_torch(self.active[batch_inds].flatten()),
        )


def compute_returns_of_buffers(buffers: list[CommRolloutBuffer]) -> None:
    """
    Every buffer's GAE for the env head and, with a channel, the comm head, after :meth:`CommRolloutBuffer.set_last_values`:
    as :meth:`CommRolloutBuffer.compute_returns_and_advantage` of each, in one :func:`compute_gae` call per
    ``(gamma, gae_lambda, n_steps)`` (the arithmetic is elementwise, so the results are the same to the bit). Each
    buffer gets arrays of its own (copies, not views on the stacked ones).
    """
    heads: dict[tuple[float, float, int], list[tuple[CommRolloutBuffer, tuple[str, ...]]]] = {}
    for buffer in buffers:
        members = heads.setdefault((buffer.gamma, buffer.gae_lambda, buffer.buffer_size), [])
        members.append((buffer, _ENV_HEAD))
        if buffer.comm_dim > 0:
            members.append((buffer, _COMM_HEAD))
    for (gamma, gae_lambda, _), members in heads.items():
        rewards, values, last_values = (
            np.stack([getattr(buffer, names[field]) for buffer, names in members], axis=axis)
            for field, axis in ((0, 1), (1, 1), (2, 0))  # (T, K, n_envs), (T, K, n_envs), (K, n_envs)
        )
        starts = np.stack([buffer.episode_starts for buffer, _ in members], axis=1)
        dones = np.stack([buffer.last_dones for buffer, _ in members])
        advantages, returns = compute_gae(rewards, values, starts, last_values, dones, gamma, gae_lambda)
        for k, (buffer, names) in enumerate(members):
            setattr(buffer, names[3], advantages[:, k].copy())
            setattr(buffer, names[4], returns[:, k].copy())


_ENV_HEAD = ("rewards", "values", "last_values", "advantages", "returns")
_COMM_HEAD = ("comm_rewards", "comm_values", "last_comm_values", "comm_advantages", "comm_returns")
