"""Native batched stepping of :class:`~sb3_fdmarl.envs.smax.v0.SmaxEnv` copies: one jitted, vmapped JAX call per
step for every copy (auto-reset inside it), converted to NumPy once per step."""

from collections.abc import Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np

from sb3_fdmarl.envs.batched import BatchedParallelEnv, BatchedReset, BatchedStep, batches_natively
from sb3_fdmarl.envs.smax.core import SmaxCopy, prng_key


class SmaxBatched(BatchedParallelEnv):
    """
    ``n_envs`` SMAX copies of one scenario; gives the trajectories of
    :class:`~sb3_fdmarl.envs.batched.ParallelEnvCopies` over the same copies and seeds (each copy keeps its own
    PRNG key, split exactly as :meth:`.SmaxEnv.reset` and :meth:`.SmaxEnv.step` split it).

    :param copies: SMAX envs of one scenario, ``max_steps`` and rules (``dead_allies_stay``, ``walls_cause_death``,
        ``timeout_terminates``), of ``SmaxEnv`` itself (not a subclass)
    """

    def __init__(self, copies: Sequence[SmaxCopy]):
        super().__init__(copies)
        first = copies[0]
        native = (batches_natively(type(env)) and isinstance(env, SmaxCopy) for env in copies)
        if not all(native) or any(_settings(env) != _settings(first) for env in copies):
            raise ValueError(
                "batched SMAX copies must share one scenario, max_steps, dead_allies_stay, walls_cause_death and "
                "timeout_terminates"
            )
        self.core, self.max_steps = first.core, first.max_steps
        self.n_actions = int(first.action_space(first.possible_agents[0]).n)  # type: ignore[attr-defined]
        self._keys: Any = None
        self._states: Any = None

    def reset(self, seed: int | None = None) -> BatchedReset:
        keys = jnp.stack([prng_key(None if seed is None else seed + index) for index in range(self.n_envs)])
        self._keys, self._states, observations, masks, alive = self.core.batch_reset(keys)
        observations, masks, alive = (np.asarray(array) for array in (observations, masks, alive))
        return BatchedReset(self._per_agent(observations), alive.T.copy(), self._per_agent(masks.astype(bool)))

    def step(self, actions: dict[str, np.ndarray]) -> BatchedStep:
        chosen = np.stack([np.asarray(actions[agent]).reshape(self.n_envs) for agent in self.possible_agents], axis=1)
        if ((chosen < 0) | (chosen >= self.n_actions)).any():
            env_index, slot = np.argwhere((chosen < 0) | (chosen >= self.n_actions))[0]
            raise ValueError(
                f"action of {self.possible_agents[slot]!r} in env copy {env_index} must be in 0..{self.n_actions - 1}, "
                f"got {chosen[env_index, slot]}"
            )
        self._keys, self._states, outputs = self.core.batch_step(
            self._keys, self._states, chosen.astype(np.int32), self.max_steps
        )
        observations, present, rewards, decided, timed_out, step_present, observed_alive, success, step_obs, ended, masks = (
            np.array(array) for array in outputs
        )
        shape = (len(self.possible_agents), self.n_envs)
        return BatchedStep(
            observations=self._per_agent(observations),
            present=present,
            rewards=rewards,
            terminated=np.broadcast_to(decided, shape).copy(),
            truncated=np.broadcast_to(timed_out, shape).copy(),
            step_present=step_present,
            observed_alive=observed_alive,
            new_life=np.zeros(shape, dtype=bool),
            success=np.broadcast_to(success.astype(np.float64), shape).copy(),
            terminal_observations=self._per_agent(step_obs),
            episode_ended=ended,
            action_masks=self._per_agent(masks),
        )

    def _per_agent(self, stacked: np.ndarray) -> dict[str, np.ndarray]:
        """``(n_envs, n_agents, ...)`` arrays as ``{agent: (n_envs, ...)}``."""
        return {agent: np.ascontiguousarray(stacked[:, index]) for index, agent in enumerate(self.possible_agents)}


def _settings(env: SmaxCopy) -> tuple[str, int, bool, bool, bool]:
    return env.scenario, env.max_steps, env.dead_allies_stay, env.walls_cause_death, env.timeout_terminates
