"""Batched stepping of ``n_envs`` copies of a PettingZoo parallel env: arrays in, arrays out, auto-reset.

The team trainer steps every env copy through this interface. :class:`ParallelEnvCopies` loops over ordinary
PettingZoo ``ParallelEnv`` copies (any env: mpe2, wrapped envs, ...); an env class of ours may offer a native
implementation that steps all copies in one NumPy call, through a classmethod ``batched(copies)`` returning a
:class:`BatchedParallelEnv`. A native implementation must give the trajectory the copies would give under
the same seeds, step by step (tests compare it with :class:`ParallelEnvCopies`).

The per-copy env objects stay the source of truth for settings that user code changes on them
(``team.envs[i].unwrapped.set_training_progress(...)``, arrival rates, curriculum counters): a native
implementation reads those settings from the copies (and keeps their counters up to date).

Per-agent arrays are stacked along ``possible_agents``: shape ``(n_agents, n_envs)``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sb3_fdmarl.envs.aec_parallel_step import parallel_step_function


class BatchedReset(NamedTuple):
    observations: dict[str, np.ndarray]
    """per agent, ``(n_envs, *obs_shape)``; zeros where the agent is absent"""
    present: np.ndarray
    """``(n_agents, n_envs)`` bool: the agent acts at this observation (in ``env.agents``, observed, alive)"""
    action_masks: dict[str, np.ndarray] | None = None
    """per agent whose env reports ``infos[agent]["action_mask"]``, ``(n_envs, n_actions)`` bool, 1 = available
    (all ones where the agent is absent); ``None`` when no agent has masks"""


class BatchedStep(NamedTuple):
    observations: dict[str, np.ndarray]
    """per agent, ``(n_envs, *obs_shape)``, the next input: for copies whose episode ended, the first observation
    of the new episode (auto-reset); zeros where the agent is absent"""
    present: np.ndarray
    """``(n_agents, n_envs)`` bool: the agent acts at ``observations`` (after the auto-reset where there was one)"""
    rewards: np.ndarray
    """``(n_agents, n_envs)`` float32, 0 where the env gave no reward"""
    terminated: np.ndarray
    """``(n_agents, n_envs)`` bool"""
    truncated: np.ndarray
    """``(n_agents, n_envs)`` bool"""
    step_present: np.ndarray
    """``(n_agents, n_envs)`` bool: the agent would act at the step's own observation (before any auto-reset)"""
    observed_alive: np.ndarray
    """``(n_agents, n_envs)`` bool: the step returned an observation of the agent and its info does not say
    ``alive=False`` (a truncated agent is bootstrapped from that observation only then)"""
    new_life: np.ndarray
    """``(n_agents, n_envs)`` bool: ``info["new_life"]``, a new agent lives in this slot from this step on"""
    success: np.ndarray
    """``(n_agents, n_envs)`` float64: ``info["is_success"]`` or ``info["success"]``, NaN where not reported"""
    terminal_observations: dict[str, np.ndarray]
    """per agent, ``(n_envs, *obs_shape)``, the step's own observation (before any auto-reset); zeros where the step
    returned none"""
    episode_ended: np.ndarray
    """``(n_envs,)`` bool: copies whose episode ended at this step (no agent left) and that were reset"""
    action_masks: dict[str, np.ndarray] | None = None
    """as :attr:`BatchedReset.action_masks`, for ``observations`` (after the auto-reset where there was one)"""


class BatchedParallelEnv(ABC):
    """
    ``n_envs`` copies of one PettingZoo parallel env, stepped together with auto-reset.

    :param copies: the per-copy ``ParallelEnv`` objects (``team.envs``)
    """

    def __init__(self, copies: Sequence[ParallelEnv]):
        if not copies:
            raise ValueError("a batched env needs at least one env copy")
        self.copies = list(copies)
        self.n_envs = len(self.copies)
        self.possible_agents: list[str] = list(self.copies[0].possible_agents)

    def observation_space(self, agent_id: str) -> spaces.Space:
        return self.copies[0].observation_space(agent_id)

    def action_space(self, agent_id: str) -> spaces.Space:
        return self.copies[0].action_space(agent_id)

    @abstractmethod
    def reset(self, seed: int | None = None) -> BatchedReset:
        """Reset every copy; copy ``i`` is seeded with ``seed + i`` (not reseeded when ``seed`` is None)."""

    @abstractmethod
    def step(self, actions: dict[str, np.ndarray]) -> BatchedStep:
        """
        Step every copy; copies whose episode ends are reset (unseeded).

        :param actions: per agent, ``(n_envs, *action_shape)`` env actions; entries of absent agents are ignored
        """


