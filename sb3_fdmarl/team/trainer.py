"""FDMARL: the team trainer, a thin round-robin orchestrator over one CommA2C per agent."""

import os
from collections import deque
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import Logger, configure
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.common.vec_env import VecTransposeImage

from sb3_fdmarl.agent_env import AgentSpaceVecEnv
from sb3_fdmarl.agent_inputs import check_comm_dim
from sb3_fdmarl.argument_checks import check_env_fn, check_seed, is_integer
from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.envs.batched import batched_env
from sb3_fdmarl.envs.remote_batched import RemoteBatchedEnv
from sb3_fdmarl.policies import CommActorCriticPolicy
from sb3_fdmarl.router import MessageRouter
from sb3_fdmarl.team.engines import ENGINES, make_engine
from sb3_fdmarl.team.inference import TeamPrediction, TeamPredictor
from sb3_fdmarl.team.learning import TeamLearning
from sb3_fdmarl.team.persistence import check_saved_agents, load_agents, read_manifest, save_team
from sb3_fdmarl.team.ray_engine import AgentRecipe, RayEngine, RayOptions
from sb3_fdmarl.team.rollout import TeamRollout
from sb3_fdmarl.team.spaces import (
    EnvFn,
    agent_input_space,
    channels_last_image,
    check_parallel_env,
    masked_action_counts,
    resolve_policy_class,
)

# CommA2C arguments the team sets for every agent (_make_agent): not allowed in ``agent_kwargs``
TEAM_OWNED_AGENT_KWARGS = (
    "policy", "env", "comm_dim", "influence_coef", "seed", "verbose", "tensorboard_log", "device", "policy_kwargs",
)  # fmt: skip


