"""
The jitted SMAX functions that the per-copy SMAX env (:mod:`~sb3_fdmarl.envs.smax.v0`) and its batched stepping
(:mod:`~sb3_fdmarl.envs.smax.batched`) share, one compilation per scenario and rules (:func:`smax_core`), the scenario
names, the PRNG key an episode stream starts from, and :class:`SmaxCopy`, what the batched stepping reads on an env
copy.

Needs the optional extra ``smax`` (``pip install "sb3_fdmarl[smax]"``: jaxmarl, jax).
"""

from __future__ import annotations

from functools import partial
from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces

try:
    import jax
    import jax.numpy as jnp
    from jaxmarl import make as make_jaxmarl
    from jaxmarl.environments.smax import map_name_to_scenario
    from jaxmarl.environments.smax.smax_env import MAP_NAME_TO_SCENARIO
except ImportError as error:  # pragma: no cover - exercised by the missing-extra test in a subprocess
    raise ImportError(f'the SMAX envs need jaxmarl ({error}); install the extra: pip install "sb3_fdmarl[smax]"') from error

PAPER_SCENARIOS = ("3m", "2s3z", "5m_vs_6m", "3s5z_vs_3s6z")
NO_SMAX_COUNTERPART = ("2c_vs_64zg",)


class SmaxCore:
    """
    The jitted SMAX functions one scenario needs, on arrays: ``reset(key)`` and ``step(key, state, actions,
    max_steps)``, plus their vmapped, auto-resetting batch version ``batch_step`` (outputs in the layout of a
    :class:`~sb3_fdmarl.envs.batched.BatchedStep`). Shared by the per-copy env and
    the batch. The time limit is an argument (SMAX's own is set out of reach), so one compilation serves them all.
    Their ``alive`` outputs are the acting slots: every ally while the battle lasts with ``dead_allies_stay``.

    :param scenario: an SMAX map name
    :param dead_allies_stay: dead allies keep their slot and the team's reward (see the module docstring)
    :param walls_cause_death: SMAX kills a unit that touches the map's edge (its default); ``False`` stops it there
    :param timeout_terminates: the time limit ends the battle as a termination instead of a truncation
    """

    def __init__(
        self,
        scenario: str,
        dead_allies_stay: bool = True,
        walls_cause_death: bool = True,
        timeout_terminates: bool = False,
    ):
        self.dead_allies_stay, self.timeout_terminates = dead_allies_stay, timeout_terminates
        self.env = make_jaxmarl(
            "HeuristicEnemySMAX",
            scenario=map_name_to_scenario(scenario),
            max_steps=2**30,
            walls_cause_death=walls_cause_death,
        )
        self.agents: list[str] = list(self.env.agents)
        self.n_allies = len(self.agents)
        self.reset = jax.jit(self._reset)
        self.step = jax.jit(self._step)
        self.batch_reset = jax.jit(jax.vmap(self._reset))
        self.batch_step = jax.jit(self._batch_step)

    def _arrays(self, state: Any, obs: dict[str, Any]) -> tuple[Any, Any, Any]:
        alive = state.state.unit_alive[: self.n_allies]
        observations = jnp.stack([obs[agent] for agent in self.agents]) * alive[:, None]
        avail = self.env.get_avail_actions(state)
        masks = jnp.stack([avail[agent] for agent in self.agents]).astype(jnp.uint8)
        return observations, masks, self._acting(alive)

    def _acting(self, alive: Any) -> Any:
        return jnp.ones_like(alive) if self.dead_allies_stay else alive

    def _reset(self, key: Any) -> tuple[Any, ...]:
        key, reset_key = jax.random.split(key)
        obs, state = self.env.reset(reset_key)
        observations, masks, alive = self._arrays(state, obs)
        return key, state, observations, masks, alive

    def _step(self, key: Any, state: Any, actions: Any, max_steps: Any) -> tuple[Any, ...]:
        key, step_key = jax.random.split(key)
        was_acting = self._acting(state.state.unit_alive[: self.n_allies])
        obs, state, rewards, _, _ = self.env.step_env(step_key, state, dict(zip(self.agents, actions, strict=True)))
        observations, masks, alive = self._arrays(state, obs)
        rewards = jnp.stack([rewards[agent] for agent in self.agents]) * was_acting
        allies_dead = ~jnp.any(state.state.unit_alive[: self.n_allies])
        enemies_dead = ~jnp.any(state.state.unit_alive[self.n_allies :])
        decided = allies_dead | enemies_dead
        timed_out = (state.state.step >= max_steps) & ~decided
        if self.timeout_terminates:
            decided, timed_out = decided | timed_out, jnp.zeros_like(timed_out)
        return key, state, observations, masks, alive, rewards, decided, timed_out, enemies_dead

    def _reset_ended(self, ended: Any, stepped: tuple[Any, ...]) -> tuple[Any, ...]:
        """
        ``stepped`` (keys, states, observations, masks, alive of every copy) with the copies that ``ended`` replaced
        by their reset from their own key, as :meth:`.SmaxEnv.reset` after :meth:`.SmaxEnv.step`. Only those copies are
        reset, gathered by index, while at most :func:`reset_slots` ended in this step; all copies otherwise.
        """
        n_envs = ended.shape[0]
        slots = reset_slots(n_envs)

        def reset_all() -> tuple[Any, ...]:
            fresh = jax.vmap(self._reset)(stepped[0])
            pick = partial(jax.tree.map, lambda new, old: jnp.where(ended.reshape((-1,) + (1,) * (old.ndim - 1)), new, old))
            return pick(fresh, stepped)

        def reset_some() -> tuple[Any, ...]:
            index = jnp.nonzero(ended, size=slots, fill_value=n_envs)[0]  # n_envs: no copy, dropped below
            fresh = jax.vmap(self._reset)(jnp.take(stepped[0], index, axis=0, mode="clip"))
            return jax.tree.map(lambda old, new: old.at[index].set(new, mode="drop"), stepped, fresh)

        return jax.lax.cond(ended.sum() <= slots, reset_some, reset_all)

    def _batch_step(self, keys: Any, states: Any, actions: Any, max_steps: Any) -> tuple[Any, Any, tuple[Any, ...]]:
        """
        :meth:`_step` of every copy and the reset of those that ended, with the outputs already in the layout of a
        :class:`~sb3_fdmarl.envs.batched.BatchedStep` (so that NumPy only copies them out): ``(keys, states,
        (observations, present, rewards, decided, timed_out, step_present, observed_alive, success,
        terminal_observations, ended, action_masks))``, agents first in the ``(n_agents, n_envs)`` arrays.
        """
        step = jax.vmap(self._step, in_axes=(0, 0, 0, None))
        stepped = step(keys, states, actions, max_steps)
        step_obs, step_alive, rewards, decided, timed_out, won = stepped[2], *stepped[4:]
        ended = decided | timed_out
        next_key, next_state, next_obs, next_masks, next_alive = self._reset_ended(ended, stepped[:5])
        step_present = step_alive.T & ~ended
        present = jnp.where(ended, next_alive.T, step_present)
        observations = jnp.where(ended[:, None, None], next_obs, step_obs * step_present.T[..., None])
        masks = (next_masks > 0) | ~present.T[..., None]  # all available where the agent is absent, as ParallelEnvCopies
        success = jnp.where(ended, won.astype(jnp.float32), jnp.nan)
        arrays = (observations, present, rewards.T, decided, timed_out, step_present, step_alive.T, success, step_obs, ended)
        return next_key, next_state, (*arrays, masks)


