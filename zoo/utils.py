"""Small helpers shared by the zoo scripts: errors, schedules, ``key:value`` parsing, run folders."""

import argparse
import glob
import os
import re
from typing import Any

import torch as th
import yaml
from stable_baselines3.common.utils import LinearSchedule


class ZooError(Exception):
    """A user error (bad id, key or value): the scripts print its message on one line and exit with code 2."""


def linear_schedule(initial_value: float) -> LinearSchedule:
    """
    Linear schedule from ``initial_value`` (start of training) to 0 (end), as in rl-zoo; SB3's ``LinearSchedule``,
    so a saved agent describes it in plain JSON and loads without unpickling.

    :param initial_value: value at ``progress_remaining == 1``
    :return: ``progress_remaining -> progress_remaining * initial_value``
    """
    return LinearSchedule(start=initial_value, end=0.0, end_fraction=1.0)


def parse_value(text: str) -> Any:
    """Parse the value of a ``key:value`` command-line pair with YAML's safe loader (``1e-3``, ``[64, 64]``, ``true``)."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ZooError(f"cannot parse value {text!r}: {str(error).splitlines()[0]}") from None
    if isinstance(value, str) and re.fullmatch(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+", value):
        return float(value)  # YAML 1.1 reads "1e-3" (no dot) as a string
    return value


class StoreDict(argparse.Action):
    """argparse action turning ``key1:value1 key2:value2`` into a dict (values parsed by :func:`parse_value`)."""

    def __call__(
        self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option_string: Any = None
    ) -> None:
        parsed = {}
        for pair in values:
            key, separator, value = pair.partition(":")
            if not separator or not key:
                raise argparse.ArgumentError(self, f"expects key:value pairs, got {pair!r}")
            try:
                parsed[key] = parse_value(value)
            except ZooError as error:
                raise argparse.ArgumentError(self, f"{key}: {error}") from None
        setattr(namespace, self.dest, parsed)


def device_error(device: str) -> str | None:
    """Why ``device`` is not a torch device name (SB3's ``"auto"`` included), or ``None`` when it is one."""
    if device == "auto":
        return None
    try:
        th.device(device)
    except (RuntimeError, ValueError):
        return f"--device {device!r} is not a torch device; e.g. auto, cpu, cuda, cuda:1"
    return None


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line on stderr (no usage block), exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def get_latest_run_id(log_path: str, env_id: str) -> int:
    """Highest ``N`` among the folders ``<log_path>/<env_id>_<N>`` (0 when there is none)."""
    max_run_id = 0
    for path in glob.glob(os.path.join(glob.escape(log_path), f"{glob.escape(env_id)}_[0-9]*")):
        suffix = os.path.basename(path)[len(env_id) + 1 :]
        if suffix.isdigit():
            max_run_id = max(max_run_id, int(suffix))
    return max_run_id
