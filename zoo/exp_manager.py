"""
ExperimentManager: from the parsed command line to a trained (or tuned) FD-MARL team and its log folder.

Layout of one run, as in rl-zoo (``N`` counts the runs of ``<env>`` in ``logs/<algo>/``)::

    logs/<algo>/<env>_<N>/
        <env>/config.yml, args.yml, command.txt   hyperparameters, arguments, the commands that ran
        team/                                     the final team (one SB3 zip per agent + manifest.json)
        best_team/                                the team with the best evaluation so far
        checkpoints/team_<steps>_steps/           periodic checkpoints (--save-freq), used by --resume
        evaluations.npz, progress.csv             team evaluations (SB3 EvalCallback layout) and team metrics
        agents/<agent_id>/progress.csv            each agent's own SB3 logger

Hyperparameter optimisation writes ``logs/<algo>/report_<study>.csv`` and ``logs/<algo>/best_<study>.yml``.
"""

import argparse
import functools
import os
import socket
import time
from typing import Any

import numpy as np
import optuna
import yaml
from optuna.pruners import BasePruner, MedianPruner, NopPruner, SuccessiveHalvingPruner
from optuna.samplers import BaseSampler, RandomSampler, TPESampler
from optuna.storages import BaseStorage
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import set_random_seed

from sb3_fdmarl import FDMARL
from sb3_fdmarl.team import EnvFn
from sb3_fdmarl.team.ray_engine import RayEngine
from zoo.callbacks import TeamCheckpointCallback, TeamEvalCallback, TrialEvalCallback, latest_checkpoint
from zoo.envs import curriculum_env_fn, make_env_fn
from zoo.hyperparams import TeamArguments, hyperparams_file, load_hyperparams, team_arguments, validate
from zoo.hyperparams_opt import HYPERPARAMS_SAMPLER
from zoo.loggers import run_logger
from zoo.run_folder import MAX_RUN_SEED, read_run_folder
from zoo.storage import DEFAULT_HEARTBEAT_S, make_storage
from zoo.utils import ZooError, device_error, get_latest_run_id, resolved_device

EVAL_SEED_OFFSET = 1_000_000  # evaluation layouts differ from the training envs' first layouts
TEAM_FOLDER, BEST_TEAM_FOLDER, CHECKPOINT_FOLDER, AGENTS_FOLDER = "team", "best_team", "checkpoints", "agents"


def _dump_yaml(path: str, content: Any, header: str = "") -> None:
    with open(path, "w") as file:
        file.write(header)
        yaml.safe_dump(content, file, sort_keys=True)


