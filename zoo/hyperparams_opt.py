"""Optuna samplers of the hyperparameters of each algo; they return raw YAML values (``lin_<x>`` schedules)."""

from collections.abc import Callable
from typing import Any

import optuna

COMM_DIMS = [2, 4, 8, 16, 18]  # the paper uses 8 and 18


def sample_ia2c_params(trial: optuna.Trial) -> dict[str, Any]:
    """A2C hyperparameters of every agent: rollout length, learning rate (constant or linear), gamma, GAE, entropy."""
    learning_rate = trial.suggest_float("learning_rate", 1e-5, 1e-2, log=True)
    lr_schedule = trial.suggest_categorical("lr_schedule", ["constant", "linear"])
    return {
        "n_steps": trial.suggest_categorical("n_steps", [5, 8, 16, 32]),
        "learning_rate": learning_rate if lr_schedule == "constant" else f"lin_{learning_rate}",
        "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99, 0.995]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 1.0]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-5, 0.1, log=True),
    }


def sample_fdmarl_noinf_params(trial: optuna.Trial) -> dict[str, Any]:
    """:func:`sample_ia2c_params` plus the channel: message length and message entropy coefficient."""
    return {
        **sample_ia2c_params(trial),
        "comm_dim": trial.suggest_categorical("comm_dim", COMM_DIMS),
        "comm_ent_coef": trial.suggest_float("comm_ent_coef", 1e-5, 0.1, log=True),
    }


def sample_fdmarl_params(trial: optuna.Trial) -> dict[str, Any]:
    """:func:`sample_fdmarl_noinf_params` plus the influence reward weight (log-uniform)."""
    return {**sample_fdmarl_noinf_params(trial), "influence_coef": trial.suggest_float("influence_coef", 1e-3, 1.0, log=True)}


def sample_fdmarl_grounded_params(trial: optuna.Trial) -> dict[str, Any]:
    """:func:`sample_ia2c_params` plus the message length (the grounded channel has no message policy gradient)."""
    return {**sample_ia2c_params(trial), "comm_dim": trial.suggest_categorical("comm_dim", COMM_DIMS)}


def sample_fdmarl_grounded_influence_params(trial: optuna.Trial) -> dict[str, Any]:
    """:func:`sample_fdmarl_grounded_params` plus the influence weight and the message policy gradient's weight."""
    return {
        **sample_fdmarl_grounded_params(trial),
        "influence_coef": trial.suggest_float("influence_coef", 1e-2, 10.0, log=True),
        "comm_coef": trial.suggest_float("comm_coef", 1e-3, 1.0, log=True),
    }


HYPERPARAMS_SAMPLER: dict[str, Callable[[optuna.Trial], dict[str, Any]]] = {
    "fdmarl": sample_fdmarl_params,
    "fdmarl_noinf": sample_fdmarl_noinf_params,
    "fdmarl_grounded": sample_fdmarl_grounded_params,
    "fdmarl_grounded_influence": sample_fdmarl_grounded_influence_params,
    "ia2c": sample_ia2c_params,
}
