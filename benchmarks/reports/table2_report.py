"""
The paper's Table II (Traffic Junction success, vision 0) beside ours: ``docs/results_table2.md``.

    python -m benchmarks.reports.results_report    # writes this page with the others

Every cell of ours reads the result files it names (``CELLS``) and picks the runs of its method on its task from them,
as the headline table does (``benchmarks.reports.results_report``); the paper's numbers are those of its Table II.
The centralized references (CommNet, IC3Net) are trained by ``benchmarks.runners.centralized_references``; the
decentralized methods by ``benchmarks.runners.communication``. All at one budget per difficulty (``BUDGET``),
evaluated at the difficulty's final arrival rate on the same 200 episodes per seed.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import dataclass
from typing import Any

from benchmarks.common import REPOSITORY, RESULTS_DIR
from benchmarks.reports.result_cells import Row, curve_cells, fmt, runs_of, seeds_glob, speed_cell, summary, value

PAGE = REPOSITORY / "docs" / "results_table2.md"
LEVELS = ("easy", "medium", "hard")
BUDGET = "2M"
CURVE_STEPS = (200_000, 400_000, 800_000, 1_200_000, 1_600_000, 2_000_000)


@dataclass(frozen=True)
class TableRow:
    """One row of the paper's table and the method of ours that fills it."""

    title: str
    paper: dict[str, tuple[float, float]]  # level: (mean, std) of the paper's Table II, success %
    method: str | None  # the run's method in the result files; None: not built (``note`` says why)
    files: dict[str, tuple[str, ...]]  # level: result files of this row's runs
    note: str


def _references(level: str) -> tuple[str, ...]:
    return seeds_glob(f"centralized_tj_{level}_2M_seed{{}}.json", range(5))


def _decentralized(level: str, kind: str, seeds: range = range(5)) -> tuple[str, ...]:
    """``communication_tj[_<level>]_<kind>_seed<s>_2M.json`` (easy files name no level)."""
    prefix = "communication_tj" if level == "easy" else f"communication_tj_{level}"
    return seeds_glob(f"{prefix}_{kind}_seed{{}}_2M.json", seeds)


ROWS = [
    TableRow(
        "IC",
        {"easy": (30.2, 0.4), "medium": (3.4, 0.5), "hard": (47.9, 2.9)},
        "ia2c",
        {level: _decentralized(level, "ia2c") for level in LEVELS},
        "independent A2C learners without a channel (`ia2c`); the paper's IC: independent controllers",
    ),
    TableRow(
        "CommNet",
        {"easy": (93.0, 4.2), "medium": (54.3, 14.2), "hard": (50.2, 3.5)},
        "commnet",
        {level: _references(level) for level in LEVELS},
        "centralized: `sb3_fdmarl.references.CommNet` (LSTM, team return)",
    ),
    TableRow(
        "IC3",
        {"easy": (93.0, 3.7), "medium": (89.3, 2.5), "hard": (72.4, 9.6)},
        "ic3net",
        {level: _references(level) for level in LEVELS},
        "centralized: `sb3_fdmarl.references.IC3Net` (LSTM, learned gate, individualized rewards)",
    ),
    TableRow(
        "IC3, gate open",
        {},
        "ic3net_open_gate",
        {level: _references(level) for level in LEVELS},
        "centralized: IC3Net as IC3Net's code runs it on Traffic Junction (`comm_action_one`: every gate open)",
    ),
    TableRow(
        "IC2",
        {"easy": (93.0, 3.7), "medium": (91.0, 4.7), "hard": (77.0, 13.7)},
        None,
        {},
        "not built: IC2 is IC3Net with a centralized critic and a prior network (the paper's own centralized "
        "baseline); the issue makes it optional and the CommNet / IC3Net rows already bound the centralized methods",
    ),
    TableRow(
        "FD-MARL, comm length 8",
        {"easy": (92.7, 3.4), "medium": (90.2, 2.4), "hard": (73.7, 11.2)},
        "fdmarl",
        {
            # seeds 0 and 1 ran beside fdmarl_autoencoder, in one file
            "easy": ("communication_tj_autoencoder_2M.json", *_decentralized("easy", "paper", range(2, 5))),
            **{level: _decentralized(level, "paper") for level in LEVELS[1:]},
        },
        "the paper's configuration (`fdmarl`: 8 message dims, influence reward 0.1)",
    ),
    TableRow(
        "FD-MARL, comm length 18",
        {"easy": (92.7, 3.9), "medium": (90.2, 4.8), "hard": (73.7, 12.7)},
        "fdmarl",
        {level: _decentralized(level, "paper_c18") for level in LEVELS},
        "`fdmarl` with `-params comm_dim:18`",
    ),
    TableRow(
        "grounded channel (best decentralized)",
        {},
        "fdmarl_grounded",
        {level: _decentralized(level, "grounded_c16") for level in LEVELS},
        "`fdmarl_grounded` with 16 message dims (each message its sender's own code of its observation)",
    ),
]


REFERENCES = {  # scripted references of the Traffic Junction tasks, as benchmarks.runners.communication names them
    "always_gas": "always gas (no learning)",
    "random": "uniform random",
    "informed": "informed (scripted, privileged: every car knows every car's cell)",
}


def reference_file(level: str) -> str:
    """The references-only file of a difficulty (``--no-learners --references --seeds 0``)."""
    prefix = "communication_tj" if level == "easy" else f"communication_tj_{level}"
    return f"{prefix}_references_seed0_{BUDGET}.json"


