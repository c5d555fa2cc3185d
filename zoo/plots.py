"""Read zoo log folders and aggregate learning curves over seeds (used by the notebooks)."""

import os
from dataclasses import dataclass

import numpy as np
import pandas as pd
import yaml
from matplotlib.axes import Axes

from zoo.exp_manager import AGENTS_FOLDER

TIMESTEPS = "timesteps"


@dataclass
class Run:
    """One training run ``<log_folder>/<algo>/<env>_<N>/``."""

    algo: str
    env_id: str
    run_id: int
    seed: int
    path: str


def find_runs(log_folders: list[str] | str, algo: str | None = None, env_id: str | None = None) -> list[Run]:
    """
    Every run under the log folders (optionally of one algo and env), found through their ``<env>/args.yml``.

    :param log_folders: One or more ``-f`` folders of ``zoo.train``.
    :param algo: Keep only runs of this algo.
    :param env_id: Keep only runs of this env id.
    """
    runs = []
    for log_folder in [log_folders] if isinstance(log_folders, str) else log_folders:
        for algo_name in sorted(os.listdir(log_folder)) if os.path.isdir(log_folder) else []:
            algo_path = os.path.join(log_folder, algo_name)
            for run_name in sorted(os.listdir(algo_path)) if os.path.isdir(algo_path) else []:
                env_name, _, run_id = run_name.rpartition("_")
                args_path = os.path.join(algo_path, run_name, env_name, "args.yml")
                if not (run_id.isdigit() and os.path.isfile(args_path)):
                    continue
                if (algo is not None and algo_name != algo) or (env_id is not None and env_name != env_id):
                    continue
                with open(args_path) as file:
                    seed = yaml.safe_load(file)["seed"]
                runs.append(Run(algo_name, env_name, int(run_id), seed, os.path.join(algo_path, run_name)))
    return runs


def load_evaluations(run: Run) -> pd.DataFrame:
    """
    ``evaluations.npz`` of a run, one row per evaluation: ``timesteps``, ``team_return``, ``<agent>_return``,
    ``ep_length`` and, where reported, ``success`` and ``trajectory_difference`` (means over the episodes).
    """
    with np.load(os.path.join(run.path, "evaluations.npz")) as data:
        frame = pd.DataFrame({TIMESTEPS: data["timesteps"], "team_return": data["results"].mean(axis=1)})
        frame["ep_length"] = data["ep_lengths"].mean(axis=1)
        for index, agent in enumerate(data["agents"]):
            frame[f"{agent}_return"] = data["agent_results"][:, index].mean(axis=1)
        if "successes" in data:
            frame["success"] = data["successes"].mean(axis=1)
            differences = data["trajectory_differences"]
            frame["trajectory_difference"] = [np.nanmean(row) if not np.isnan(row).all() else np.nan for row in differences]
    return frame


def load_agent_progress(run: Run) -> dict[str, pd.DataFrame]:
    """Each agent's ``progress.csv`` (SB3 logger keys, e.g. ``rollout/ep_rew_mean``), with a ``timesteps`` column."""
    agents_path = os.path.join(run.path, AGENTS_FOLDER)
    progress = {}
    for agent_id in sorted(os.listdir(agents_path)):
        frame = pd.read_csv(os.path.join(agents_path, agent_id, "progress.csv"))
        progress[agent_id] = frame.assign(**{TIMESTEPS: frame["time/total_timesteps"]})
    return progress


def mean_std_over_seeds(frames: list[pd.DataFrame], column: str, n_points: int = 100) -> pd.DataFrame:
    """
    Mean and standard deviation of ``column`` over runs, each run linearly interpolated on a common grid of
    ``timesteps`` (the range all runs cover).

    :return: Columns ``timesteps``, ``mean``, ``std``, ``n`` (number of runs).
    """
    curves = [frame[[TIMESTEPS, column]].dropna() for frame in frames]
    curves = [curve for curve in curves if len(curve)]
    if not curves:
        return pd.DataFrame({TIMESTEPS: [], "mean": [], "std": [], "n": []})
    start = max(curve[TIMESTEPS].min() for curve in curves)
    end = min(curve[TIMESTEPS].max() for curve in curves)
    grid = np.linspace(start, end, n_points) if end > start else np.array([end])
    values = np.stack([np.interp(grid, curve[TIMESTEPS], curve[column]) for curve in curves])
    return pd.DataFrame({TIMESTEPS: grid, "mean": values.mean(0), "std": values.std(0), "n": len(curves)})


def plot_mean_std(ax: Axes, curve: pd.DataFrame, label: str) -> None:
    """Plot a :func:`mean_std_over_seeds` curve as a line with a mean +/- std band."""
    line = ax.plot(curve[TIMESTEPS], curve["mean"], label=f"{label} (n={int(curve['n'].max()) if len(curve) else 0})")[0]
    low, high = curve["mean"] - curve["std"], curve["mean"] + curve["std"]
    ax.fill_between(curve[TIMESTEPS], low, high, color=line.get_color(), alpha=0.2)
