"""
The paper's Table V (the federated grid-world, grid_meet_v2) beside ours: ``docs/results_table5.md``.

    python -m benchmarks.reports.results_report    # writes this page with the others

The runs are ``benchmarks.runners.communication`` trainings on ``grid_meet_v2-<size>`` (the paper's protocol: the 3x3
window only, LSTM agents over the last 4 steps), one file per (setting, method, seed):

    communication_grid_v2_<size>_<dist|nodist>_<both|alpha>_<kind>_seed<s>_<budget>.json

with ``--env-kwargs distance_reward:True`` for ``dist`` and ``rewarded_agents:alpha`` for ``alpha`` (only alpha gets
env rewards, the paper's Fig. 12), and ``kind`` one of ``KINDS`` (``-params comm_dim:18`` for ``paper_c18``). The
scripted references (``--references``) are read from whichever file of the setting holds them. Metrics, on the
task's 200 evaluation episodes per seed with deterministic policies: success rate, trajectory difference (steps taken
minus the shortest meeting time, over the successful episodes) and the average reward: the mean episode return of the
rewarded agents (both, or alpha). The paper does not define its average reward; its scale (e.g. 18.91 on 8x8 with the
distance reward, -187.01 on 32x32) depends on reward constants it does not give, so only the ordering of the methods
can be compared.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import dataclass
from typing import Any

from benchmarks.common import REPOSITORY, RESULTS_DIR

PAGE = REPOSITORY / "docs" / "results_table5.md"
SIZES = (8, 16, 32)
DISTANCE = ("dist", "nodist")
REWARDED = ("both", "alpha")
BUDGETS = {8: "500k", 16: "1M", 32: "2M"}
SEEDS = range(5)
KINDS = {"paper": "fdmarl", "paper_c18": "fdmarl", "grounded_c16": "fdmarl_grounded", "ia2c": "ia2c"}
METRICS = ("success", "trajectory_difference", "average_reward")


@dataclass(frozen=True)
class TableRow:
    title: str
    kind: str | None  # the file kind of a learner; None: a scripted reference
    method: str  # the run's method
    paper: dict[str, dict[str, float]]  # metric: {column: value}


def _column(size: int, distance: str) -> str:
    return f"{size}x{size} {'dist.' if distance == 'dist' else 'no dist.'}"


COLUMNS = [(size, distance) for size in SIZES for distance in DISTANCE]


def _paper(values: tuple[float, ...]) -> dict[str, float]:
    return {_column(size, distance): value for (size, distance), value in zip(COLUMNS, values, strict=True)}


ROWS = [
    TableRow(
        "comm. length 8 (`fdmarl`)",
        "paper",
        "fdmarl",
        {
            "success": _paper((94.87, 92.31, 81.87, 80.31, 83.17, 80.77)),
            "trajectory_difference": _paper((0.23, 0.31, 1.63, 3.31, 3.12, 4.12)),
            "average_reward": _paper((18.91, 18.01, -88.91, -97.61, -187.01, -218.61)),
        },
    ),
    TableRow(
        "comm. length 18 (`fdmarl`, `comm_dim: 18`)",
        "paper_c18",
        "fdmarl",
        {"success": _paper((95.32, 91.81, 83.32, 81.81, 82.11, 81.13))},
    ),
    TableRow("grounded channel (`fdmarl_grounded`, 16 dims)", "grounded_c16", "fdmarl_grounded", {}),
    TableRow(
        "independent A3C (ours: `ia2c`)",
        "ia2c",
        "ia2c",
        {
            "success": _paper((56.86, 42.17, 48.86, 39.87, 42.16, 37.64)),
            "trajectory_difference": _paper((0.37, 0.45, 2.57, 5.45, 4.57, 6.15)),
            "average_reward": _paper((0.89, -1.71, -123.19, -148.15, -231.43, -278.12)),
        },
    ),
    TableRow("scripted: informed, walls remembered (privileged)", None, "informed_memory", {}),
    TableRow("scripted: uniform random", None, "random", {}),
]


def file_name(size: int, distance: str, rewarded: str, kind: str, seed: int) -> str:
    return f"communication_grid_v2_{size}x{size}_{distance}_{rewarded}_{kind}_seed{seed}_{BUDGETS[size]}.json"


def _read(name: str) -> list[dict[str, Any]]:
    path = RESULTS_DIR / name
    return json.loads(path.read_text())["runs"] if path.is_file() else []


def runs(table_row: TableRow, size: int, distance: str, rewarded: str) -> list[dict[str, Any]]:
    """The row's runs in one setting, one per seed (a reference's from the first file of its seed that holds it)."""
    task = f"grid_meet_v2-{size}x{size}"
    kinds = [table_row.kind] if table_row.kind is not None else list(KINDS)
    found: dict[int, dict[str, Any]] = {}
    for kind in kinds:
        for seed in SEEDS:
            for run in _read(file_name(size, distance, rewarded, kind, seed)):
                reference = run.get("kind") == "reference"
                if run.get("task") == task and run["method"] == table_row.method and reference == (table_row.kind is None):
                    found.setdefault(run["seed"], run)
    return [found[seed] for seed in sorted(found)]


def metric(run: dict[str, Any], name: str, rewarded: str) -> float | None:
    if name == "success":
        return 100 * run["success"] if "success" in run else None
    if name == "trajectory_difference":
        return run.get("trajectory_difference")
    returns = run.get("agent_returns")
    if returns is None:  # a scripted reference records the team return only
        return run["return"] / (2 if rewarded == "both" else 1) if "return" in run else None
    return statistics.fmean(returns[agent] for agent in _rewarded(rewarded))


def _rewarded(rewarded: str) -> tuple[str, ...]:
    return ("alpha", "beta") if rewarded == "both" else ("alpha",)


def cell(table_row: TableRow, size: int, distance: str, rewarded: str, name: str) -> str:
    values = [value for run in runs(table_row, size, distance, rewarded) if (value := metric(run, name, rewarded)) is not None]
    if not values:
        return "-"
    digits = 1 if name == "success" else 2
    spread = f" ± {statistics.stdev(values):.{digits}f}" if len(values) > 1 else ""
    return f"{statistics.fmean(values):.{digits}f}{spread} ({len(values)})"


def table(rewarded: str, name: str) -> list[str]:
    header = "| method | " + " | ".join(f"{_column(*column)}: paper | ours" for column in COLUMNS) + " |"
    lines = [header, "|---|" + "---|---|" * len(COLUMNS)]
    for table_row in ROWS:
        paper = table_row.paper.get(name, {}) if rewarded == "both" else {}
        cells = [
            f"{paper.get(_column(size, distance), '-')} | {cell(table_row, size, distance, rewarded, name)}"
            for size, distance in COLUMNS
        ]
        lines.append(f"| {table_row.title} | " + " | ".join(cells) + " |")
    return lines


def page() -> str:
    budgets = ", ".join(f"{size}x{size}: {budget}" for size, budget in BUDGETS.items())
    lines = [
        "# Table V: the federated grid-world beside the paper",
        "",
        "Written by `python -m benchmarks.reports.results_report` from the files in `benchmarks/results/`. "
        "`grid_meet_v2`, the paper's protocol: each agent observes its 3x3 window only (walls, and the partner when it "
        "is inside), no position; LSTM agents over the last 4 steps; episodes of `4 * size` steps; `dist.`: with the "
        f"distance reward `size / d`. Budgets (env steps, summed over env copies): {budgets}. Ours: mean ± std over "
        "seeds (their number in brackets), 200 evaluation episodes per seed, deterministic policies; `-`: not run yet. "
        "Average reward: the mean episode return of the rewarded agents (the paper does not define it, and its scale "
        "is not ours). The paper's numbers: its Table V (both agents rewarded).",
        "",
    ]
    titles = {"success": "Success rate (%)", "trajectory_difference": "Trajectory difference (steps)",
              "average_reward": "Average reward"}  # fmt: skip
    for rewarded, heading in (("both", "Both agents rewarded"), ("alpha", "Only alpha rewarded (the paper's Fig. 12)")):
        lines += [f"## {heading}", ""]
        for name in METRICS:
            lines += [f"### {titles[name]}", "", *table(rewarded, name), ""]
    return "\n".join(lines).rstrip() + "\n"