def reset_slots(n_envs: int) -> int:
    """How many ended copies :meth:`SmaxCore.batch_step` resets by index (more ended at once: all copies are reset)."""
    return max(1, n_envs // 8)


def prng_key(seed: int | None) -> Any:
    """The PRNG key an episode stream starts from: ``PRNGKey(seed)``, from fresh OS entropy when ``seed`` is None."""
    return jax.random.PRNGKey(int(np.random.SeedSequence().generate_state(1)[0]) if seed is None else int(seed))


_cores: dict[tuple[str, bool, bool, bool], SmaxCore] = {}


def smax_core(
    scenario: str, dead_allies_stay: bool = True, walls_cause_death: bool = True, timeout_terminates: bool = False
) -> SmaxCore:
    """One compiled :class:`SmaxCore` per scenario and setting of the three rules in this process."""
    settings = (scenario, dead_allies_stay, walls_cause_death, timeout_terminates)
    if settings not in _cores:
        _cores[settings] = SmaxCore(*settings)
    return _cores[settings]


def check_scenario(scenario: str) -> None:
    """
    Raise a ``ValueError`` unless ``scenario`` is an SMAX map name (with its own message for a SMAC map that has no
    SMAX counterpart).

    :param scenario: the map name to check
    """
    if scenario in NO_SMAX_COUNTERPART:
        raise ValueError(
            f"scenario {scenario!r} has no SMAX counterpart (SMAX has no colossi); allowed: {sorted(MAP_NAME_TO_SCENARIO)}"
        )
    if scenario not in MAP_NAME_TO_SCENARIO:
        raise ValueError(f"unknown SMAX scenario {scenario!r}; allowed: {sorted(MAP_NAME_TO_SCENARIO)}")


@runtime_checkable
class SmaxCopy(Protocol):
    """
    An SMAX env copy as :class:`~sb3_fdmarl.envs.smax.batched.SmaxBatched` sees it
    (:class:`~sb3_fdmarl.envs.smax.v0.SmaxEnv`): its scenario, rules and compiled :class:`SmaxCore`.
    """

    possible_agents: list[str]
    scenario: str
    max_steps: int
    dead_allies_stay: bool
    walls_cause_death: bool
    timeout_terminates: bool
    core: SmaxCore

    def action_space(self, agent: str) -> spaces.Space: ...
