"""
The paper's Table V (the federated grid-world, grid_meet_v2) beside ours: ``docs/results_table5.md``.

    python -m benchmarks.reports.results_report    # writes this page with the others

The runs are ``benchmarks.runners.communication`` trainings on ``grid_meet_v2-<size>`` (the paper's protocol: the 3x3
window only, LSTM agents over the last 4 steps), one file per (setting, method, seed):

    communication_grid_v2_<size>_<dist|nodist>_<both|alpha>_<kind>_seed<s>_<budget>.json

with ``--env-kwargs distance_reward:True`` for ``dist`` and ``rewarded_agents:alpha`` for ``alpha`` (only alpha gets
env rewards, the paper's Fig. 12), and ``kind`` one of ``KINDS`` (``-params comm_dim:18`` for ``paper_c18``,
``-params comm_coef:0`` for ``paper_frozen``: the message head's own layers get no gradient, so messages change only
with the trunk the action head trains, the paper's Fig. 13 without the communication policy's update). The
scripted references (``--references``) are read from whichever file of the setting holds them, a learner's or one of
the references alone (kind ``references``, ``--no-learners``). Metrics, on the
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
from benchmarks.reports.result_cells import CONTENT, curve_cells, speed_cell

PAGE = REPOSITORY / "docs" / "results_table5.md"
SIZES = (8, 16, 32)
DISTANCE = ("dist", "nodist")
REWARDED = ("both", "alpha")
BUDGETS = {8: "500k", 16: "1M", 32: "2M"}
BUDGET_STEPS = {8: 500_000, 16: 1_000_000, 32: 2_000_000}
CURVE_FRACTIONS = (0.2, 0.4, 0.6, 0.8, 1.0)  # the runs record a curve point every fifth of their budget
SPEED_FILE = "batched_grid_speed.json"
SEEDS = range(5)
REFERENCES_KIND = "references"  # a file of the scripted references alone (``--no-learners``)
KINDS = {
    "paper": "fdmarl",
    "paper_c18": "fdmarl",
    "paper_frozen": "fdmarl",
    "grounded_c16": "fdmarl_grounded",
    "ia2c": "ia2c",
}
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
    TableRow(
        "comm. length 8, message policy not updated (`fdmarl`, `comm_coef: 0`; the paper's Fig. 13)",
        "paper_frozen",
        "fdmarl",
        {},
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
    TableRow("scripted: corner convention, no channel (window only)", None, "corner", {}),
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
    kinds = [table_row.kind] if table_row.kind is not None else [*KINDS, REFERENCES_KIND]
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
    """
    The row's mean ± std over seeds in one setting and metric; a success cell of a learner with a channel adds its
    content value (live minus shuffled messages, in points) when every seed measured it.
    """
    found = runs(table_row, size, distance, rewarded)
    values = [value for run in found if (value := metric(run, name, rewarded)) is not None]
    if not values:
        return "-"
    digits = 1 if name == "success" else 2
    spread = f" ± {statistics.stdev(values):.{digits}f}" if len(values) > 1 else ""
    text = f"{statistics.fmean(values):.{digits}f}{spread} ({len(values)})"
    if name == "success" and table_row.kind not in (None, "ia2c") and all(CONTENT in run for run in found):
        text += f", content {statistics.fmean(100 * run[CONTENT] for run in found):.1f}"
    return text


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


def _steps(steps: int) -> str:
    return f"{steps / 1e6:g}M" if steps >= 1_000_000 else f"{steps // 1000}k"


def curve_table(size: int, distance: str, rewarded: str) -> list[str]:
    """Deterministic success (%) of each learner at every fifth of the budget, mean over the seeds with a curve."""
    points_at = [round(fraction * BUDGET_STEPS[size]) for fraction in CURVE_FRACTIONS]
    lines = ["| method | " + " | ".join(_steps(steps) for steps in points_at) + " |", "|---|" + "---|" * len(points_at)]
    for table_row in ROWS:
        found = [run for run in runs(table_row, size, distance, rewarded) if run.get("curve")]
        if table_row.kind is None or not found:
            continue
        lines.append(f"| {table_row.title} | " + " | ".join(curve_cells(found, points_at)) + " |")
    return lines if len(lines) > 2 else []


def curve_episodes() -> str:
    """The episodes per curve point of the runs with a curve (``--curve-episodes``), e.g. ``"100"``."""
    counts = {
        run["curve"].get("episodes")
        for table_row in ROWS
        if table_row.kind is not None
        for size, distance in COLUMNS
        for rewarded in REWARDED
        for run in runs(table_row, size, distance, rewarded)
        if run.get("curve")
    }
    return " / ".join(str(count) for count in sorted(counts - {None})) or "the"


def curve_sections() -> list[str]:
    lines: list[str] = []
    for rewarded in REWARDED:
        for size, distance in COLUMNS:
            table_lines = curve_table(size, distance, rewarded)
            if table_lines:
                lines += [f"### {_column(size, distance)}, {'both' if rewarded == 'both' else 'only alpha'} rewarded", ""]
                lines += [*table_lines, ""]
    return lines or ["No run recorded a curve yet.", ""]


def training_speed_table() -> list[str]:
    """Median env steps per second of training of each learner per grid size, over every setting's runs."""
    lines = ["| method | " + " | ".join(f"{size}x{size}" for size in SIZES) + " |", "|---|" + "---|" * len(SIZES)]
    for table_row in ROWS:
        if table_row.kind is None:
            continue
        cells = []
        for size in SIZES:
            size_runs = [
                run for distance in DISTANCE for rewarded in REWARDED for run in runs(table_row, size, distance, rewarded)
            ]
            cells.append(speed_cell(size_runs))
        lines.append(f"| {table_row.title} | " + " | ".join(cells) + " |")
    return lines


