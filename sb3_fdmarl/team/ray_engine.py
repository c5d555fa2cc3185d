"""The Ray engine: every agent in a Ray actor of its own, on any node of a cluster (``FDMARL(..., engine="ray")``).

An agent's actor (:class:`AgentActor`) builds or loads its own ``CommA2C`` and holds its parameters, buffer and
optimizer; they never leave it except when it saves its own zip. The driver steps the env copies, routes the messages
and keeps the episode bookkeeping, as it does on the local engines (:meth:`TeamRollout.collect_remote_rollouts
<sb3_fdmarl.team.rollout.TeamRollout.collect_remote_rollouts>`).
Per env step, each actor gets one call with its own input in every env copy (and the previous step's rewards):
the calls run in parallel and the driver waits for all. At rollout end each actor computes its own returns,
influence rewards and update, in parallel with the others. Each agent draws from its own random stream
(:class:`~sb3_fdmarl.random_stream.RandomStream`), so a team trains on this engine as on the loop engine: same seed,
same parameters up to float rounding. When an actor dies, every actor restarts from the team's last save
(:meth:`RayEngine.restart_from_last_save`) and the training goes on from there.

Ray is an optional extra: ``pip install 'sb3_fdmarl[ray]'``.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th

from sb3_fdmarl.agent_env import AgentSpaceVecEnv
from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.optional_ray import import_ray
from sb3_fdmarl.team.agent_learner import AgentLearner, LifeInfos, Transition
from sb3_fdmarl.team.episodes import LifeSink
from sb3_fdmarl.team.persistence import SavedAgent, SavedTeam, read_manifest, save_team

RAY_OPTIONS = ("address", "num_cpus", "scheduling_strategy", "runtime_env", "max_restarts")
LOAD_KWARGS = ("device", "tensorboard_log", "verbose", "trusted")  # CommA2C.load's settings a restart keeps


@dataclass(frozen=True)
class RayOptions:
    """
    Where the Ray engine runs the agents' actors (``FDMARL(..., engine_options={...})``).

    :param address: the cluster to join when Ray is not initialised yet (:func:`ray.init`'s ``address``; ``None``:
        Ray's default, a cluster started on this machine or else a new local one)
    :param num_cpus: CPUs each agent's actor reserves
    :param scheduling_strategy: Ray's placement of the actors: ``"SPREAD"`` (across nodes) or ``"DEFAULT"``
    :param runtime_env: Ray's ``runtime_env`` of the actors (e.g. ``{"env_vars": ...}``)
    :param max_restarts: how many times a training restarts its actors from the team's last save after one died
    """

    address: str | None = None
    num_cpus: float = 1.0
    scheduling_strategy: str = "SPREAD"
    runtime_env: dict[str, Any] | None = None
    max_restarts: int = 3

    @classmethod
    def from_dict(cls, options: dict[str, Any] | None) -> RayOptions:
        unknown = sorted(set(options or {}) - set(RAY_OPTIONS))
        if unknown:
            raise ValueError(f"unknown engine_options {unknown} for engine='ray'; allowed: {RAY_OPTIONS}")
        found = cls(**(options or {}))
        if isinstance(found.num_cpus, bool) or not isinstance(found.num_cpus, int | float) or found.num_cpus < 0:
            raise ValueError(f"engine_options num_cpus must be a number >= 0, got {found.num_cpus!r}")
        if isinstance(found.max_restarts, bool) or not isinstance(found.max_restarts, int) or found.max_restarts < 0:
            raise ValueError(f"engine_options max_restarts must be an integer >= 0, got {found.max_restarts!r}")
        if found.scheduling_strategy not in ("SPREAD", "DEFAULT"):
            raise ValueError(
                f"engine_options scheduling_strategy must be 'SPREAD' or 'DEFAULT', got {found.scheduling_strategy!r}"
            )
        return found


@dataclass(frozen=True)
class AgentRecipe:
    """How an actor builds its agent: a new ``CommA2C`` (``saved`` is None) or one loaded from ``saved``."""

    agent_kwargs: dict[str, Any]  # CommA2C's arguments besides its env (a new agent) or CommA2C.load's (a saved one)
    observation_space: Any
    action_space: Any
    n_envs: int
    n_threads: int | None
    saved: str | None = None


def _writable(inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Copies of the arrays Ray hands over read-only (torch warns on them)."""
    return {key: np.array(value) for key, value in inputs.items()}


def _writable_transition(transition: Transition) -> Transition:
    if transition.terminal_inputs is not None:
        transition.terminal_inputs = _writable(transition.terminal_inputs)
    return transition


def restart_recipe(recipe: AgentRecipe, saved: str) -> AgentRecipe:
    """
    The recipe that loads the agent of ``recipe`` from its zip ``saved``, a zip this run wrote (same device and logs;
    trusted, so that custom policies and callable schedules load back).
    """
    load_kwargs = {key: recipe.agent_kwargs[key] for key in LOAD_KWARGS if key in recipe.agent_kwargs}
    return dataclasses.replace(recipe, agent_kwargs=dict(load_kwargs, trusted=True), saved=saved)


class AgentActor(AgentLearner):
    """An agent's :class:`AgentLearner` in a Ray actor, built there from its recipe (nothing else crosses)."""

    def __init__(self, recipe: AgentRecipe):
        if recipe.n_threads is not None:
            th.set_num_threads(recipe.n_threads)
        env = AgentSpaceVecEnv(recipe.observation_space, recipe.action_space, recipe.n_envs)
        if recipe.saved is None:
            agent = CommA2C(env=env, **recipe.agent_kwargs)
        else:
            agent = CommA2C.load(recipe.saved, env=env, **recipe.agent_kwargs)
        super().__init__(agent)

    def step(
        self,
        transition: Transition | None,
        inputs: dict[str, np.ndarray],
        inbox_present: np.ndarray | None,
        active: np.ndarray,
        episode_starts: np.ndarray,
    ) -> tuple[bool, np.ndarray, np.ndarray | None]:
        """Store the previous step (if any), then act: one round trip per env step."""
        keep_going = True if transition is None else self.store(_writable_transition(transition))
        actions, messages = self.act(_writable(inputs), inbox_present, active, episode_starts)
        return keep_going, actions, messages

    def pid(self) -> int:
        """The actor's process id (a test kills it)."""
        return os.getpid()

    def store_pending(self, transition: Transition | None) -> bool:
        """Store the step the agent last acted in, if the driver has its transition (a flush before a save)."""
        return True if transition is None else self.store(_writable_transition(transition))

    def end_rollout(
        self,
        transition: Transition | None,
        final_inputs: dict[str, np.ndarray],
        inbox_present: np.ndarray | None,
        starts: np.ndarray,
    ) -> bool:
        """Store the last step (unless a save stored it), then the agent's returns and influence rewards."""
        keep_going = self.store_pending(transition)
        self.finish_rollout(_writable(final_inputs), inbox_present, starts)
        return keep_going


def _queued(queue: list[LifeInfos]) -> LifeSink:
    def sink(infos: list[dict[str, Any]], ended: np.ndarray) -> None:
        queue.append((infos, ended))

    return sink


class RayEngine:
    """
    The agents of a team as Ray actors (one per agent); the driver's side of their rollouts, updates and saves.

    :param possible_agents: the team's agents, in slot order
    :param recipes: per agent, how its actor builds its agent
    :param options: where the actors run
    """

    def __init__(self, possible_agents: list[str], recipes: dict[str, AgentRecipe], options: RayOptions):
        self.ray = import_ray()
        if not self.ray.is_initialized():
            self.ray.init(address=options.address, include_dashboard=False, log_to_driver=True)
        self.possible_agents = list(possible_agents)
        self.options = options
        self.recipes = dict(recipes)
        self.last_saved: str | None = None  # the team folder of the last save: where a restart starts from
        self.restarts: list[tuple[int, int]] = []  # (env steps when an actor died, env steps of the restart's save)
        self.restart_hooks: list[Callable[[int], None]] = []  # called with the restart's env steps (e.g. loggers)
        self._lives: dict[str, list[LifeInfos]] = {agent_id: [] for agent_id in self.possible_agents}
        # each agent's last transition, not stored yet: it goes with the agent's next call (one round trip per step)
        self.pending: dict[str, Transition | None] = dict.fromkeys(self.possible_agents)
        self.stop_requested = False  # an agent's callback asked to stop during a flush
        self._start_actors(self.recipes)

    @property
    def actor_died_error(self) -> type[Exception]:
        """What a call to a dead actor raises."""
        return self.ray.exceptions.RayActorError

    def _start_actors(self, recipes: dict[str, AgentRecipe]) -> None:
        actor_class = self.ray.remote(AgentActor)
        options = self.options
        self.actors = {
            agent_id: actor_class.options(
                num_cpus=options.num_cpus, scheduling_strategy=options.scheduling_strategy, runtime_env=options.runtime_env
            ).remote(recipes[agent_id])
            for agent_id in self.possible_agents
        }
        self.settings = dict(zip(self.possible_agents, self.call_all("settings"), strict=True))
        for lives in self._lives.values():
            lives.clear()
        self.pending = dict.fromkeys(self.possible_agents)

    def restart_from_last_save(self, died_at: int, error: Exception) -> int:
        """
        Replace every actor (a dead one and its partners, whose rollouts are then incomplete) by one that loads its
        agent from the team's last save, and run the restart hooks.

        :param died_at: the team's env steps when the actor died
        :param error: what the dead actor's call raised
        :return: the env steps of that save (the training goes on from there)
        :raises RuntimeError: when the team was never saved (there is nothing to restart from)
        """
        if len(self.restarts) >= self.options.max_restarts:
            raise RuntimeError(
                f"an agent's actor died at {died_at} env steps, after {len(self.restarts)} restart(s) already "
                f"(engine_options max_restarts={self.options.max_restarts}): {error}"
            ) from error
        private = [agent_id for agent_id, settings in self.settings.items() if settings["private"]]
        if private:
            raise RuntimeError(
                f"an agent's actor died at {died_at} env steps; agents {private} send private messages, and a restart "
                "from the last save would not count the messages they released since that save (their privacy "
                "accounting would understate what left them): resume the run from its last checkpoint instead"
            ) from error
        if self.last_saved is None:
            raise RuntimeError(
                f"an agent's actor died at {died_at} env steps and the team has no save to restart from: checkpoint it "
                "while it trains (zoo: --save-freq; a TeamCheckpointCallback; team.save)"
            ) from error
        manifest = read_manifest(self.last_saved)
        for actor in self.actors.values():
            self.ray.kill(actor, no_restart=True)
        self._start_actors(
            {
                agent_id: restart_recipe(recipe, os.path.join(self.last_saved, manifest["agent_files"][agent_id]))
                for agent_id, recipe in self.recipes.items()
            }
        )
        self.restarts.append((died_at, int(manifest["num_timesteps"])))
        for hook in self.restart_hooks:
            hook(int(manifest["num_timesteps"]))
        return int(manifest["num_timesteps"])

    def call_all(self, method: str, *args: Any, per_agent: dict[str, tuple] | None = None) -> list[Any]:
        """Call ``method`` on every actor (with ``per_agent[agent_id]`` as its arguments, else ``args``) and wait."""
        calls = [
            getattr(self.actors[agent_id], method).remote(*(per_agent[agent_id] if per_agent else args))
            for agent_id in self.possible_agents
        ]
        return self.ray.get(calls)

    def life_sinks(self) -> list[LifeSink]:
        """Finished lives are queued and sent with each agent's next transition."""
        return [_queued(self._lives[agent_id]) for agent_id in self.possible_agents]

    def take_lives(self, agent_id: str) -> list[LifeInfos]:
        """The lives of ``agent_id`` that ended since the last call (they go with its next transition)."""
        lives = list(self._lives[agent_id])
        self._lives[agent_id].clear()
        return lives

    def setup_learn(
        self, total_timesteps: int, num_timesteps: int, reset_num_timesteps: bool, tb_log_name: str, progress_bar: bool
    ) -> None:
        """Every actor's :meth:`AgentLearner.setup_learn` (the progress bar is the first agent's)."""
        self.stop_requested = False
        self.call_all(
            "setup_learn",
            per_agent={
                agent_id: (
                    total_timesteps,
                    num_timesteps,
                    reset_num_timesteps,
                    f"{tb_log_name}_{agent_id}",
                    progress_bar and slot == 0,
                )
                for slot, agent_id in enumerate(self.possible_agents)
            },
        )

    # -------------------------------------------------------------------- save
    def save(self, team: SavedTeam, path: str | os.PathLike, restart_point: bool = True) -> None:
        """
        Save ``team`` at ``path``, each actor its own zip (:func:`~sb3_fdmarl.team.persistence.save_team`).

        :param restart_point: a dead actor restarts from this save (False for a copy deleted afterwards)
        """
        self.flush()  # the zips hold every step the team took
        save_team(team, path, self.save_agents)
        if restart_point:
            self.last_saved = os.path.abspath(path)

    def flush(self) -> None:
        """Store every agent's pending transition now (before a save, or when training stops)."""
        if any(transition is not None for transition in self.pending.values()):
            flags = self.call_all("store_pending", per_agent={agent_id: (t,) for agent_id, t in self.pending.items()})
            self.stop_requested = self.stop_requested or not all(flags)
            self.pending = dict.fromkeys(self.possible_agents)

    def save_agents(self, folder: str) -> dict[str, SavedAgent]:
        """Every actor saves its own zip into ``folder`` (a path on the actor's node)."""
        saved = self.call_all("save", per_agent={agent_id: (folder, agent_id) for agent_id in self.possible_agents})
        return dict(zip(self.possible_agents, saved, strict=True))
