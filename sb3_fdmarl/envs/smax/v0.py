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

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sb3_fdmarl.argument_checks import check_flag
from sb3_fdmarl.envs.smax.core import check_scenario, prng_key, smax_core

if TYPE_CHECKING:
    from sb3_fdmarl.envs.batched import BatchedParallelEnv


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
    batches_natively: ClassVar[bool] = True

    def __init__(
        self,
        scenario: str = "3m",
        max_steps: int = 100,
        dead_allies_stay: bool = True,
        walls_cause_death: bool = True,
        timeout_terminates: bool = False,
        render_mode: str | None = None,
    ):
        check_scenario(scenario)
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
        flags = {
            "dead_allies_stay": dead_allies_stay,
            "walls_cause_death": walls_cause_death,
            "timeout_terminates": timeout_terminates,
        }
        dead_allies_stay, walls_cause_death, timeout_terminates = (check_flag(name, flag) for name, flag in flags.items())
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
    def batched(cls, copies: Sequence[SmaxEnv]) -> BatchedParallelEnv:
        """
        All copies stepped in one jitted, vmapped call (:class:`~sb3_fdmarl.envs.smax.batched.SmaxBatched`).

        :param copies: envs of this class with one scenario, ``max_steps`` and rules
        :return: their batched stepping
        """
        from sb3_fdmarl.envs.smax.batched import SmaxBatched

        return SmaxBatched(copies)


parallel_env = SmaxEnv
