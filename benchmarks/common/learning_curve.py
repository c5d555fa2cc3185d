"""
Learning curves for the benchmarks: the team evaluated every N env steps of its training.

The evaluations are :class:`zoo.callbacks.TeamEvalCallback` runs on a separate env, deterministic and sampled, on
the same episodes (seeds ``eval_seed + i``) at every point. The sampled evaluation draws from the global torch
generator, so a run with a curve does not follow the random stream of the same run without one.
"""

import os
from typing import Any

import numpy as np

from sb3_fdmarl.team import EnvFn
from zoo.callbacks import TeamEvalCallback

CURVE_MODES = ("deterministic", "sampled")


def curve_callbacks(
    env_fn: EnvFn, every: int, episodes: int, eval_seed: int, n_envs: int = 1, log_path: str | None = None
) -> dict[str, TeamEvalCallback]:
    """
    One evaluation callback per mode (none when ``every <= 0``).

    :param env_fn: builds the evaluation env
    :param every: env steps (summed over env copies) between evaluations
    :param episodes: episodes per evaluation
    :param eval_seed: seed of the first evaluation episode
    :param n_envs: env copies that play an evaluation's episodes side by side
    :param log_path: folder of each mode's ``curve_<mode>/evaluations.npz`` (``None``: not saved), what a resumed run
        continues (``TeamEvalCallback.restore``)
    :return: the callbacks by mode, to pass to ``FDMARL.learn`` and then to :func:`curve_record`
    """
    if every <= 0:
        return {}
    return {
        mode: TeamEvalCallback(
            env_fn,
            episodes,
            every,
            log_path=None if log_path is None else os.path.join(log_path, f"curve_{mode}"),
            deterministic=mode == "deterministic",
            eval_seed=eval_seed,
            verbose=0,
            n_eval_envs=n_envs,
        )
        for mode in CURVE_MODES
    }


def curve_record(callbacks: dict[str, TeamEvalCallback], metric: str, name: str | None = None) -> dict[str, Any]:
    """
    The curve of a finished run, for its JSON record.

    :param callbacks: the callbacks of :func:`curve_callbacks`, after training
    :param metric: ``"success"`` (mean of the episodes' success flags) or ``"return"`` (mean team return)
    :param name: the metric's name in the record (default ``metric``), e.g. ``"win_rate"``
    :return: ``episodes``, ``env_steps`` and ``<name>_<mode>`` for each mode
    """
    if metric not in ("success", "return"):
        raise ValueError(f"metric must be 'success' or 'return', not {metric!r}")
    source = "successes" if metric == "success" else "results"
    first = next(iter(callbacks.values()))
    return {
        "episodes": first.n_eval_episodes,
        "env_steps": [int(step) for step in first.evaluations["timesteps"]],
        **{
            f"{name or metric}_{mode}": [float(np.mean(values)) for values in callback.evaluations[source]]
            for mode, callback in callbacks.items()
        },
    }
