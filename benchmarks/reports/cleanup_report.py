"""
The paper's Fig. 10 (Cleanup, the collective reward of 5 agents) beside ours: ``docs/results_cleanup.md``.

    python -m benchmarks.reports.results_report    # writes this page with the others

The runs are ``benchmarks.runners.communication --tasks cleanup`` trainings, one file per (method, seed):

    communication_cleanup_<kind>_seed<s>_<budget>.json

with ``kind`` one of ``KINDS``. The collective reward is the team return (the sum of the 5 agents' returns) of an
episode, on the run's evaluation episodes with deterministic policies, and the content value is that return with
live messages minus with each sender's message replaced by one it sent in another episode.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import dataclass
from typing import Any

from benchmarks.common import REPOSITORY, RESULTS_DIR
from benchmarks.reports.result_cells import CONTENT, curve_cells
from benchmarks.reports.result_cells import speed_cell as median_speed

PAGE = REPOSITORY / "docs" / "results_cleanup.md"
TASK = "cleanup"
BUDGET = "2M"
BUDGET_STEPS = 2_000_000
SEEDS = range(5)
CURVE_FRACTIONS = (0.2, 0.4, 0.6, 0.8, 1.0)


@dataclass(frozen=True)
class CleanupRow:
    title: str
    kind: str  # the file kind
    method: str  # the run's method
    note: str


ROWS = [
    CleanupRow("FD-MARL (`fdmarl`)", "paper", "fdmarl", "the paper's configuration: 8 message dims, influence 0.1"),
    CleanupRow(
        "grounded channel (`fdmarl_grounded`)",
        "grounded_c16",
        "fdmarl_grounded",
        "16 message dims, each message its sender's own code of its observation",
    ),
    CleanupRow("independent A2C (`ia2c`)", "ia2c", "ia2c", "no channel"),
]
NOT_BUILT = (
    "The paper's Fig. 10 also plots MADDPG (a centralized critic over every agent's observation and action) and the "
    "social influence of Jaques et al. 2019 (an influence on the partners' *actions*, with a model of the other "
    "agents' actions trained on the actions an agent sees them take). Neither is built here: the library's "
    "`influence_target='action'` scores a message by its effect on the partners' later messages, which is not Jaques "
    "et al.'s baseline."
)


def file_name(kind: str, seed: int) -> str:
    return f"communication_cleanup_{kind}_seed{seed}_{BUDGET}.json"


def runs(row: CleanupRow) -> list[dict[str, Any]]:
    """The row's learner runs on Cleanup, one per seed that has a file."""
    found = []
    for seed in SEEDS:
        path = RESULTS_DIR / file_name(row.kind, seed)
        if not path.is_file():
            continue
        found += [
            run
            for run in json.loads(path.read_text())["runs"]
            if run.get("task") == TASK and run["method"] == row.method and run.get("kind") != "reference"
        ]
    return found


def _summary(values: list[float]) -> str:
    spread = f" ± {statistics.stdev(values):.1f}" if len(values) > 1 else ""
    return f"{statistics.fmean(values):.1f}{spread} ({len(values)})"


def reward_cell(row: CleanupRow) -> str:
    found = runs(row)
    return _summary([run["return"] for run in found]) if found else "-"


def content_cell(row: CleanupRow) -> str:
    found = runs(row)
    if row.kind == "ia2c" or not found or not all(CONTENT in run for run in found):
        return "-"
    return _summary([run[CONTENT] for run in found])


def speed_cell(row: CleanupRow) -> str:
    return median_speed(runs(row))


def curve_table() -> list[str]:
    points_at = [round(fraction * BUDGET_STEPS) for fraction in CURVE_FRACTIONS]
    lines = ["| method | " + " | ".join(f"{steps / 1e6:g}M" for steps in points_at) + " |"]
    lines.append("|---|" + "---|" * len(points_at))
    for row in ROWS:
        found = [run for run in runs(row) if run.get("curve")]
        if not found:
            continue
        cells = curve_cells(found, points_at, key="return_deterministic", scale=1)
        lines.append(f"| {row.title} | " + " | ".join(cells) + " |")
    return lines if len(lines) > 2 else ["No run recorded a curve yet."]


def evaluation_episodes() -> str:
    counts = sorted({run["eval_episodes"] for row in ROWS for run in runs(row) if "eval_episodes" in run})
    return " / ".join(str(count) for count in counts) if counts else "the"


def page() -> str:
    lines = [
        "# Cleanup: the paper's Fig. 10",
        "",
        "Written by `python -m benchmarks.reports.results_report` from the files in `benchmarks/results/`. Cleanup "
        "(5 agents, 1000-step episodes, the sequential social dilemma of Hughes et al. 2018): the collective reward is "
        f"the sum of the 5 agents' returns in an episode. Every method trained for {BUDGET} env steps (summed over env "
        f"copies), evaluated on {evaluation_episodes()} evaluation episodes per seed with deterministic policies. "
        "Ours: mean ± std over seeds (their number in brackets); content = the collective reward with live messages "
        "minus with each sender's message replaced by one it sent in another episode. `-`: not run yet. The paper "
        "gives Fig. 10 as a plot (FD-MARL, MADDPG, social influence), without a table, at budgets of the order of "
        "Jaques et al.'s 500M env steps.",
        "",
        "| method | collective reward | content | env steps/s of training |",
        "|---|---|---|---|",
        *[f"| {row.title} | {reward_cell(row)} | {content_cell(row)} | {speed_cell(row)} |" for row in ROWS],
        "",
        "The rows:",
        "",
        *[f"- **{row.title}**: {row.note}." for row in ROWS],
        "",
        NOT_BUILT,
        "",
        "## Learning curve",
        "",
        "Collective reward of the deterministic policies on the curve's evaluation episodes of each seed, at the env "
        "steps of training in the header (mean over the seeds that recorded a curve, their number in brackets).",
        "",
        *curve_table(),
    ]
    return "\n".join(lines).rstrip() + "\n"
