"""
Two learners compared seed by seed from result files of ``benchmarks.runners.communication``.

    python -m benchmarks.reports.paired_comparison \\
        --a benchmarks/results/communication_tj_fixedstd_signal0.1_listen0.1_deaf_widelin_seed*_2M.json \\
        --b benchmarks/results/communication_tj_ia2c_widelin_seed*_2M.json

Every learner run of the ``--a`` files is paired with the run of the ``--b`` files that has the same task and
seed (one learner run per task and seed on each side, or the pairing is ambiguous and it is an error); seeds
found on one side only are listed and left out. Printed per task: each seed's metric for A and B, their
difference and A's content value, then the means, the standard deviation of the differences over seeds and their
standard error (std / sqrt(n)). ``--metric return`` compares team returns (mpe2 tasks have no success flag).
Success and content values are printed in points (percent).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

METRICS = ("success", "success_sampled", "return", "return_sampled")


def learner_runs(paths: list[Path], side: str) -> dict[tuple[str, int], dict[str, Any]]:
    """The learner runs of ``paths`` keyed by (task, seed); two runs of one key are an error that names both files."""
    runs: dict[tuple[str, int], dict[str, Any]] = {}
    origin: dict[tuple[str, int], Path] = {}
    for path in paths:
        for run in json.loads(path.read_text())["runs"]:
            if run.get("kind") != "learner":
                continue
            key = (run["task"], run["seed"])
            if key in runs:
                raise SystemExit(
                    f"--{side}: two learner runs for task {key[0]!r} seed {key[1]} "
                    f"({origin[key]} and {path}); give one run per task and seed"
                )
            runs[key], origin[key] = run, path
    return runs


def paired_rows(
    a: dict[tuple[str, int], dict[str, Any]], b: dict[tuple[str, int], dict[str, Any]], metric: str
) -> dict[str, list[dict[str, Any]]]:
    """Per task, one row per seed present on both sides: the metric of A and B and A's content value."""
    rows: dict[str, list[dict[str, Any]]] = {}
    for key in sorted(set(a) & set(b)):
        task, seed = key
        content_key = "content_value_sampled" if metric.endswith("_sampled") else "content_value"
        rows.setdefault(task, []).append(
            {
                "seed": seed,
                "a": a[key][metric],
                "b": b[key][metric],
                "difference": a[key][metric] - b[key][metric],
                "a_content_value": a[key].get(content_key),
                "a_method": a[key]["method"],
                "b_method": b[key]["method"],
            }
        )
    return rows


def summarize_pairs(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Means of A, B and the difference, the differences' std over seeds (ddof 1) and its standard error."""
    differences = np.array([row["difference"] for row in rows])
    std = float(np.std(differences, ddof=1)) if len(rows) > 1 else math.nan
    contents = [row["a_content_value"] for row in rows if row["a_content_value"] is not None]
    return {
        "n": len(rows),
        "a_mean": float(np.mean([row["a"] for row in rows])),
        "b_mean": float(np.mean([row["b"] for row in rows])),
        "difference_mean": float(differences.mean()),
        "difference_std": std,
        "difference_standard_error": std / math.sqrt(len(rows)),
        "a_content_value_mean": float(np.mean(contents)) if contents else math.nan,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--a", type=Path, nargs="+", required=True, help="result files of learner A")
    parser.add_argument("--b", type=Path, nargs="+", required=True, help="result files of learner B (the baseline)")
    parser.add_argument("--metric", choices=METRICS, default="success")
    parser.add_argument("--out", type=Path, default=None, help="also write the rows and summaries as JSON")
    args = parser.parse_args()
    for path in [*args.a, *args.b]:
        if not path.is_file():
            raise SystemExit(f"no result file {path}")
    a, b = learner_runs(args.a, "a"), learner_runs(args.b, "b")
    for side, only in (("a", set(a) - set(b)), ("b", set(b) - set(a))):
        if only:
            print(f"left out, only in --{side}: " + ", ".join(f"{task} seed {seed}" for task, seed in sorted(only)))
    rows = paired_rows(a, b, args.metric)
    if not rows:
        raise SystemExit("no (task, seed) has a learner run on both sides")
    scale = 1.0 if args.metric.startswith("return") else 100.0
    report = {}
    for task, task_rows in rows.items():
        summary = summarize_pairs(task_rows)
        report[task] = {"rows": task_rows, "summary": summary}
        print(f"\n{task}: {args.metric}, A = {task_rows[0]['a_method']}, B = {task_rows[0]['b_method']}")
        print(f"{'seed':>4} {'A':>8} {'B':>8} {'A - B':>8} {'A content':>10}")
        for row in task_rows:
            content = "-" if row["a_content_value"] is None else f"{scale * row['a_content_value']:.1f}"
            print(
                f"{row['seed']:>4} {scale * row['a']:>8.1f} {scale * row['b']:>8.1f} "
                f"{scale * row['difference']:>+8.1f} {content:>10}"
            )
        print(
            f"mean over {summary['n']} seeds: A {scale * summary['a_mean']:.1f}, B {scale * summary['b_mean']:.1f}, "
            f"A - B {scale * summary['difference_mean']:+.1f} (std {scale * summary['difference_std']:.1f}, "
            f"standard error {scale * summary['difference_standard_error']:.1f}), "
            f"A content value {scale * summary['a_content_value_mean']:.1f}"
        )
    if args.out:
        args.out.write_text(json.dumps({"metric": args.metric, "tasks": report}, indent=2))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
