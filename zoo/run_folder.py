"""What a resumed run reads from its folder: ``<env>/args.yml`` and ``<env>/config.yml``, checked key by key."""

import os
import sys
from collections.abc import Callable
from typing import Any

import torch as th

from zoo.algos import ALGOS
from zoo.hyperparams import Check, validate
from zoo.utils import RESTORE_HINT, ZooError, device_error, read_run_file

MAX_RUN_SEED = 2**31 - 1
"""The largest ``--seed``: the run derives agents', envs', evaluations' and samplers' seeds from it by small offsets."""
LATER_ARGUMENTS = {"n_eval_envs": 1}  # defaults of arguments added after a resumable run may have been written


def _is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_device(value: Any) -> bool:
    if not isinstance(value, str):
        return False
    try:
        th.device(value)
    except (RuntimeError, ValueError):
        return value == "auto"
    return True


def _argument(valid: Callable[[Any], bool], expected: str) -> Check:
    return lambda value: None if valid(value) else expected


RESUME_ARGUMENTS: dict[str, Check] = {
    "algo": _argument(lambda value: value in ALGOS, f"one of {', '.join(ALGOS)}"),
    "env": _argument(lambda value: isinstance(value, str), "an env id"),
    "log_folder": _argument(lambda value: isinstance(value, str), "a folder"),
    "seed": _argument(lambda value: _is_integer(value) and 0 <= value <= MAX_RUN_SEED, f"an integer in [0, {MAX_RUN_SEED}]"),
    "device": _argument(_is_device, "a torch device name (auto, cpu, cuda, cuda:1)"),
    "eval_freq": _argument(_is_integer, "an integer"),
    "eval_episodes": _argument(lambda value: _is_integer(value) and value >= 1, "an integer >= 1"),
    "n_eval_envs": _argument(lambda value: _is_integer(value) and value >= 1, "an integer >= 1"),
    "save_freq": _argument(_is_integer, "an integer"),
    "log_interval": _argument(lambda value: _is_integer(value) and value >= 1, "an integer >= 1"),
    "tensorboard_log": _argument(lambda value: value is None or isinstance(value, str), "null or a folder"),
    "progress": _argument(lambda value: isinstance(value, bool), "true or false"),
    "verbose": _argument(_is_integer, "an integer"),
}
"""The arguments a resumed run reads from its ``args.yml``, with their checks."""


def read_run_folder(run_folder: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """
    The arguments and hyperparameters of an earlier run, checked.

    A run recorded on a CUDA (or MPS) device that this machine lacks resumes on the CPU, with a warning on stderr.

    :param run_folder: ``logs/<algo>/<env>_<N>``
    :return: the arguments of its ``args.yml`` (with defaults for arguments added since) and its ``config.yml``
    :raises ZooError: when ``run_folder`` is not a run folder, or one of its files is not valid YAML, not a mapping,
        lacks a key or holds a bad value (the message names the file)
    """
    if not os.path.isdir(run_folder):
        raise ZooError(f"--resume: {run_folder} is not a folder")
    names = sorted(os.listdir(run_folder))
    params = [name for name in names if os.path.isfile(os.path.join(run_folder, name, "args.yml"))]
    if len(params) != 1:
        raise ZooError(f"--resume: {run_folder} is not a zoo run folder (expected one <env>/args.yml)")
    args_path, config_path = (os.path.join(run_folder, params[0], name) for name in ("args.yml", "config.yml"))
    required = [name for name in RESUME_ARGUMENTS if name not in LATER_ARGUMENTS]
    saved = {**LATER_ARGUMENTS, **read_run_file(args_path, required)}
    for name, check in RESUME_ARGUMENTS.items():
        if (expected := check(saved[name])) is not None:
            raise ZooError(f"{args_path}: {name} must be {expected}, got {saved[name]!r}: {RESTORE_HINT}")
    if saved["env"] != params[0]:
        raise ZooError(f"{args_path}: env {saved['env']!r} is not the env of its folder, {params[0]!r}: {RESTORE_HINT}")
    if device_error(saved["device"]) is not None:
        device = saved["device"]
        print(f"warning: {args_path} records device {device!r}, not available here: resuming on the cpu", file=sys.stderr)
        saved["device"] = "cpu"
    hyperparams = read_run_file(config_path, required=["n_timesteps"])
    try:
        validate(hyperparams, saved["algo"], config_path)
    except ZooError as error:
        raise ZooError(f"{error}: {RESTORE_HINT}") from None
    return saved, hyperparams