class ExperimentManager:
    """
    Build, train, save or tune a team from the arguments of ``python -m zoo.train``.

    :param args: Parsed arguments (see :func:`zoo.train.parse_args`).
    :param command: The command line, appended to ``command.txt``.
    :param hyperparams: Use this entry instead of reading the YAML file (a resumed run uses its own ``config.yml``).
    :param save_path: Continue in this run folder instead of creating ``<env>_<N+1>``.
    """

    def __init__(
        self,
        args: argparse.Namespace,
        command: str,
        hyperparams: dict[str, Any] | None = None,
        save_path: str | None = None,
    ):
        self.args = args
        self.command = command
        self.algo: str = args.algo
        self.env_id: str = args.env
        self.log_path = os.path.join(args.log_folder, self.algo)
        if save_path is None and (problem := device_error(args.device)) is not None:
            raise ZooError(problem)
        args.device = resolved_device(args.device)  # recorded in args.yml: "auto" becomes the device in use
        if hyperparams is None:
            hyperparams = load_hyperparams(self.algo, self.env_id, args.conf_file, args.hyperparams)
            self.entry_n_timesteps: int | float | None = hyperparams.get("n_timesteps")
            if "n_timesteps" in (args.hyperparams or {}):
                self.entry_n_timesteps = load_hyperparams(self.algo, self.env_id, args.conf_file).get("n_timesteps")
            if args.n_timesteps > 0:
                hyperparams["n_timesteps"] = args.n_timesteps
            env_kwargs = {**hyperparams.get("env_kwargs", {}), **(args.env_kwargs or {})}
            if env_kwargs:
                hyperparams["env_kwargs"] = env_kwargs
            if getattr(args, "ray_address", None):
                hyperparams["engine"] = "ray"
                hyperparams["engine_options"] = {**(hyperparams.get("engine_options") or {}), "address": args.ray_address}
        else:
            validate(hyperparams, self.algo, "config.yml")
            self.entry_n_timesteps = hyperparams.get("n_timesteps")
        self.hyperparams = hyperparams
        # a run folder's config.yml trains what it trained when it was written (before 2026-12-24, logs/fdmarl/ of the
        # v1, mpe2 and default ids hold grounded-channel runs): only new runs are held to their algo's method
        self.arguments: TeamArguments = team_arguments(hyperparams, self.algo, check=save_path is None)
        if args.seed is None or args.seed < 0:
            args.seed = int(np.random.randint(MAX_RUN_SEED - EVAL_SEED_OFFSET))
        self.seed: int = args.seed
        self.env_fn = make_env_fn(self.env_id, self.arguments.env_kwargs)
        self.eval_env_fn: EnvFn = self.env_fn  # evaluation envs: at the end of the arrival curriculum, if any
        if self.arguments.curriculum_timesteps is not None:
            self.eval_env_fn = curriculum_env_fn(self.env_id, self.env_fn)
        self.save_path = save_path

    @classmethod
    def from_run_folder(cls, run_folder: str, command: str, ray_address: str | None = None) -> "ExperimentManager":
        """
        The manager of an earlier run, from its ``<env>/args.yml`` and ``<env>/config.yml``.

        :param run_folder: ``logs/<algo>/<env>_<N>``
        :param command: the command line, appended to ``command.txt``
        :param ray_address: go on with every agent in a Ray actor on this cluster (``engine: ray``), whatever the run
            trained on before; ``None``: the run's own engine and options
        :raises ZooError: see :func:`~zoo.run_folder.read_run_folder`
        """
        saved, hyperparams = read_run_folder(run_folder)
        if ray_address is not None:
            engine_options = {**(hyperparams.get("engine_options") or {}), "address": ray_address}
            hyperparams = {**hyperparams, "engine": "ray", "engine_options": engine_options}
        return cls(argparse.Namespace(**saved), command, hyperparams=hyperparams, save_path=os.path.normpath(run_folder))

    # ------------------------------------------------------------------ paths
    @property
    def params_path(self) -> str:
        assert self.save_path is not None
        return os.path.join(self.save_path, self.env_id)

    def _tensorboard_folder(self, name: str) -> str | None:
        if self.args.tensorboard_log is None:
            return None
        assert self.save_path is not None
        return os.path.join(self.args.tensorboard_log, self.env_id, f"{self.algo}_{self.save_path.rsplit('_', 1)[-1]}", name)

    # ----------------------------------------------------------------- training
    def _build_team(self, arguments: TeamArguments) -> FDMARL:
        try:
            set_random_seed(self.seed)
            # n_threads None: the process's torch threads, which zoo.train sets from --num-threads
            return FDMARL(env_fn=self.env_fn, seed=self.seed, device=self.args.device, n_threads=None, **arguments.team_kwargs)
        except (ValueError, TypeError) as error:
            raise ZooError(f"cannot build the {self.algo} team on {self.env_id}: {error}") from None

    def _set_loggers(self, team: FDMARL, keep_until: int | None = None) -> None:
        assert self.save_path is not None
        verbose = self.args.verbose
        team.set_logger(run_logger(self.save_path, self._tensorboard_folder("team"), verbose >= 2, keep_until))
        arguments = {
            agent_id: (
                os.path.join(self.save_path, AGENTS_FOLDER, agent_id),
                self._tensorboard_folder(agent_id),
                verbose >= 2,
                keep_until,
            )
            for agent_id in team.possible_agents
        }
        if isinstance(team.engine, RayEngine):  # each actor opens its agent's log files itself (again after a restart)
            team.engine.restart_hooks[:] = [functools.partial(self._set_loggers, team)]
            team.engine.call_all(
                "build_logger", per_agent={agent_id: (run_logger, *args) for agent_id, args in arguments.items()}
            )
        for agent_id, agent in team.agents.items():
            agent.set_logger(run_logger(*arguments[agent_id]))

    def _save_config(self) -> None:
        os.makedirs(self.params_path, exist_ok=True)
        _dump_yaml(os.path.join(self.params_path, "config.yml"), self.hyperparams)
        _dump_yaml(os.path.join(self.params_path, "args.yml"), vars(self.args))

    def _append_command(self) -> None:
        with open(os.path.join(self.params_path, "command.txt"), "a") as file:
            file.write(self.command + "\n")

    def setup_experiment(self) -> FDMARL:
        """Create the run folder ``logs/<algo>/<env>_<N>/``, save the config and build a new team."""
        self.save_path = os.path.join(self.log_path, f"{self.env_id}_{get_latest_run_id(self.log_path, self.env_id) + 1}")
        team = self._build_team(self.arguments)
        self._save_config()
        self._append_command()
        self._set_loggers(team)
        if self.args.verbose >= 1:
            print(f"Log folder: {self.save_path}")
        return team

    def setup_resume(self) -> FDMARL:
        """Load the newest checkpoint of the run folder and continue its logs from there."""
        assert self.save_path is not None
        if os.path.isfile(os.path.join(self.save_path, TEAM_FOLDER, "manifest.json")):
            raise ZooError(f"--resume: {self.save_path} has already finished (its {TEAM_FOLDER}/ folder exists)")
        checkpoint = latest_checkpoint(os.path.join(self.save_path, CHECKPOINT_FOLDER))
        if checkpoint is None:
            raise ZooError(f"--resume: {self.save_path} has no checkpoint to resume from (train with --save-freq)")
        steps, folder = checkpoint
        try:
            engine = {key: self.arguments.team_kwargs[key] for key in ("engine", "engine_options")}
            team = FDMARL.load(folder, self.env_fn, device=self.args.device, n_threads=None, **engine)
        except ValueError as error:
            raise ZooError(f"--resume: cannot load {folder}: {error}") from None
        self._append_command()
        self._set_loggers(team, keep_until=steps)
        if self.args.verbose >= 1:
            print(f"Resuming {self.save_path} from {folder} ({steps} steps)")
        return team

    @staticmethod
    def _curriculum_callbacks(arguments: TeamArguments, verbose: int = 0) -> list[BaseCallback]:
        callback = arguments.curriculum_callback()
        if callback is None:
            return []
        callback.verbose = verbose
        return [callback]

    def _callbacks(self, team: FDMARL) -> tuple[list[BaseCallback], TeamEvalCallback | None]:
        assert self.save_path is not None
        callbacks = self._curriculum_callbacks(self.arguments, self.args.verbose)
        eval_callback = None
        if self.args.eval_freq > 0:
            eval_callback = TeamEvalCallback(
                self.eval_env_fn,
                n_eval_episodes=self.args.eval_episodes,
                eval_freq=self.args.eval_freq,
                log_path=self.save_path,
                best_model_save_path=os.path.join(self.save_path, BEST_TEAM_FOLDER),
                eval_seed=self.seed + EVAL_SEED_OFFSET,
                verbose=self.args.verbose,
                n_eval_envs=self.args.n_eval_envs,
            )
            callbacks.append(eval_callback)
        if self.args.save_freq > 0:
            checkpoint_path = os.path.join(self.save_path, CHECKPOINT_FOLDER)
            checkpoint = TeamCheckpointCallback(self.args.save_freq, checkpoint_path, self.args.verbose)
            checkpoint.last_save_timestep = team.num_timesteps
            callbacks.append(checkpoint)
        return callbacks, eval_callback

    def learn(self, team: FDMARL) -> None:
        """Train ``team`` up to ``n_timesteps`` (a resumed team continues from its ``num_timesteps``)."""
        callbacks, eval_callback = self._callbacks(team)
        resumed = team.num_timesteps > 0
        if eval_callback is not None and resumed:
            eval_callback.restore(team.num_timesteps)
        try:
            team.learn(
                max(self.arguments.n_timesteps - team.num_timesteps, 0),  # a last rollout may overrun the budget
                callback=callbacks,
                log_interval=self.args.log_interval,
                tb_log_name=self.algo,
                reset_num_timesteps=not resumed,
                progress_bar=self.args.progress,
            )
        except KeyboardInterrupt:
            print("Training interrupted: saving the team as it is")

    def save_trained_team(self, team: FDMARL) -> None:
        """Save the final team into ``<run>/team/``."""
        assert self.save_path is not None
        path = os.path.join(self.save_path, TEAM_FOLDER)
        team.save(path)
        if self.args.verbose >= 1:
            print(f"Saving the team to {path}")

    # ------------------------------------------------------------- optimisation
    def _create_sampler(self, seed: int) -> BaseSampler:
        if self.args.sampler == "random":
            return RandomSampler(seed=seed)
        return TPESampler(n_startup_trials=self.args.n_startup_trials, seed=seed, multivariate=True)

    def _create_pruner(self) -> BasePruner:
        if self.args.pruner == "halving":
            return SuccessiveHalvingPruner(min_resource=1, reduction_factor=4, min_early_stopping_rate=0)
        if self.args.pruner == "median":
            return MedianPruner(n_startup_trials=self.args.n_startup_trials, n_warmup_steps=self.args.n_evaluations // 3)
        return NopPruner()

    def storage(self) -> BaseStorage:
        """The study storage of ``--storage`` (see :func:`make_storage`), by default ``sqlite:///logs/<algo>/optuna.db``."""
        storage = self.args.storage
        if storage is None:
            os.makedirs(self.log_path, exist_ok=True)
            storage = f"sqlite:///{os.path.abspath(os.path.join(self.log_path, 'optuna.db'))}"
        return make_storage(storage, getattr(self.args, "heartbeat_interval", DEFAULT_HEARTBEAT_S))

    @property
    def study_name(self) -> str:
        return self.args.study_name or f"{self.algo}_{self.env_id}"

    def objective(self, trial: optuna.Trial) -> float:
        """Train a team with sampled hyperparameters and return its last mean evaluation team return."""
        sampled = HYPERPARAMS_SAMPLER[self.algo](trial)
        trial.set_user_attr("hyperparams", sampled)
        trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
        hyperparams = {**self.hyperparams, **sampled}
        validate(hyperparams, self.algo, f"trial {trial.number}")
        arguments = team_arguments(hyperparams, self.algo)
        team = self._build_team(arguments)
        eval_callback = TrialEvalCallback(
            trial,
            self.eval_env_fn,
            n_eval_episodes=self.args.eval_episodes,
            eval_freq=max(arguments.n_timesteps // self.args.n_evaluations, 1),
            eval_seed=self.seed + EVAL_SEED_OFFSET,
            verbose=0,
            n_eval_envs=self.args.n_eval_envs,
        )
        try:
            team.learn(arguments.n_timesteps, callback=[*self._curriculum_callbacks(arguments), eval_callback])
        except (AssertionError, ValueError) as error:
            print(f"Trial {trial.number} failed, pruning it: {error}")
            raise optuna.TrialPruned() from error
        if eval_callback.is_pruned:
            raise optuna.TrialPruned()
        return eval_callback.last_mean_reward

    def hyperparameters_optimization(self) -> optuna.Study:
        """Run ``--n-trials`` more trials of the study (created or continued) and write its report and best entry."""
        storage = self.storage()
        try:
            n_existing = len(optuna.load_study(study_name=self.study_name, storage=storage).trials)
        except KeyError:
            n_existing = 0
        study = optuna.create_study(
            storage=storage,
            sampler=self._create_sampler(self.seed + n_existing),
            pruner=self._create_pruner(),
            study_name=self.study_name,
            load_if_exists=True,
            direction="maximize",
        )
        self._claim_study(study)
        if self.args.verbose >= 1:
            print(f"Study {self.study_name!r}: {n_existing} earlier trials, running {self.args.n_trials} more")
        study.optimize(self.objective, n_trials=self.args.n_trials, n_jobs=self.args.n_jobs)
        self.write_report(study)
        return study

    def _claim_study(self, study: optuna.Study) -> None:
        """
        Record this run's algo and env id in a new study; refuse a study that records others (its best trial
        would be another algo's or env's entry). Studies created before the record are claimed as they are.
        """
        owner = {"algo": self.algo, "env": self.env_id}
        for key, value in owner.items():
            if key not in study.user_attrs:
                study.set_user_attr(key, value)
        # read back: a worker that started at the same moment may have recorded its own first (Optuna keeps one)
        recorded = {key: study.user_attrs.get(key) for key in owner}
        if recorded != owner:
            raise ZooError(
                f"study {self.study_name!r} in this storage holds {recorded['algo']} trials on {recorded['env']}, "
                f"not {self.algo} on {self.env_id}: use another --study-name"
            )

    def write_report(self, study: optuna.Study) -> None:
        """Write ``report_<study>.csv`` (every trial) and, once a trial completed, ``best_<study>.yml`` (a YAML entry)."""
        os.makedirs(self.log_path, exist_ok=True)
        report_path = os.path.join(self.log_path, f"report_{self.study_name}.csv")
        study.trials_dataframe().to_csv(report_path, index=False)
        completed = [trial for trial in study.trials if trial.state == optuna.trial.TrialState.COMPLETE]
        if self.args.verbose >= 1:
            print(f"Number of finished trials: {len(study.trials)}; report: {report_path}")
        if not completed:
            return
        best = study.best_trial
        entry = {**self.hyperparams, **best.user_attrs["hyperparams"]}
        entry.pop("n_timesteps", None)
        source = os.path.relpath(self.args.conf_file or hyperparams_file(self.algo))
        if self.entry_n_timesteps is None:
            budget = f"the entry of {source} has no n_timesteps: set one, or pass -n when training"
        else:
            entry["n_timesteps"] = int(self.entry_n_timesteps)
            budget = f"n_timesteps below is the entry's full budget, {int(self.entry_n_timesteps)} (from {source})"
        best_path = os.path.join(self.log_path, f"best_{self.study_name}.yml")
        header = (
            f"# best trial {best.number} of study {self.study_name!r} "
            f"(value {best.value:.4g}, {len(completed)} completed trials)\n"
            f"# found with trials of {int(self.hyperparams['n_timesteps'])} env steps each; {budget}\n"
            f"# written {time.strftime('%Y-%m-%d %H:%M:%S')}; paste into hyperparams/{self.algo}.yml\n"
        )
        _dump_yaml(best_path, {self.env_id: entry}, header)
        if self.args.verbose >= 1:
            print(f"Best value {best.value:.4g} (trial {best.number}); hyperparameters: {best_path}")
