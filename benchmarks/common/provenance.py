"""Where a benchmark result comes from: the git commit and the machine, shared by the benchmark scripts."""

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import stable_baselines3
import torch as th

import sb3_fdmarl
from benchmarks.common import REPOSITORY


def git(*command: str) -> str:
    """Output of ``git <command>`` in this repository, or ``"unknown"`` when git cannot answer."""
    try:
        out = subprocess.run(["git", *command], capture_output=True, text=True, check=True, cwd=REPOSITORY)
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out.stdout.strip()


def git_commit() -> str:
    """The commit of the code that runs (read it before training, not after)."""
    return git("rev-parse", "HEAD")


def machine_info(**extra: Any) -> dict[str, Any]:
    """Platform, CPU and library versions, plus ``extra`` entries of the calling benchmark."""
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": th.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "sb3_fdmarl": sb3_fdmarl.__version__,
        **extra,
    }


def command_line() -> str:
    """
    The command that runs this process, as typed at the repository root: ``python -m benchmarks.<group>.<name> ARGS``
    for a benchmark module (the main module's name), else the script's path and its arguments.
    """
    spec = getattr(sys.modules["__main__"], "__spec__", None)
    program = f"python -m {spec.name}" if spec is not None else f"python {sys.argv[0]}"
    return " ".join([program, *sys.argv[1:]])


def report_header(benchmark: str, args: argparse.Namespace, **machine_extra: Any) -> dict[str, Any]:
    """
    The first entries of a benchmark's JSON report: its name, the date, the commit and the tracked files that differ
    from it, the machine (plus ``machine_extra``), the command line and the parsed ``args`` (paths as strings).

    :param benchmark: the benchmark's name (the report's ``benchmark`` entry)
    :param args: the script's parsed arguments
    :param machine_extra: more entries for the report's ``machine`` (e.g. ``torch_threads=1``)
    """
    return {
        "benchmark": benchmark,
        "date": time.strftime("%Y-%m-%d"),
        "commit": git_commit(),
        "modified_tracked_files": git("status", "--porcelain", "--untracked-files=no").splitlines(),
        "machine": machine_info(**machine_extra),
        "command": command_line(),
        "settings": {key: str(value) if isinstance(value, Path) else value for key, value in vars(args).items()},
    }


def write_report(report: dict[str, Any], out: Path, start: float) -> None:
    """Stamp ``report`` with its wall time since ``start`` (``time.perf_counter``), write it to ``out`` as JSON, say so."""
    report["wall_s"] = round(time.perf_counter() - start, 1)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {out} in {report['wall_s']:.0f} s")
