"""Team callbacks of the zoo: periodic evaluation (evaluations.npz, best team), checkpoints and Optuna reporting."""

import contextlib
import os
import tempfile
from collections.abc import Iterator

import numpy as np
import optuna
from stable_baselines3.common.callbacks import BaseCallback

from sb3_fdmarl import FDMARL, evaluate_team
from sb3_fdmarl.evaluation import check_n_envs
from sb3_fdmarl.team import EnvFn
from sb3_fdmarl.team.ray_engine import RayEngine

CHECKPOINT_PREFIX = "team_"
CHECKPOINT_SUFFIX = "_steps"
EVALUATION_KEYS = ("timesteps", "results", "ep_lengths", "agent_results", "successes", "trajectory_differences")


@contextlib.contextmanager
def playable(team: FDMARL, env_fn: EnvFn, scratch: str | None = None) -> Iterator[FDMARL]:
    """
    The team, or on ``engine="ray"`` (whose agents' parameters stay in their actors) a local copy loaded from the
    zips the actors save into a temporary folder inside ``scratch`` (the run folder: on a cluster, a folder every node
    sees; ``None``: the system's temporary folder). The copy is not a restart point of the team.
    """
    if not isinstance(team.engine, RayEngine):
        yield team
        return
    if scratch is not None:
        os.makedirs(scratch, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=scratch, prefix=".evaluation_") as folder:
        team.engine.save(team, os.path.join(folder, "team"), restart_point=False)
        yield FDMARL.load(os.path.join(folder, "team"), env_fn)


class TeamEvalCallback(BaseCallback):
    """
    Evaluate the team every ``eval_freq`` env steps on a separate env, like SB3's ``EvalCallback``.

    Each evaluation plays ``n_eval_episodes`` episodes reset with seeds ``eval_seed + i`` (the same layouts
    every time), records ``eval/*`` and the training team return ``rollout/ep_rew_mean`` in the team logger,
    saves ``evaluations.npz`` and, when the mean team return improves, the team into ``best_model_save_path``.

    ``evaluations.npz`` holds ``timesteps`` (n_evals,), ``results`` and ``ep_lengths`` (n_evals, n_episodes) of
    team returns and lengths, ``agents`` and ``agent_results`` (n_evals, n_agents, n_episodes), and, where the
    env reports them, ``successes`` and ``trajectory_differences`` (NaN for unsuccessful episodes).

    :param env_fn: Builds the evaluation env.
    :param n_eval_episodes: Episodes per evaluation.
    :param eval_freq: Env steps (summed over env copies, as ``team.num_timesteps``) between evaluations; <= 0
        disables them.
    :param log_path: Folder of ``evaluations.npz`` (``None``: not saved).
    :param best_model_save_path: Folder the best team is saved to (``None``: not saved).
    :param deterministic: Use the modes of the action and message distributions.
    :param eval_seed: Seed of the first evaluation episode.
    :param verbose: 1 prints one line per evaluation.
    :param n_eval_envs: Env copies that play the evaluation episodes side by side (``evaluate_team``'s ``n_envs``;
        deterministic evaluations equal those of one copy, up to float rounding).
    """

    model: FDMARL  # type: ignore[assignment]

    def __init__(
        self,
        env_fn: EnvFn,
        n_eval_episodes: int = 5,
        eval_freq: int = 10_000,
        log_path: str | None = None,
        best_model_save_path: str | None = None,
        deterministic: bool = True,
        eval_seed: int = 0,
        verbose: int = 1,
        n_eval_envs: int = 1,
    ):
        super().__init__(verbose)
        self.env_fn = env_fn
        self.n_eval_envs = n_eval_envs
        self.n_eval_episodes = n_eval_episodes
        self.eval_freq = eval_freq
        self.log_path = None if log_path is None else os.path.join(log_path, "evaluations.npz")
        self.best_model_save_path = best_model_save_path
        self.deterministic = deterministic
        self.eval_seed = eval_seed
        self.best_mean_reward = -np.inf
        self.last_mean_reward = -np.inf
        self.last_eval_timestep = 0
        self.evaluations: dict[str, list] = {key: [] for key in EVALUATION_KEYS}

    def _init_callback(self) -> None:
        check_n_envs(self.model, self.n_eval_envs)  # before training, not at the first evaluation
        if self.log_path is not None:
            os.makedirs(os.path.dirname(self.log_path), exist_ok=True)

    def restore(self, keep_until: int) -> None:
        """
        Continue the evaluations saved in ``log_path`` up to ``keep_until`` timesteps (when resuming a run): the next
        one comes ``eval_freq`` steps after the last kept one, as in the uninterrupted run (after step 0 when none
        was kept; ``keep_until`` itself when there is no ``log_path`` to tell).
        """
        self.last_eval_timestep = keep_until if self.log_path is None else 0
        if self.log_path is None or not os.path.isfile(self.log_path):
            return
        with np.load(self.log_path) as data:
            kept = data["timesteps"] <= keep_until
            for key in self.evaluations:
                if key in data:
                    self.evaluations[key] = list(data[key][kept])
        if self.evaluations["timesteps"]:
            self.last_eval_timestep = int(self.evaluations["timesteps"][-1])
        if self.evaluations["results"]:
            self.best_mean_reward = max(float(np.mean(results)) for results in self.evaluations["results"])
            self.last_mean_reward = float(np.mean(self.evaluations["results"][-1]))

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.num_timesteps - self.last_eval_timestep >= self.eval_freq:
            self.last_eval_timestep = self.num_timesteps
            self.evaluate()
            return self._continue_after_evaluation()
        return True

    def _continue_after_evaluation(self) -> bool:
        return True

    def evaluate(self) -> None:
        """Play the evaluation episodes now; log, save ``evaluations.npz`` and the best team."""
        with playable(self.model, self.env_fn, None if self.log_path is None else os.path.dirname(self.log_path)) as team:
            episodes = evaluate_team(
                team,
                self.env_fn,
                n_episodes=self.n_eval_episodes,
                deterministic=self.deterministic,
                seed=self.eval_seed,
                n_envs=self.n_eval_envs,
            )["episodes"]
        returns = np.array([episode["return"] for episode in episodes])
        lengths = np.array([episode["length"] for episode in episodes], dtype=np.int64)
        agents = list(self.model.possible_agents)
        agent_returns = np.array([[episode["agent_returns"][agent] for episode in episodes] for agent in agents])

        def metric(name: str) -> np.ndarray | None:
            if not any(name in episode["metrics"] for episode in episodes):
                return None
            return np.array([episode["metrics"].get(name, np.nan) for episode in episodes])

        successes, trajectory_differences = metric("success"), metric("trajectory_difference")
        if successes is not None and trajectory_differences is None:
            trajectory_differences = np.full(len(episodes), np.nan)
        self.evaluations["timesteps"].append(self.num_timesteps)
        self.evaluations["results"].append(returns)
        self.evaluations["ep_lengths"].append(lengths)
        self.evaluations["agent_results"].append(agent_returns)
        if successes is not None:
            self.evaluations["successes"].append(successes)
            self.evaluations["trajectory_differences"].append(trajectory_differences)
        if self.log_path is not None:
            arrays = {key: np.array(values) for key, values in self.evaluations.items() if values}
            np.savez(self.log_path, agents=np.array(agents), **arrays)

        self.last_mean_reward = float(returns.mean())
        self.logger.record("eval/mean_reward", self.last_mean_reward)
        self.logger.record("eval/std_reward", float(returns.std()))
        self.logger.record("eval/mean_ep_length", float(lengths.mean()))
        for agent, values in zip(agents, agent_returns, strict=True):
            self.logger.record(f"eval/{agent}/mean_reward", float(values.mean()))
        if successes is not None:
            self.logger.record("eval/success_rate", float(successes.mean()))
            if not np.isnan(trajectory_differences).all():
                self.logger.record("eval/trajectory_difference", float(np.nanmean(trajectory_differences)))
        if self.model.ep_info_buffer:
            self.logger.record("rollout/ep_rew_mean", float(np.mean([info["r"] for info in self.model.ep_info_buffer])))
            self.logger.record("rollout/ep_len_mean", float(np.mean([info["l"] for info in self.model.ep_info_buffer])))
        self.logger.record("time/total_timesteps", self.num_timesteps)
        self.logger.dump(self.num_timesteps)
        if self.verbose >= 1:
            success = "" if successes is None else f", success {successes.mean():.2f}"
            team_return = f"team return {returns.mean():.2f} +/- {returns.std():.2f}"
            print(f"Eval num_timesteps={self.num_timesteps}, {team_return}{success}")
        if self.last_mean_reward > self.best_mean_reward:
            self.best_mean_reward = self.last_mean_reward
            if self.best_model_save_path is not None:
                self.model.save(self.best_model_save_path)


