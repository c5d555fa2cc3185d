"""
Collect ``benchmarks.runners.smax`` result files into one report of the zoo's current ``smax-*`` entries (issue 9).

    python -m benchmarks.reports.smax_merge benchmarks/results/smax_s3*/*.json --since 7f954a6
    python -m benchmarks.reports.smax_merge RUNS... --out benchmarks/results/smax.json

``benchmarks.runners.smax`` trains one (map, method, seed) per call here, two at a time, so a full table is many
files. This script keeps a run only where it measured what the table claims: its hyperparameters (all but
``n_timesteps``; the budget is reported per run) equal the current entry of ``hyperparams/<method>.yml`` for
``smax-<map>``, its code had no modified tracked files, and, with ``--since COMMIT``, its commit descends from
``COMMIT`` (code changes that alter the env or the learner without changing a hyperparameter). Every other run is
listed under ``excluded`` with the reason. The summary groups the kept runs by map, method and budget: win rates over
each run's own evaluation episodes, their mean and standard deviation, and FD-MARL's content value (live minus
shuffled messages). Files that are not ``benchmarks.runners.smax`` reports (``smax_diagnosis`` files in the same
folder) are skipped and named.
"""

import argparse
import json
import subprocess
import time
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import REPOSITORY, RESULTS_DIR, provenance
from zoo.hyperparams import load_hyperparams

DEFAULT_OUTPUT = RESULTS_DIR / "smax.json"
BUDGET_KEY = "n_timesteps"


def current_entry(method: str, scenario: str) -> dict[str, str]:
    """The zoo's entry for ``smax-<scenario>`` as ``benchmarks.runners.smax`` records it (values as strings), no budget."""
    entry = load_hyperparams(method, f"smax-{scenario}")
    return {key: str(value) for key, value in entry.items() if key != BUDGET_KEY}


@cache
def descends_from(commit: str, ancestor: str) -> bool:
    """Whether ``commit`` is ``ancestor`` or one of its descendants in this repository."""
    result = subprocess.run(["git", "merge-base", "--is-ancestor", ancestor, commit], cwd=REPOSITORY, capture_output=True)
    if result.returncode not in (0, 1):
        raise SystemExit(f"--since {ancestor!r} or run commit {commit!r} is not a commit of this repository")
    return result.returncode == 0


def exclusion_reason(run: dict[str, Any], report: dict[str, Any], since: str | None) -> str | None:
    """Why ``run`` (from ``report``) does not measure the current entry, or ``None`` when it does."""
    if report["modified_tracked_files"]:
        return f"ran with modified tracked files {report['modified_tracked_files']}"
    if since is not None and not descends_from(report["commit"], since):
        return f"commit {report['commit'][:7]} is older than --since {since}"
    recorded = {key: value for key, value in run["hyperparams"].items() if key != BUDGET_KEY}
    entry = current_entry(run["method"], run["scenario"])
    differing = sorted(key for key in recorded.keys() | entry.keys() if recorded.get(key) != entry.get(key))
    if differing:
        return "hyperparameters differ from the current entry: " + ", ".join(
            f"{key} {recorded.get(key)} (entry {entry.get(key)})" for key in differing
        )
    return None


def summarize(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """``{map: {method: {budget: statistics}}}`` over the kept runs, budgets as env steps rounded to 1e5."""
    groups: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    for run in runs:
        budget = int(round(run["env_steps"], -5))
        groups.setdefault((run["scenario"], run["method"], budget), []).append(run)
    table: dict[str, Any] = {}
    for (scenario, method, budget), members in sorted(groups.items()):
        members.sort(key=lambda run: run["seed"])
        wins = [run["win_rate"] for run in members]
        contents = [run["content_value"] for run in members if run["content_value"] is not None]
        table.setdefault(scenario, {}).setdefault(method, {})[str(budget)] = {
            "seeds": [run["seed"] for run in members],
            "win_rates": wins,
            "mean": float(np.mean(wins)),
            "std": float(np.std(wins)),
            "n": len(wins),
            "content_values": contents if method == "fdmarl" else None,
            "train_wall_s": [run["train_wall_s"] for run in members],
        }
    return table


def merge_reports(paths: list[Path], since: str | None) -> dict[str, Any]:
    """The collected report of the ``benchmarks.runners.smax`` files at ``paths`` (see the module docstring)."""
    report: dict[str, Any] = {
        "benchmark": "smax",
        "collected": time.strftime("%Y-%m-%d"),
        "commit": provenance.git_commit(),
        "command": provenance.command_line(),
        "since": since,
        "random_win_rate": {},
        "focus_fire_win_rate": {},
        "adapter_speed_16_copies": {},
        "skipped_files": [],
        "runs": [],
        "excluded": [],
    }
    seen: set[tuple[str, str, int, int]] = set()
    for path in sorted(paths):
        try:
            source = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise SystemExit(f"{path}: not a readable JSON file ({error})") from None
        if source.get("benchmark") != "smax" or "runs" not in source:
            report["skipped_files"].append(str(path))
            continue
        for reference in ("random", "focus_fire"):
            report[f"{reference}_win_rate"].update(source.get(f"{reference}_win_rate", {}))
        for scenario, speed in source.get("adapter_speed_16_copies", {}).items():
            report["adapter_speed_16_copies"].setdefault(scenario, []).append(speed)
        for run in source["runs"]:
            record = {**run, "source": str(path), "commit": source["commit"], "date": source["date"]}
            record.pop("curve", None)
            key = (run["scenario"], run["method"], run["seed"], int(round(run["env_steps"], -5)))
            reason = exclusion_reason(run, source, since)
            if reason is None and key in seen:
                reason = "duplicate of an earlier kept run (same map, method, seed and budget)"
            if reason is None:
                seen.add(key)
                report["runs"].append(record)
            else:
                report["excluded"].append({name: record[name] for name in ("source", "scenario", "method", "seed")})
                report["excluded"][-1]["reason"] = reason
    report["adapter_speed_16_copies"] = {
        scenario: {
            kind: float(np.median([speed[kind] for speed in speeds if kind in speed]))
            for kind in dict.fromkeys(kind for speed in speeds for kind in speed)
        }
        for scenario, speeds in report["adapter_speed_16_copies"].items()
    }
    report["summary"] = summarize(report["runs"])
    return report


def main() -> None:
    parser = argparse.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("files", nargs="+", type=Path, help="result files of benchmarks.runners.smax (others are skipped)")
    parser.add_argument("--since", default=None, metavar="COMMIT", help="keep only runs at COMMIT or later")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    report = merge_reports(args.files, args.since)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    for scenario, methods in report["summary"].items():
        for method, budgets in methods.items():
            for budget, stats in budgets.items():
                wins = " / ".join(f"{100 * w:.0f}" for w in stats["win_rates"])
                content = stats["content_values"]
                extra = "" if not content else ", content " + " / ".join(f"{100 * c:+.0f}" for c in content)
                print(
                    f"{scenario} {method} {int(budget) / 1e6:g}M: {100 * stats['mean']:.1f} ± {100 * stats['std']:.1f} %"
                    f" (seeds {stats['seeds']}: {wins}{extra})"
                )
    print(f"kept {len(report['runs'])} runs, excluded {len(report['excluded'])}; wrote {args.out}")


if __name__ == "__main__":
    main()
