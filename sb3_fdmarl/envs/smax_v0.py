"""
SMAC scenarios through JaxMARL's SMAX (a JAX rewrite of the StarCraft Multi-Agent Challenge), as a PettingZoo
``ParallelEnv``: the allies are the agents, ``HeuristicEnemySMAX``'s scripted enemy is part of the env.

Scenarios: any SMAX map name (``map_name_to_scenario``); the paper's maps 3m, 2s3z, 5m_vs_6m and 3s5z_vs_3s6z are
registered as ``smax-<map>``. The paper's fifth map, 2c_vs_64zg, has **no SMAX counterpart** (SMAX has no colossi).

Per agent: the SMAX unit-list observation (``Box(-1, 1)``), ``Discrete`` actions (4 moves, stop, one attack per
enemy), and ``infos[agent]["action_mask"]`` (int8, 1 = available); ``infos[agent]["unit_alive"]`` says whether its
unit lives. A dead ally sees a zero observation and has only "stop" available until the episode ends. By default
(``dead_allies_stay=True``, JaxMARL's and SMAC's convention: SMAX's agents "still get reward when they are dead to
allow for noble sacrifice") it keeps receiving the team's reward and stays an acting slot (``infos["alive"]`` stays
True), so the advantages of its last actions see how the battle ends; with ``dead_allies_stay=False`` its slot ends
at its death (``infos["alive"] = False``, reward 0: the team trainer's convention for dead slots), which measured on
3m cost most of the win rate (see the README). SMAX kills a unit that touches the map's edge
(``walls_cause_death=True``, its default, kept here); ``walls_cause_death=False`` stops it at the edge instead, as
StarCraft II's map boundaries do. The episode ends when one side is dead (``terminations``) or at
``max_steps`` (``truncations``; ``terminations`` with ``timeout_terminates=True``, as JaxMARL's learners read SMAX's
``dones``); the last infos give ``won`` (every enemy dead) and ``success`` (the same).
Randomness: ``reset(seed)`` starts a ``jax.random.PRNGKey(seed)`` that each reset and step splits, so a copy's
trajectory is a function of its seed. :meth:`SmaxEnv.batched` steps many copies in one jitted, vmapped call.

Needs the optional extra ``smax`` (``pip install "sb3_fdmarl[smax]"``: jaxmarl, jax).
"""

from collections.abc import Sequence
from functools import partial
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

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
        by their reset from their own key, as :meth:`SmaxEnv.reset` after :meth:`SmaxEnv.step`. Only those copies are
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