def reference_cell(name: str, level: str) -> str:
    path = RESULTS_DIR / reference_file(level)
    if not path.is_file():
        return "-"
    task = f"traffic_junction_v1-{level}"
    found = [
        run
        for run in json.loads(path.read_text())["runs"]
        if run.get("kind") == "reference" and run["method"] == name and run.get("task") == task
    ]
    return f"{100 * found[0]['success']:.1f}" if found else "-"


def reference_table() -> list[str]:
    lines = ["| reference | " + " | ".join(LEVELS) + " |", "|---|" + "---|" * len(LEVELS)]
    for name, title in REFERENCES.items():
        lines.append(f"| {title} | " + " | ".join(reference_cell(name, level) for level in LEVELS) + " |")
    return lines


def _row(table_row: TableRow, level: str) -> Row:
    """The cell's files that exist (the table names the files of runs still to come)."""
    files = tuple(name for name in table_row.files.get(level, ()) if (RESULTS_DIR / name).is_file())
    return Row(f"traffic_junction_v1-{level}", BUDGET, "success", {table_row.method or "": files})


def runs(table_row: TableRow, level: str) -> list[dict[str, Any]]:
    if table_row.method is None:
        return []
    return [run for _, run in runs_of(_row(table_row, level), table_row.method)]


def ours(table_row: TableRow, level: str) -> str:
    found = runs(table_row, level)
    if table_row.method is None:
        return "not built"
    if not found:
        return "-"
    text = f"{summary([value(run, 'success', 'success') for run in found], 'success')} ({len(found)})"
    if table_row.method != "ia2c" and all("content_value" in run for run in found):
        text += f", content {fmt(statistics.fmean(100 * run['content_value'] for run in found), 'success')}"
    return text


def paper(table_row: TableRow, level: str) -> str:
    if level not in table_row.paper:
        return "-"
    mean, std = table_row.paper[level]
    return f"{mean:.1f} ± {std:.1f}"


def main_table() -> list[str]:
    header = "| model | " + " | ".join(f"{level}: paper | {level}: ours" for level in LEVELS) + " |"
    lines = [header, "|---|" + "---|---|" * len(LEVELS)]
    for table_row in ROWS:
        cells = " | ".join(f"{paper(table_row, level)} | {ours(table_row, level)}" for level in LEVELS)
        lines.append(f"| {table_row.title} | {cells} |")
    return lines


def speed_table() -> list[str]:
    lines = ["| model | " + " | ".join(LEVELS) + " |", "|---|" + "---|" * len(LEVELS)]
    for table_row in ROWS:
        if table_row.method is None:
            continue
        cells = []
        for level in LEVELS:
            cells.append(speed_cell(runs(table_row, level)))
        lines.append(f"| {table_row.title} | " + " | ".join(cells) + " |")
    return lines


def curve_table(level: str) -> list[str]:
    lines = ["| model | " + " | ".join(f"{steps / 1e6:g}M" for steps in CURVE_STEPS) + " |"]
    lines.append("|---|" + "---|" * len(CURVE_STEPS))
    for table_row in ROWS:
        found = [run for run in runs(table_row, level) if run.get("curve")]
        if not found:
            continue
        lines.append(f"| {table_row.title} | " + " | ".join(curve_cells(found, list(CURVE_STEPS))) + " |")
    return lines if len(lines) > 2 else ["No run of this difficulty recorded a curve yet."]


def page() -> str:
    lines = [
        "# Table II: Traffic Junction beside the paper",
        "",
        "Written by `python -m benchmarks.reports.results_report` from the files in `benchmarks/results/`. Success rate "
        f"(%) on Traffic Junction v1 (vision 0), every method trained for {BUDGET} env steps (summed over env copies) on "
        "the arrival curriculum and evaluated at the difficulty's final arrival rate (easy 0.2, medium 0.05, hard 0.05) "
        "on 200 episodes per seed, deterministic policies. Ours: mean ± std over seeds (their number in brackets); "
        "content = success with live communication minus with each sender's message (for CommNet and IC3Net: its "
        "hidden state) replaced by one the same agent sent in another episode, in points. `-`: not run yet. The "
        "paper's numbers come from its Table II (5 runs each, at the budgets of IC3Net's code: about 160M env steps).",
        "",
        *main_table(),
        "",
        "The rows:",
        "",
        *[f"- **{table_row.title}**: {table_row.note}." for table_row in ROWS],
        "",
        "CommNet and IC3Net are **centralized** ([centralized references](references.md)): one network for all agents, "
        "trained on every agent's observation and reward with gradients through the messages. The other rows are "
        "fully decentralized.",
        "",
        "Scripted references on seed 0's 200 evaluation episodes of each difficulty (success %, the same final arrival "
        "rate): a learner at the always-gas number has learned nothing beyond driving on.",
        "",
        *reference_table(),
        "",
        "## Learning curves",
        "",
        "Success (%) of the deterministic policies on the first 100 evaluation episodes of each seed, at the env steps "
        "of training in the header (mean over the seeds that recorded a curve, their number in brackets).",
        "",
    ]
    for level in LEVELS:
        lines += [f"### {level}", "", *curve_table(level), ""]
    lines += [
        "## Training speed",
        "",
        "Env steps per second of training (median over the runs; one training per core on a 2-core machine, both cores "
        "busy), evaluations excluded.",
        "",
        *speed_table(),
    ]
    return "\n".join(lines).rstrip() + "\n"
