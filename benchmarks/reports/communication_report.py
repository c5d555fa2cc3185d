"""
The report of ``benchmarks.runners.communication``: per-task summaries over seeds, issue 8's targets, the printed tables
and the estimated wall time of the full run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from benchmarks.common.communication_setup import METHODS, PAPER, TASKS
from benchmarks.references.communication_references import REFERENCES

SUMMARY_KEYS = (
    "success",
    "success_sampled",
    "return",
    "return_sampled",
    "channel_value",
    "content_value",
    "channel_value_sampled",
    "content_value_sampled",
    "env_steps",
    "train_wall_s",
    "train_cpu_s",
    "env_steps_per_s",
    "eval_wall_s",
)


def summarize(runs: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """Mean and std over seeds of every number in ``SUMMARY_KEYS``, per task and method."""
    summary: dict[str, dict[str, dict[str, Any]]] = {}
    for task_id in TASKS:  # references in REFERENCES' order, then methods in METHODS' order
        names = [*REFERENCES[task_id], *METHODS]
        for name in names:
            kinds = [run["kind"] for run in runs if run["task"] == task_id and run["method"] == name]
            if kinds:
                summary.setdefault(task_id, {})[name] = {"kind": kinds[0], "seeds": []}
    for task, methods in summary.items():
        for method, row in methods.items():
            group = [run for run in runs if run["task"] == task and run["method"] == method]
            row["seeds"] = sorted(run["seed"] for run in group)
            for key in SUMMARY_KEYS:
                values = [run[key] for run in group if run.get(key) is not None]
                if values:
                    row[key] = {"mean": float(np.mean(values)), "std": float(np.std(values)), "n": len(values)}
    return summary


def channel_summary(result: dict[str, Any]) -> dict[str, dict[str, float] | None]:
    """Success and team return with live / zero / shuffled messages, and their channel and content values."""
    out: dict[str, dict[str, float] | None] = {}
    for name in ("success", "return"):
        values = {}
        for mode, evaluation in result["evaluations"].items():
            if name == "return":
                values[mode] = evaluation["episode_return"]["mean"]
            elif "success" in evaluation["metrics"]:
                values[mode] = evaluation["metrics"]["success"]["mean"]
        if len(values) < 3:
            out[name] = None
            continue
        out[name] = {
            **values,
            "channel_value": values["live"] - values["zero"],
            "content_value": values["live"] - values["shuffle"],
        }
    return out


def _mean(row: dict[str, Any] | None, key: str) -> float | None:
    return None if row is None or key not in row else row[key]["mean"]


def check_targets(task_id: str, rows: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Issue 8's targets for every FD-MARL method of a task (deterministic evaluation): {method: {criterion: ok}}."""
    checks: dict[str, dict[str, Any]] = {}
    if TASKS[task_id].partner_observations:  # a privileged reference task: issue 8's targets are not for it
        return checks
    ia2c = _mean(rows.get("ia2c"), "success" if TASKS[task_id].metric == "success" else "return")
    for method, row in rows.items():
        if row["kind"] != "learner" or METHODS.get(method, {}).get("comm_dim", PAPER["comm_dim"]) == 0:
            continue
        success, content = _mean(row, "success"), _mean(row, "content_value")
        criteria: dict[str, tuple[float | None, float | None]] = {}  # name: (value, threshold)
        if task_id in ("grid_meet_v1-8x8", "grid_meet_v1-16x16"):
            informed, centre = _mean(rows.get("informed"), "success"), _mean(rows.get("centre"), "success")
            criteria["success >= 0.9 informed"] = (success, None if informed is None else 0.9 * informed)
            criteria["content >= 30 pts"] = (content, 0.30)
            criteria["ia2c + 20 pts"] = (success, None if ia2c is None else ia2c + 0.20)
            criteria["centre + 20 pts"] = (success, None if centre is None else centre + 0.20)
        elif task_id == "traffic_junction_v1-easy":
            criteria["success >= 93 %"] = (success, 0.93)
            criteria["ia2c + 10 pts"] = (success, None if ia2c is None else ia2c + 0.10)
            criteria["content >= 15 pts"] = (content, 0.15)
        else:  # simple_reference_v3's target, and the check of the tasks without one
            metric = "success" if TASKS[task_id].metric == "success" else "return"
            criteria[f"{metric} > ia2c"] = (_mean(row, metric), None if ia2c is None else ia2c + 1e-9)
            criteria["content > 0"] = (content, 1e-9)
        checks[method] = {
            name: {
                "value": value,
                "threshold": threshold,
                "met": None if value is None or threshold is None else value >= threshold,
            }
            for name, (value, threshold) in criteria.items()
        }
    return checks