class SmaxEnv(ParallelEnv):
    """
    One SMAX battle as a PettingZoo ``ParallelEnv`` (see the module docstring).

    :param scenario: an SMAX map name, e.g. ``"3m"`` (the paper's: 3m, 2s3z, 5m_vs_6m, 3s5z_vs_3s6z)
    :param max_steps: episode length limit (SMAX's default 100)
    :param dead_allies_stay: a dead ally keeps its slot and the team's reward until the battle ends (default, as in
        JaxMARL and SMAC); ``False`` ends its slot at its death (see the module docstring)
    :param walls_cause_death: a unit that touches the map's edge dies (SMAX's rule, default); ``False`` stops it at
        the edge, as StarCraft II's map boundaries do
    :param timeout_terminates: the time limit ends a battle as a termination (JaxMARL's learners read SMAX's
        ``dones`` so: nothing is bootstrapped past it) instead of a truncation (default, Gymnasium's reading: SB3-style
        learners bootstrap the value of the last state)
    :param render_mode: not supported (``None``)
    """

    metadata = {"name": "smax_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        scenario: str = "3m",
        max_steps: int = 100,
        dead_allies_stay: bool = True,
        walls_cause_death: bool = True,
        timeout_terminates: bool = False,
        render_mode: str | None = None,
    ):
        if scenario in NO_SMAX_COUNTERPART:
            raise ValueError(
                f"scenario {scenario!r} has no SMAX counterpart (SMAX has no colossi); allowed: {sorted(MAP_NAME_TO_SCENARIO)}"
            )
        if scenario not in MAP_NAME_TO_SCENARIO:
            raise ValueError(f"unknown SMAX scenario {scenario!r}; allowed: {sorted(MAP_NAME_TO_SCENARIO)}")
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
        flags = {
            "dead_allies_stay": dead_allies_stay,
            "walls_cause_death": walls_cause_death,
            "timeout_terminates": timeout_terminates,
        }
        for name, flag in flags.items():
            if not isinstance(flag, bool):
                raise ValueError(f"{name} must be True or False, got {flag!r}")
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r} is not supported by smax_v0: use None")
        self.scenario, self.max_steps, self.render_mode = scenario, int(max_steps), render_mode
        self.dead_allies_stay, self.walls_cause_death = dead_allies_stay, walls_cause_death
        self.timeout_terminates = timeout_terminates
        self.core = smax_core(scenario, dead_allies_stay, walls_cause_death, timeout_terminates)
        self.possible_agents = list(self.core.agents)
        self.agents: list[str] = []
        jax_space = self.core.env.observation_spaces[self.possible_agents[0]]
        self._observation_space = spaces.Box(-1.0, 1.0, tuple(jax_space.shape), dtype=np.float32)
        self._action_space: spaces.Discrete = spaces.Discrete(int(self.core.env.action_spaces[self.possible_agents[0]].n))
        self._key: Any = None
        self._state: Any = None

    def observation_space(self, agent: str) -> spaces.Space:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_space

    def _outputs(self, observations: Any, masks: Any, alive: Any) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        observations, masks, alive = np.asarray(observations, dtype=np.float32), np.asarray(masks), np.asarray(alive)
        obs = {agent: observations[i] for i, agent in enumerate(self.possible_agents)}
        masks = masks.astype(np.int8)  # the dtype gymnasium's Discrete.sample(mask=...) takes
        unit_alive = np.asarray(self._state.state.unit_alive)
        infos = {
            agent: {"alive": bool(alive[i]), "unit_alive": bool(unit_alive[i]), "action_mask": masks[i]}
            for i, agent in enumerate(self.possible_agents)
        }
        return obs, infos

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is not None or self._key is None:
            self._key = prng_key(seed)
        self._key, self._state, observations, masks, alive = self.core.reset(self._key)
        self.agents = list(self.possible_agents)
        return self._outputs(observations, masks, alive)

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise ValueError("step() called after the episode ended; call reset() first")
        stop = self.core.env.num_movement_actions - 1  # type: ignore[attr-defined]  # always available, also to the dead
        chosen = np.array([int(actions.get(agent, stop)) for agent in self.agents])
        self._key, self._state, observations, masks, alive, rewards, decided, timed_out, won = self.core.step(
            self._key, self._state, chosen.astype(np.int32), self.max_steps
        )
        obs, infos = self._outputs(observations, masks, alive)
        rewards_np = np.asarray(rewards, dtype=np.float32)
        reward = {agent: float(rewards_np[i]) for i, agent in enumerate(self.possible_agents)}
        terminations = dict.fromkeys(self.possible_agents, bool(decided))
        truncations = dict.fromkeys(self.possible_agents, bool(timed_out))
        if decided or timed_out:
            for info in infos.values():
                info["won"] = info["success"] = bool(won)
            self.agents = []
        return obs, reward, terminations, truncations, infos

    @classmethod
    def batched(cls, copies: Sequence["SmaxEnv"]) -> "Any":
        """All copies stepped in one jitted, vmapped call (:class:`~sb3_fdmarl.envs.smax_batched.SmaxBatched`)."""
        from sb3_fdmarl.envs.smax_batched import SmaxBatched

        return SmaxBatched(copies)


parallel_env = SmaxEnv
