"""The cells of the generated result tables: the runs a cell reads from its files, and how its numbers are written."""

from __future__ import annotations

import json
import statistics
from dataclasses import dataclass
from typing import Any

from benchmarks.common import RESULTS_DIR

CONTENT = "content_value"  # in the row's metric: success (a share) or return
LEGACY_METHOD_NAMES = {"fdmarl_paper": "fdmarl"}
"""Results written before 2026-12-24 call the paper's method ``fdmarl_paper``: it is read as ``fdmarl``."""


@dataclass(frozen=True)
class Row:
    """One task at one budget: the files each method's cell reads (globs under ``benchmarks/results``)."""

    task: str
    budget: str
    metric: str  # "success" (in %) or "return"
    files: dict[str, tuple[str, ...]]


def seeds_glob(pattern: str, seeds: range) -> tuple[str, ...]:
    return tuple(pattern.format(seed) for seed in seeds)


def read(name: str) -> dict[str, Any]:
    return json.loads((RESULTS_DIR / name).read_text())


def runs_of(row: Row, method: str) -> list[tuple[str, dict[str, Any]]]:
    """(file, run) of every learner run of ``method`` on the row's task in the cell's files, by seed."""
    found: dict[int, tuple[str, dict[str, Any]]] = {}
    for name in row.files.get(method, ()):
        for run in read(name)["runs"]:
            if run.get("kind") == "reference" or run.get("task") != row.task:
                continue
            if LEGACY_METHOD_NAMES.get(run["method"], run["method"]) == method:
                found.setdefault(run["seed"], (name, run))
    return [found[seed] for seed in sorted(found)]


def value(run: dict[str, Any], key: str, metric: str) -> float:
    return 100 * run[key] if metric == "success" else run[key]


def fmt(number: float, metric: str) -> str:
    return f"{number:.1f}" if metric == "success" else f"{number:.2f}"


def summary(numbers: list[float], metric: str) -> str:
    spread = f" ± {fmt(statistics.stdev(numbers), metric)}" if len(numbers) > 1 else ""
    return f"{fmt(statistics.fmean(numbers), metric)}{spread}"


def curve_point(run: dict[str, Any], steps: int, key: str = "success_deterministic") -> float | None:
    """
    The run's curve value ``key`` at ``steps`` env steps: the curve point nearest to it within 1 % (a point lands on
    a multiple of the env steps per rollout, e.g. 200,004 for 200k).
    """
    curve = run.get("curve") or {}
    points = [
        (abs(env_steps - steps), value)
        for env_steps, value in zip(curve.get("env_steps", []), curve.get(key, []), strict=False)
        if abs(env_steps - steps) <= 0.01 * steps
    ]
    return min(points, key=lambda point: point[0])[1] if points else None


def curve_cells(
    runs: list[dict[str, Any]], points_at: list[int], key: str = "success_deterministic", scale: float = 100
) -> list[str]:
    """
    One cell per env-step count of ``points_at``: the mean of the runs' curve points there (times ``scale``: 100 for a
    success in %) and the number of runs that recorded one, ``-`` where none did.
    """
    cells = []
    for steps in points_at:
        points = [point for run in runs if (point := curve_point(run, steps, key)) is not None]
        cells.append(f"{scale * statistics.fmean(points):.1f} ({len(points)})" if points else "-")
    return cells


def speed_cell(runs: list[dict[str, Any]]) -> str:
    """The median training speed (env steps per second) of the runs that recorded one, ``-`` if none did."""
    speeds = [run["env_steps_per_s"] for run in runs if run.get("env_steps_per_s")]
    return f"{statistics.median(speeds):,.0f}" if speeds else "-"