def _cell(row: dict[str, Any], key: str, scale: float, fmt: str) -> str:
    if key not in row:
        return "-"
    return f"{scale * row[key]['mean']:{fmt}} ± {scale * row[key]['std']:{fmt}}"


def print_tables(report: dict[str, Any]) -> None:
    for task_id, rows in report["summary"].items():
        task = TASKS[task_id]
        on_success = task.metric == "success"
        unit, scale = ("pts", 100.0) if on_success else ("return", 1.0)
        settings = report["settings"]["tasks"][task_id]
        print(
            f"\n{task_id}: {settings['timesteps']} env steps, {report['settings']['eval_episodes']} evaluation episodes "
            f"per seed; channel / content values in {'success points' if on_success else 'team return'}, deterministic"
        )
        print(f"target (issue 8): {task.target}")
        columns = [
            ("success", "success %", 100.0, ".1f"),
            ("success_sampled", "sampled %", 100.0, ".1f"),
            ("channel_value", f"channel {unit}", scale, ".1f" if on_success else ".2f"),
            ("content_value", f"content {unit}", scale, ".1f" if on_success else ".2f"),
            ("return", "return", 1.0, ".2f"),
            ("env_steps", "env steps", 1.0, ".0f"),
            ("train_wall_s", "train s", 1.0, ".0f"),
        ]
        header = f"{'method':<13} {'seeds':>5}" + "".join(f"{title:>17}" for _, title, _, _ in columns) + "  targets"
        print(header)
        print("-" * len(header))
        checks = report["targets"].get(task_id, {})
        for method, row in rows.items():
            met = checks.get(method)
            verdict = "" if met is None else "  " + ", ".join(f"{name}: {_verdict(c['met'])}" for name, c in met.items())
            cells = "".join(f"{_cell(row, key, s, fmt):>17}" for key, _, s, fmt in columns)
            print(f"{method:<13} {len(row['seeds']):>5}{cells}{verdict}")


def _verdict(met: bool | None) -> str:
    return "n/a" if met is None else ("yes" if met else "NO")


def estimate_full_run(runs: list[dict[str, Any]], workers: int, eval_episodes: int, n_seeds: int = 3) -> dict[str, Any]:
    """
    Wall time of the default full run (every task and method, ``n_seeds`` seeds, the default budgets) at the speeds
    measured here: per job, training at the measured env steps per second of wall time (``"wall"``: with this run's
    load on the machine) or of CPU time (``"cpu"``: on free cores), plus evaluation at the measured seconds per
    episode; the sum over jobs divided by ``workers``. Short runs measure set-up and early-training speed.
    """
    estimate: dict[str, Any] = {"n_seeds": n_seeds, "eval_episodes": eval_episodes, "workers": workers}
    for clock, seconds in (("wall", "train_wall_s"), ("cpu", "train_cpu_s")):
        per_task: dict[str, float] = {}
        for task_id, task in TASKS.items():
            total = 0.0
            for method in METHODS:
                group = [r for r in runs if r["task"] == task_id and r["method"] == method and r["kind"] == "learner"]
                if not group:
                    continue
                speed = float(np.mean([r["env_steps"] / max(r[seconds], 1e-3) for r in group]))
                eval_per_episode = float(np.mean([r["eval_wall_s"] / r["eval_episodes"] for r in group]))
                total += n_seeds * (task.timesteps / speed + eval_per_episode * eval_episodes)
            if total:
                per_task[task_id] = round(total)
        estimate[clock] = {"job_s_per_task": per_task, "wall_s": round(sum(per_task.values()) / workers)}
    return estimate