class FDMARL(TeamLearning, TeamPrediction, TeamRollout):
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
    :param engine: ``"stacked"`` (default): agents with one architecture and equal settings run as batched calls
        over their own parameters (``MlpCommPolicy`` with Discrete actions; the others fall back to the loop);
        ``"loop"``: every agent's own SB3 methods one agent at a time (the reference implementation); ``"ray"``: every
        agent in a Ray actor of its own (``engine_options``)
    :param engine_options: options of ``engine="ray"`` (:class:`~sb3_fdmarl.team.ray_engine.RayOptions`: ``address``,
        ``num_cpus`` per agent actor, ``scheduling_strategy``, ``runtime_env``); ``"ray"`` runs every agent in a Ray
        actor of its own, on any node of a cluster (its parameters never leave it: :meth:`predict` needs the team
        saved and loaded on a local engine)
    :param env_runners: step the env copies on this many Ray actors (:class:`~sb3_fdmarl.envs.remote_batched.RemoteBatchedEnv`,
        for heavy envs such as SMAX; the same steps as in this process); 0 (default): in this process
    :param native_env_batching: step the env copies with the env's own batched implementation where it has one
        (Traffic Junction, grid_meet, Cleanup); False loops over the PettingZoo copies
    :param n_threads: torch threads while :meth:`learn` runs (torch's count is restored when it returns): 1 by default,
        as the zoo sets, because the agents' small networks run many times slower on torch's default of one thread
        per core (measured 11-25x on grid_meet_v1 8x8 with the other core busy); ``None``: torch's own setting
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
        engine: str = "stacked",
        native_env_batching: bool = True,
        n_threads: int | None = 1,
        engine_options: dict[str, Any] | None = None,
        env_runners: int = 0,
        _init_setup_model: bool = True,
    ):
        comm_dim = check_comm_dim(comm_dim)
        if not is_integer(n_envs) or n_envs < 1:
            raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        check_env_fn(env_fn)
        if n_threads is not None and (not is_integer(n_threads) or n_threads < 1):
            raise ValueError(f"n_threads must be None or an integer >= 1, got {n_threads!r}")
        self.n_threads = n_threads
        check_seed(seed, n_envs)  # before building the envs; the agents' seeds are checked once their number is known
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
        owned = sorted(set(self.agent_kwargs) & set(TEAM_OWNED_AGENT_KWARGS))
        if owned:
            raise ValueError(
                f"agent_kwargs {owned} are FDMARL's own arguments (every agent gets the team's value): pass them to "
                f"FDMARL(...) itself, e.g. FDMARL(policy, env_fn, {owned[0]}=...)"
            )
        self.engine_name = engine
        if engine not in ENGINES:
            raise ValueError(f"unknown engine {engine!r}; allowed: {ENGINES}")
        if engine_options and engine != "ray":
            raise ValueError(
                f"engine_options are options of engine='ray', got {sorted(engine_options)} with engine={engine!r}"
            )
        self.engine_options = RayOptions.from_dict(engine_options) if engine == "ray" else None
        self.window = int(self.policy_kwargs.get("window", self.policy_class.default_window))
        self.envs = [env_fn() for _ in range(n_envs)]
        self.possible_agents = check_parallel_env(self.envs[0])
        check_seed(seed, max(n_envs, len(self.possible_agents)))  # agent k is seeded with seed + k
        self.masked_actions = masked_action_counts(self.envs[0], self.possible_agents, self.seed)
        if self.comm_dim > 0 and len(self.possible_agents) < 2:
            raise ValueError(f"a message channel needs at least 2 agents, the env has {self.possible_agents}; use comm_dim=0")
        if not is_integer(env_runners) or not 0 <= env_runners <= n_envs:
            raise ValueError(f"env_runners must be an integer from 0 to n_envs={n_envs}, got {env_runners!r}")
        if env_runners > 0:
            self.vec_env = RemoteBatchedEnv(self.envs, env_fn, env_runners, native=native_env_batching)
        else:
            self.vec_env = batched_env(self.envs, native=native_env_batching)
        self.router = MessageRouter(self.possible_agents, self.comm_dim, n_envs)
        self._transpose_image = {a: channels_last_image(self.envs[0].observation_space(a)) for a in self.possible_agents}
        self.num_timesteps = 0
        self.logger: Logger = configure(None, [])
        self.ep_info_buffer: deque[dict[str, float]] = deque(maxlen=100)
        self._state_ready = False
        self.agents: dict[str, CommA2C] = {}
        self._predictor = TeamPredictor(self)
        if _init_setup_model and engine == "ray":
            recipes = {agent_id: self._agent_recipe(agent_id, index) for index, agent_id in enumerate(self.possible_agents)}
            self._setup_remote_agents(recipes)
        elif _init_setup_model:
            self.agents = {agent_id: self._make_agent(agent_id, index) for index, agent_id in enumerate(self.possible_agents)}
            self._setup_agents()

    # ------------------------------------------------------------------ set-up
    def agent_spaces(self, agent_id: str, window: int | None = None) -> tuple[spaces.Dict, spaces.Space]:
        """Input space (of ``window`` stacked inputs, default the policy's) and action space of one agent."""
        env = self.envs[0]
        window = self.window if window is None else window
        input_space = agent_input_space(
            env.observation_space(agent_id),
            len(self.possible_agents) - 1,
            self.comm_dim,
            window,
            self.masked_actions.get(agent_id),
        )
        return input_space, env.action_space(agent_id)

    def agent_observations(self, agent_id: str, observations: np.ndarray) -> np.ndarray:
        """A batch of env observations in the agent's layout (channels-first for images)."""
        return VecTransposeImage.transpose_image(observations) if self._transpose_image[agent_id] else observations

    def _agent_arguments(self, index: int) -> dict[str, Any]:
        """The ``CommA2C`` arguments of the agent in slot ``index``, besides its env."""
        return dict(
            policy=self.policy,
            comm_dim=self.comm_dim,
            influence_coef=self.influence_coef,
            seed=None if self.seed is None else self.seed + index,
            verbose=self.verbose,
            tensorboard_log=self.tensorboard_log,
            device=self.device,
            policy_kwargs=self.policy_kwargs,
            **self.agent_kwargs,
        )

    def _make_agent(self, agent_id: str, index: int) -> CommA2C:
        observation_space, action_space = self.agent_spaces(agent_id)
        return CommA2C(env=AgentSpaceVecEnv(observation_space, action_space, self.n_envs), **self._agent_arguments(index))

    def _agent_recipe(self, agent_id: str, index: int, saved: str | None = None, **load_kwargs: Any) -> AgentRecipe:
        """How a Ray actor builds (or, from the zip ``saved``, loads) the agent in slot ``index``."""
        arguments = self._agent_arguments(index) if saved is None else load_kwargs
        return AgentRecipe(arguments, *self.agent_spaces(agent_id), self.n_envs, self.n_threads, saved)

    def _setup_agents(self) -> None:
        """Check the agents can collect rollouts together and build the engine that runs them."""
        self._check_rollout_settings(
            {
                agent_id: {"n_steps": agent.n_steps, "message_dropout": agent.message_dropout}
                for agent_id, agent in self.agents.items()
            }
        )
        self.engine = make_engine(self.engine_name, self.agents)

    def _setup_remote_agents(self, recipes: dict[str, AgentRecipe]) -> None:
        """Start one Ray actor per agent (each builds its own agent) and check their rollout settings."""
        assert self.engine_options is not None
        self.engine = RayEngine(self.possible_agents, recipes, self.engine_options)
        self._check_rollout_settings(self.engine.settings)

    def _check_rollout_settings(self, settings: dict[str, dict[str, Any]]) -> None:
        n_steps = {agent["n_steps"] for agent in settings.values()}
        if len(n_steps) != 1:
            raise ValueError(f"all agents must collect rollouts of the same length, got n_steps {sorted(n_steps)}")
        self.n_steps = n_steps.pop()
        self.message_dropout = {agent_id: agent["message_dropout"] for agent_id, agent in settings.items()}

    def get_env(self) -> None:
        """Team callbacks get no VecEnv: the team steps PettingZoo envs (``team.envs``)."""
        return None

    def get_vec_normalize_env(self) -> None:
        return None

    def set_logger(self, logger: Logger) -> None:
        """Logger of team-level metrics (team callbacks write here); each agent keeps its own logger."""
        self.logger = logger

    # -------------------------------------------------------------- save/load
    def save(self, path: str | os.PathLike) -> None:
        """
        Save the team as a folder: one ordinary SB3 zip per agent plus ``manifest.json``. On the Ray engine each agent's
        actor writes its own zip, on its own node: ``path`` is a path on every node (a shared file system); an actor
        that dies later is restarted from the last save.
        """
        if isinstance(self.engine, RayEngine):
            self.engine.save(self, path)
        else:
            save_team(self, path)

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        env_fn: EnvFn,
        n_envs: int | None = None,
        device: th.device | str = "cpu",
        tensorboard_log: str | None = None,
        verbose: int = 0,
        engine: str = "stacked",
        trusted: bool = False,
        n_threads: int | None = 1,
        engine_options: dict[str, Any] | None = None,
    ) -> "FDMARL":
        """
        Load a team saved by :meth:`save` onto ``env_fn``'s environment.

        By default nothing in the folder is unpickled: the manifest is plain JSON, validated, and each agent file is
        loaded by :meth:`CommA2C.load` with ``trusted=False``, so a team folder someone else wrote cannot run code.

        :param path: the team folder
        :param env_fn: builds the PettingZoo ``ParallelEnv`` the team plays
        :param n_envs: env copies (default: as saved)
        :param device: torch device of the agents
        :param tensorboard_log: TensorBoard folder of further training
        :param verbose: verbosity of the agents
        :param engine: ``"stacked"``, ``"loop"`` or ``"ray"``, as in the constructor
        :param n_threads: torch threads while :meth:`learn` runs, as in the constructor
        :param engine_options: options of ``engine="ray"``, as in the constructor (each actor loads its own agent's
            zip from ``path``, a path on its node)
        :param trusted: ``True`` lets SB3 unpickle the agent files' ``:serialized:`` entries (custom policies or
            classes, files of older versions); only for folders whose origin you trust
        :raises ValueError: when the manifest is malformed, the env's agents or spaces do not match the saved ones,
            or (``trusted=False``) an agent file holds an entry only unpickling could restore
        """
        manifest = read_manifest(path)
        team = cls(
            manifest["policy"],
            env_fn,
            n_envs=n_envs or manifest["n_envs"],
            comm_dim=manifest["comm_dim"],
            seed=manifest["seed"],
            verbose=verbose,
            tensorboard_log=tensorboard_log,
            device=device,
            policy_kwargs={"window": manifest["window"]},
            engine=engine,
            n_threads=n_threads,
            engine_options=engine_options,
            _init_setup_model=False,
        )
        if engine == "ray":
            check_saved_agents(team.possible_agents, manifest)
            load_kwargs = dict(device=device, tensorboard_log=tensorboard_log, verbose=verbose, trusted=trusted)
            saved = {
                agent_id: os.path.abspath(os.path.join(path, manifest["agent_files"][agent_id]))
                for agent_id in team.possible_agents
            }
            team._setup_remote_agents(
                {
                    agent_id: team._agent_recipe(agent_id, index, saved[agent_id], **load_kwargs)
                    for index, agent_id in enumerate(team.possible_agents)
                }
            )
            team.num_timesteps = manifest["num_timesteps"]
            assert isinstance(team.engine, RayEngine)
            team.engine.last_saved = os.path.abspath(path)  # a restart point
            return team
        team.agents = load_agents(
            team.possible_agents, team.agent_spaces, team.n_envs, path, manifest, device, tensorboard_log, verbose, trusted
        )
        team._setup_agents()
        team.influence_coef = team.agents[team.possible_agents[0]].influence_coef  # each agent keeps its own settings
        team.num_timesteps = manifest["num_timesteps"]
        return team