class TrialEvalCallback(TeamEvalCallback):
    """
    :class:`TeamEvalCallback` that reports each mean team return to an Optuna trial and stops a pruned trial.

    :param trial: The running trial.
    :param kwargs: Forwarded to :class:`TeamEvalCallback`.
    """

    def __init__(self, trial: optuna.Trial, env_fn: EnvFn, **kwargs):
        super().__init__(env_fn, **kwargs)
        self.trial = trial
        self.eval_idx = 0
        self.is_pruned = False

    def _continue_after_evaluation(self) -> bool:
        self.eval_idx += 1
        self.trial.report(self.last_mean_reward, self.eval_idx)
        self.is_pruned = self.trial.should_prune()
        return not self.is_pruned


class TeamCheckpointCallback(BaseCallback):
    """
    Save the team every ``save_freq`` env steps into ``<save_path>/team_<num_timesteps>_steps/``.

    A checkpoint is written to a temporary folder and renamed, so a killed run never leaves a partial one.

    :param save_freq: Env steps (as ``team.num_timesteps``) between checkpoints.
    :param save_path: Folder of the checkpoints.
    :param verbose: 1 prints the path of every checkpoint.
    """

    model: FDMARL  # type: ignore[assignment]

    def __init__(self, save_freq: int, save_path: str, verbose: int = 0):
        super().__init__(verbose)
        self.save_freq = save_freq
        self.save_path = save_path
        self.last_save_timestep = 0

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last_save_timestep >= self.save_freq:
            self.last_save_timestep = self.num_timesteps
            path = os.path.join(self.save_path, f"{CHECKPOINT_PREFIX}{self.num_timesteps}{CHECKPOINT_SUFFIX}")
            self.model.save(path)  # FDMARL.save writes a temporary folder and renames it
            if self.verbose >= 1:
                print(f"Saving team checkpoint to {path}")
        return True


def latest_checkpoint(save_path: str) -> tuple[int, str] | None:
    """``(num_timesteps, folder)`` of the newest complete checkpoint in ``save_path``, or ``None``."""
    found = []
    if os.path.isdir(save_path):
        for name in os.listdir(save_path):
            steps = name[len(CHECKPOINT_PREFIX) : -len(CHECKPOINT_SUFFIX)]
            folder = os.path.join(save_path, name)
            named = name.startswith(CHECKPOINT_PREFIX) and name.endswith(CHECKPOINT_SUFFIX) and steps.isdigit()
            if named and os.path.isfile(os.path.join(folder, "manifest.json")):
                found.append((int(steps), folder))
    return max(found) if found else None
