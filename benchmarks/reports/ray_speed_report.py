"""
The Ray engine's training speed beside the stacked and loop engines: ``docs/results_ray.md``.

    python -m benchmarks.reports.results_report    # writes this page with the others

Read from ``benchmarks/results/ray_engine_speed*.json`` (``benchmarks.runners.ray_engine_speed``), one table per file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from benchmarks.common import REPOSITORY, RESULTS_DIR

PAGE = REPOSITORY / "docs" / "results_ray.md"


def _file_lines(name: str, report: dict[str, Any]) -> list[str]:
    engines = list(next(iter(report["env_steps_per_s"].values())))
    others = [engine for engine in engines if engine != "ray"]
    lines = [
        f"## `{name}`",
        "",
        f"Commit `{report['commit'][:7]}`, {report['date']}; {report['settings']['repeats']} repeats of "
        f"{report['settings']['timesteps']} env steps per case; the Ray engine's actors on a cluster of "
        f"{report.get('ray_nodes', '?')} node(s), {report['settings']['ray_cpus_per_agent']} CPU reserved per actor. "
        f"{report.get('note', '')}".rstrip(),
        "",
        "| task | env copies | "
        + " | ".join(f"{engine} env steps/s" for engine in engines)
        + " | "
        + " | ".join(f"ray / {engine}" for engine in others)
        + " |",
        "|---|---|" + "---|" * (len(engines) + len(others)),
    ]
    for task, rates in report["env_steps_per_s"].items():
        ratios = report["ray_over"].get(task, {})
        lines.append(
            f"| {task} | {report['teams']['n_envs'][task]} | "
            + " | ".join(f"{rates[engine]:,.0f}" for engine in engines)
            + " | "
            + " | ".join(f"{ratios[engine]:.2f}" if engine in ratios else "-" for engine in others)
            + " |"
        )
    split, round_trips = report.get("ray_wall_split_s", {}), report.get("ray_round_trip_ms", {})
    for task, times in split.items():
        total = sum(times.values())
        if total > 0:
            parts = ", ".join(f"{key} {100 * value / total:.0f} %" for key, value in times.items())
            lines += [
                "",
                f"{task} on Ray, where the driver's wall time goes: {parts}; an empty call to every actor "
                f"takes {round_trips.get(task, float('nan')):.1f} ms.",
            ]
    if report["targets"]:
        lines += [
            "",
            "Targets: "
            + "; ".join(
                f"{key}: {value['measured']:.2f}, {'met' if value['met'] else 'not met'}"
                for key, value in report["targets"].items()
            )
            + ".",
        ]
    return lines


def page(results: Path = RESULTS_DIR) -> str:
    lines = [
        "# Training speed on Ray",
        "",
        "Written by `python -m benchmarks.reports.results_report` from `benchmarks/results/ray_engine_speed*.json` "
        "(`benchmarks.runners.ray_engine_speed`): `fdmarl` teams (8 message dims, influence reward 0.1) trained on the "
        'stacked and loop engines in one process and on `engine="ray"` (every agent in a Ray actor of its own), '
        "measured side by side in one run; medians of the env steps per wall-clock second and of the per-repeat "
        "ratios. [Engines](engines.md) says what each engine does.",
    ]
    files = sorted(results.glob("ray_engine_speed*.json"))
    for path in files:
        lines += ["", *_file_lines(path.name, json.loads(path.read_text()))]
    if not files:
        lines += ["", "No measurement yet."]
    return "\n".join(lines) + "\n"