def env_speed_lines() -> list[str]:
    """The batched env's stepping beside the per-copy loop (``benchmarks.runners.env_speed --n-envs 16``)."""
    path = RESULTS_DIR / SPEED_FILE
    if not path.is_file():
        return [f"Not measured yet (`{SPEED_FILE}`).", ""]
    report = json.loads(path.read_text())
    lines = [
        f"Random-action env steps per second of {report['n_envs']} env copies (summed over the copies; median of "
        f"{report['repeats']} repeats of {report['steps']} steps, the loop and the batched env timed side by side; "
        f"`{report.get('command', '-')}`, {report.get('date', '-')}).",
        "",
        "| env id | per-copy loop | batched | speed-up |",
        "|---|---|---|---|",
    ]
    for result in report["results"]:
        loop, batched = result["median_loop_steps_per_s"], result["median_batched_steps_per_s"]
        lines.append(f"| `{result['env_id']}` | {loop:,.0f} | {batched:,.0f} | {batched / loop:.1f}x |")
    return [*lines, ""]


def meeting_lines() -> list[str]:
    """The teams' meeting places (``benchmarks.runners.meeting_places``), one table row per player and file."""
    lines = [
        "| setting | player | success % | meetings in the fullest quarter | mean distance to a corner (cells) |",
        "|---|---|---|---|---|",
    ]
    for path in sorted(RESULTS_DIR.glob("meeting_places_*.json")):
        report = json.loads(path.read_text())
        setting = path.stem.removeprefix("meeting_places_")
        for label, player in report["players"].items():
            distance = player["mean_corner_distance"]
            lines.append(
                f"| `{setting}` | {label} | {100 * player['success']:.1f} | "
                f"{100 * player['top_quarter_share']:.0f} % ({player['top_quarter']}) | "
                f"{'-' if distance is None else f'{distance:.1f}'} |"
            )
    return lines if len(lines) > 2 else ["Not measured yet (`benchmarks.runners.meeting_places`)."]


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
        "is not ours); with the distance reward, a team that stays near its partner without meeting collects "
        "`size / d` at every step, so this metric can rank a team that hovers above one that meets. The paper's "
        "numbers: its Table V (both agents rewarded).",
        "",
    ]
    titles = {"success": "Success rate (%)", "trajectory_difference": "Trajectory difference (steps)",
              "average_reward": "Average reward"}  # fmt: skip
    for rewarded, heading in (("both", "Both agents rewarded"), ("alpha", "Only alpha rewarded (the paper's Fig. 12)")):
        lines += [f"## {heading}", ""]
        for name in METRICS:
            lines += [f"### {titles[name]}", "", *table(rewarded, name), ""]
    lines += [
        "## Learning curves (the paper's Figs. 11 and 12)",
        "",
        f"Success (%) of the deterministic policies on the first {curve_episodes()} evaluation episodes of each seed, at "
        "the env steps of training in the header (mean over the seeds that recorded a curve, their number in brackets).",
        "",
        *curve_sections(),
        "## Where the teams meet",
        "",
        "Alpha's cell when the agents meet, over the successful episodes of a seed's evaluation episodes "
        "(deterministic policies, live messages; `python -m benchmarks.runners.meeting_places`, its files "
        "`meeting_places_<setting>_seed<s>.json` name the teams it played: a run's checkpoint at the budget, one "
        "rollout before the team Table V evaluated, or that team): the share of the meetings in the quarter of the "
        "grid that holds the most, and the mean Manhattan distance of the meeting cell to the nearest corner. The "
        "window shows the grid's border as wall, so agents that walk the same way meet in the same corner with no "
        "channel (`corner`); a team whose meetings crowd into one quarter far above the random walk's share meets by "
        "such a convention.",
        "",
        *meeting_lines(),
        "",
        "## Training speed",
        "",
        "Env steps per second of training (median over every setting's runs; one training per core on a 2-core "
        "machine, both cores busy), evaluations excluded.",
        "",
        *training_speed_table(),
        "",
        "## Env speed",
        "",
        *env_speed_lines(),
    ]
    return "\n".join(lines).rstrip() + "\n"