def check_agent_ids(agent_ids: Any, possible_agents: Sequence[str], where: str, from_env: bool = True) -> None:
    """
    A ``ValueError`` naming the ids of ``agent_ids`` that are not ``possible_agents``.

    :param where: what returned them (``from_env``: an env call) or where the caller passed them
    :param from_env: whether the env returned them (else the caller gave them, e.g. to ``predict``)
    """
    unknown = [agent_id for agent_id in agent_ids if agent_id not in possible_agents]
    if unknown and not from_env:
        raise ValueError(f"{where} names agents {unknown}, which are not in possible_agents {list(possible_agents)}")
    if unknown:
        raise ValueError(
            f"the env returned agents {unknown} from {where}, which are not in possible_agents {list(possible_agents)}; "
            "agents must keep the names declared in possible_agents for the whole episode"
        )


def env_action(action_space: spaces.Space, action: np.ndarray) -> Any:
    """One agent's action as its PettingZoo env takes it (an int for Discrete, clipped for Box)."""
    if isinstance(action_space, spaces.Discrete):
        return int(action)
    if isinstance(action_space, spaces.Box):
        return np.clip(action, action_space.low, action_space.high)
    return action


class ParallelEnvCopies(BatchedParallelEnv):
    """
    The reference :class:`BatchedParallelEnv`: a Python loop over ordinary PettingZoo ``ParallelEnv`` copies, each
    stepped by :func:`~sb3_fdmarl.envs.aec_parallel_step.parallel_step_function` (``env.step``, or its leaner
    equivalent for mpe2 envs).
    """

    def __init__(self, copies: Sequence[ParallelEnv]):
        super().__init__(copies)
        self._obs_shape = {a: tuple(self.observation_space(a).shape or ()) for a in self.possible_agents}
        self._obs_dtype = {a: self.observation_space(a).dtype for a in self.possible_agents}
        self._masks: dict[str, np.ndarray] | None = None
        self._masks_detected = False
        # PettingZoo's API: action_space(agent) returns the same space on every call (its docs ask for a cached one).
        self._action_spaces = [{a: env.action_space(a) for a in self.possible_agents} for env in copies]
        self._step_functions = [parallel_step_function(env) for env in copies]

    def _record_masks(self, index: int, infos: dict, present: np.ndarray) -> None:
        """Keep copy ``index``'s ``infos[agent]["action_mask"]`` (all ones where absent or not reported)."""
        if not self._masks_detected:  # masks are an env property: looked for in the first reset's infos only
            self._masks_detected = True
            masked = [a for a in self.possible_agents if "action_mask" in infos.get(a, {})]
            if not masked:
                return
            n_actions = {a: int(self.action_space(a).n) for a in masked}  # type: ignore[attr-defined]
            self._masks = {a: np.ones((self.n_envs, n_actions[a]), dtype=bool) for a in masked}
        if self._masks is None:
            return
        for slot, agent_id in enumerate(self.possible_agents):
            if agent_id in self._masks:
                mask = infos.get(agent_id, {}).get("action_mask")
                self._masks[agent_id][index] = (
                    np.asarray(mask, dtype=bool) if present[slot, index] and mask is not None else True
                )

    def _current_masks(self) -> dict[str, np.ndarray] | None:
        return None if self._masks is None else {a: mask.copy() for a, mask in self._masks.items()}

    def _check_agent_ids(self, agent_ids: Any, where: str) -> None:
        check_agent_ids(agent_ids, self.possible_agents, where)

    def _zeros(self) -> dict[str, np.ndarray]:
        return {a: np.zeros((self.n_envs, *self._obs_shape[a]), dtype=self._obs_dtype[a]) for a in self.possible_agents}

    @staticmethod
    def _present(agents: Any, agent_id: str, observations: dict, infos: dict) -> bool:
        return agent_id in agents and agent_id in observations and bool(infos.get(agent_id, {}).get("alive", True))

    def _reset_copy(self, index: int, seed: int | None, observations: dict[str, np.ndarray], present: np.ndarray) -> None:
        env = self.copies[index]
        env_obs, infos = env.reset(seed=seed)
        self._check_agent_ids(env_obs, "reset()")
        self._check_agent_ids(env.agents, "env.agents")
        for slot, agent_id in enumerate(self.possible_agents):
            present[slot, index] = self._present(env.agents, agent_id, env_obs, infos)
            observations[agent_id][index] = env_obs[agent_id] if present[slot, index] else 0
        self._record_masks(index, infos, present)

    def reset(self, seed: int | None = None) -> BatchedReset:
        observations = self._zeros()
        present = np.zeros((len(self.possible_agents), self.n_envs), dtype=bool)
        for index in range(self.n_envs):
            self._reset_copy(index, None if seed is None else seed + index, observations, present)
        return BatchedReset(observations, present, self._current_masks())

    def step(self, actions: dict[str, np.ndarray]) -> BatchedStep:
        shape = (len(self.possible_agents), self.n_envs)
        rewards = np.zeros(shape, dtype=np.float32)
        terminated, truncated, step_present, observed_alive, new_life = (np.zeros(shape, dtype=bool) for _ in range(5))
        success = np.full(shape, np.nan)
        terminal = self._zeros()
        episode_ended = np.zeros(self.n_envs, dtype=bool)
        for index, env in enumerate(self.copies):
            acting = env.agents  # read once per step: through PettingZoo's wrappers every read is a chain of lookups
            self._check_agent_ids(acting, "env.agents")
            spaces_of_copy = self._action_spaces[index]
            env_actions = {a: env_action(spaces_of_copy[a], actions[a][index]) for a in acting}
            env_obs, env_rewards, terminations, truncations, infos = self._step_functions[index](env_actions)
            self._check_agent_ids(env_obs, "step()")
            remaining = set(env.agents)
            for slot, agent_id in enumerate(self.possible_agents):
                info = infos.get(agent_id, {})
                observed = agent_id in env_obs
                if observed:
                    terminal[agent_id][index] = env_obs[agent_id]
                rewards[slot, index] = env_rewards.get(agent_id, 0.0)
                terminated[slot, index] = bool(terminations.get(agent_id, False))
                truncated[slot, index] = bool(truncations.get(agent_id, False))
                step_present[slot, index] = self._present(remaining, agent_id, env_obs, infos)
                observed_alive[slot, index] = observed and bool(info.get("alive", True))
                new_life[slot, index] = bool(info.get("new_life", False))
                reported = info.get("is_success", info.get("success"))
                if reported is not None:
                    success[slot, index] = float(reported)
            episode_ended[index] = not remaining
            self._record_masks(index, infos, step_present)
        observations = {
            a: np.where(self._broadcast(step_present[i], terminal[a]), terminal[a], 0)
            for i, a in enumerate(self.possible_agents)
        }
        observations = {a: obs.astype(self._obs_dtype[a], copy=False) for a, obs in observations.items()}
        present = step_present.copy()
        for ended in np.flatnonzero(episode_ended):
            self._reset_copy(int(ended), None, observations, present)
        return BatchedStep(
            observations,
            present,
            rewards,
            terminated,
            truncated,
            step_present,
            observed_alive,
            new_life,
            success,
            terminal,
            episode_ended,
            self._current_masks(),
        )

    @staticmethod
    def _broadcast(mask: np.ndarray, like: np.ndarray) -> np.ndarray:
        return mask.reshape(-1, *([1] * (like.ndim - 1)))


def batches_natively(env_class: type) -> bool:
    """
    Whether ``env_class`` itself sets ``batches_natively = True``: its native ``batched(copies)`` form steps exactly
    this class. The flag is read from the class's own namespace, not inherited, since a subclass may change the rules.

    :param env_class: the class of the env copies
    :return: whether the native batched form may step copies of ``env_class``
    """
    return bool(vars(env_class).get("batches_natively", False))


def batched_env(copies: Sequence[ParallelEnv], native: bool = True) -> BatchedParallelEnv:
    """
    The batched stepping of ``copies``: the env class's own ``batched(copies)`` where it offers one (and
    ``native``), else :class:`ParallelEnvCopies`. Wrapped envs use the loop (a wrapper may change what they return).
    """
    env_class = type(copies[0]) if copies else None
    make_native = getattr(env_class, "batched", None)
    if native and make_native is not None and all(type(env) is env_class for env in copies):
        return make_native(list(copies))
    return ParallelEnvCopies(copies)
