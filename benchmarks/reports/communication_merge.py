"""
One report over runs of ``benchmarks.runners.communication`` written to several files (seeds or methods run apart).

    python -m benchmarks.reports.communication_merge benchmarks/results/communication_8x8_*_300k*.json --references \
        [--out benchmarks/results/communication_8x8_300k_merged.json]

Reads every learner run of the files, checks that the runs of one (task, method) share their budget and
``-params`` (runs that differ are different methods: merge them apart), plays the task's scripted references on the
evaluation episodes of every seed present (``--references``; the references of the files are used otherwise), then
prints ``benchmarks.runners.communication``'s tables with issue 8's targets and writes the merged report.
"""

from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path
from typing import Any

from benchmarks.common import provenance
from benchmarks.common.communication_setup import LEGACY_METHOD_NAMES
from benchmarks.references.communication_references import REFERENCES, evaluate_reference
from benchmarks.reports.communication_report import check_targets, print_tables, summarize


def load_runs(paths: list[Path]) -> list[dict[str, Any]]:
    """
    Every run of the files, once (a run is identified by its task, kind, method and seed); a method named before the
    zoo's algos and these methods had one name each (``fdmarl_paper``) gets its name of today (``fdmarl``).
    """
    runs: dict[tuple[str, str, str, int], dict[str, Any]] = {}
    for path in paths:
        for run in json.loads(path.read_text()).get("runs", []):
            if run["kind"] == "learner":
                run = {**run, "method": LEGACY_METHOD_NAMES.get(run["method"], run["method"])}
            key = (run["task"], run["kind"], run["method"], run["seed"])
            run = {**run, "file": run.get("file", str(path))}
            seen = runs.get(key)
            if seen is not None and {**seen, "file": None} != {**run, "file": None}:
                raise SystemExit(f"two different runs of {key}, one in {path}: merge them apart")
            runs[key] = run
    return list(runs.values())


def check_consistent(runs: list[dict[str, Any]]) -> dict[str, int]:
    """
    The budget of every task; exits when the runs of one task differ in ``--env-kwargs``, or those of one
    (task, method) in budget or ``-params``.
    """
    settings: dict[tuple[str, str], tuple[int, str, str]] = {}
    budgets: dict[str, int] = {}
    env_overrides: dict[str, str] = {}
    for run in runs:
        overrides = json.dumps(run.get("env_overrides") or {}, sort_keys=True)
        if env_overrides.setdefault(run["task"], overrides) != overrides:
            raise SystemExit(f"{run['task']}: runs with --env-kwargs {env_overrides[run['task']]} and {overrides}")
    for run in (run for run in runs if run["kind"] == "learner"):
        setting = (
            run["timesteps"],
            json.dumps(run.get("overrides") or {}, sort_keys=True),
            json.dumps(run.get("env_overrides") or {}, sort_keys=True),
        )
        seen = settings.setdefault((run["task"], run["method"]), setting)
        if seen != setting:
            raise SystemExit(f"{run['task']} / {run['method']}: runs with {seen} and with {setting} (seed {run['seed']})")
        if budgets.setdefault(run["task"], run["timesteps"]) != run["timesteps"]:
            raise SystemExit(f"{run['task']}: learners trained for {budgets[run['task']]} and {run['timesteps']} env steps")
    return budgets


def main() -> None:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.strip().splitlines()[0])
    parser.add_argument("files", type=Path, nargs="+", help="result files of benchmarks.runners.communication")
    parser.add_argument("--references", action="store_true", help="play the scripted references of every seed")
    parser.add_argument("--out", type=Path, default=None, help="where to write the merged report (default: nowhere)")
    args = parser.parse_args()
    runs = load_runs(args.files)
    learners = [run for run in runs if run["kind"] == "learner"]
    if not learners:
        raise SystemExit(f"no learner runs in {[str(path) for path in args.files]}")
    budgets = check_consistent(runs)
    episodes = {run["eval_episodes"] for run in runs}
    if len(episodes) != 1:
        raise SystemExit(f"the runs were evaluated on different numbers of episodes: {sorted(episodes)}")
    if args.references:
        runs = [run for run in runs if run["kind"] == "learner"]
        env_overrides = {run["task"]: run.get("env_overrides") or {} for run in learners}  # one per task: checked
        for task, seed in sorted({(run["task"], run["seed"]) for run in learners}):
            common = dict(task=task, seed=seed, eval_episodes=next(iter(episodes)), env_overrides=env_overrides[task])
            runs += [evaluate_reference(dict(common, kind="reference", method=name)) for name in REFERENCES[task]]
    summary = summarize(runs)
    report: dict[str, Any] = {
        "benchmark": "communication_merge",
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "commit": provenance.git_commit(),
        "files": [str(path) for path in args.files],
        "settings": {
            "eval_episodes": next(iter(episodes)),
            "tasks": {task: {"timesteps": budget} for task, budget in budgets.items()},
            "overrides": {f"{run['task']} / {run['method']}": run.get("overrides") or {} for run in learners},
        },
        "runs": runs,
        "summary": summary,
        "targets": {task: check_targets(task, rows) for task, rows in summary.items()},
    }
    print_tables(report)
    if args.out is not None:
        args.out.write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
