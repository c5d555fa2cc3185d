"""Small helpers shared by the zoo scripts: errors, schedules, ``key:value`` parsing, run folders."""

import argparse
import glob
import os
import re
from collections.abc import Iterable
from typing import Any

import torch as th
import yaml
from stable_baselines3.common.utils import LinearSchedule, get_device

RESTORE_HINT = "restore it or start a new run"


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


def _unavailable(device: str, backend: str, probe: str) -> str:
    return f"--device {device}: {backend} is not available here ({probe} is False); use --device cpu or auto"


def device_error(device: str) -> str | None:
    """
    Why ``device`` cannot run the agents here, or ``None`` when it can (SB3's ``"auto"`` included): not a torch device
    name, or a CUDA / MPS device on a machine without one (SB3 would silently train on the CPU instead).

    :param device: the value of ``--device``
    """
    if device == "auto":
        return None
    try:
        parsed = th.device(device)
    except (RuntimeError, ValueError):
        return f"--device {device!r} is not a torch device; e.g. auto, cpu, cuda, cuda:1"
    if parsed.type == "cuda" and not th.cuda.is_available():
        return _unavailable(device, "CUDA", "torch.cuda.is_available()")
    if parsed.type == "mps" and not th.backends.mps.is_available():
        return _unavailable(device, "MPS", "torch.backends.mps.is_available()")
    if parsed.type == "cuda" and parsed.index is not None and parsed.index >= (count := th.cuda.device_count()):
        return f"--device {device}: this machine has {count} CUDA device(s), cuda:0 to cuda:{count - 1}"
    return None


def resolved_device(device: str) -> str:
    """
    The device the agents run on for ``--device device`` (``"auto"``: ``"cuda"`` where CUDA is available, else ``"cpu"``).

    :param device: a device name that :func:`device_error` accepts
    """
    return str(get_device(device))


def _yaml_problem(error: yaml.YAMLError) -> str:
    mark, problem = getattr(error, "problem_mark", None), getattr(error, "problem", None)
    if mark is not None and problem:
        return f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
    return str(error).strip().splitlines()[0]


def read_run_file(path: str, required: Iterable[str] = ()) -> dict[str, Any]:
    """
    A run folder's saved ``config.yml`` or ``args.yml``.

    :param path: the file
    :param required: keys it must hold
    :return: its mapping
    :raises ZooError: when the file cannot be read, is not YAML, does not hold a mapping of names or lacks a required key
        (the message names the file and what is wrong)
    """
    try:
        with open(path, encoding="utf-8") as file:
            content = yaml.safe_load(file)
    except OSError as error:
        raise ZooError(f"cannot read {path}: {error.strerror}") from None
    except UnicodeDecodeError:
        raise ZooError(f"{path} is not UTF-8 text: {RESTORE_HINT}") from None
    except yaml.YAMLError as error:
        raise ZooError(f"{path} is not valid YAML ({_yaml_problem(error)}): {RESTORE_HINT}") from None
    if content is None:
        raise ZooError(f"{path} is empty: {RESTORE_HINT}")
    if not isinstance(content, dict) or not all(isinstance(key, str) for key in content):
        got = f"a {type(content).__name__}" if not isinstance(content, dict) else "non-string keys"
        raise ZooError(f"{path} must hold a mapping of names to values, got {got}: {RESTORE_HINT}")
    missing = [key for key in required if key not in content]
    if missing:
        raise ZooError(f"{path} has no {', '.join(missing)}: {RESTORE_HINT}")
    return content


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
