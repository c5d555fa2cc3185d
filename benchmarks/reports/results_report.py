"""
The project's result pages, written from the result files only: one script for every generated table.

    python -m benchmarks.reports.results_report    # writes the pages below
    python -m benchmarks.reports.results_report --check    # exits 1 when a committed page differs from the files

It writes

- ``docs/results.md``: the headline table (every method of ``METHODS`` on every task of ``HEADLINE``, mean and std over
  the seeds of the files each cell names, with the content value) and each cell's per-seed numbers and files;
- README.md's headline table, between the ``<!-- headline:start -->`` / ``<!-- headline:end -->`` markers;
- ``benchmarks/results/INDEX.md``: every result file with its benchmark, date, commit and command;
- ``docs/results_influence.md`` (``influence_report.py``);
- ``docs/results_table2.md``, the paper's Table II beside ours (``table2_report.py``);
- ``docs/results_privacy.md``, what messages give away and what privacy costs (``privacy_report.py``);
- ``docs/results_table5.md``, the paper's Table V (the grid-world) beside ours (``table5_report.py``);
- ``docs/results_cleanup.md``, the paper's Fig. 10 (Cleanup) beside ours (``cleanup_report.py``);
- ``docs/results_ray.md``, training speed on the Ray engine (``ray_speed_report.py``).

A cell is declared by the files it reads and the method it picks from them; numbers are never typed by hand. Results
written before 2026-12-24 call the paper's method ``fdmarl_paper``: it is read as ``fdmarl``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

from benchmarks.common import REPOSITORY, RESULTS_DIR
from benchmarks.reports import (
    cleanup_report,
    influence_report,
    privacy_report,
    ray_speed_report,
    table2_report,
    table5_report,
)
from benchmarks.reports.result_cells import CONTENT, Row, fmt, read, runs_of, seeds_glob, summary, value

RESULTS_PAGE = REPOSITORY / "docs" / "results.md"
README = REPOSITORY / "README.md"
INDEX = RESULTS_DIR / "INDEX.md"
START, END = "<!-- headline:start -->", "<!-- headline:end -->"
METHODS = {  # zoo algo: column title
    "fdmarl_grounded": "`fdmarl_grounded`",
    "fdmarl_grounded_influence": "`fdmarl_grounded_influence`",
    "fdmarl": "`fdmarl` (paper)",
    "ia2c": "`ia2c`",
}


HEADLINE = [
    Row(
        "traffic_junction_v1-easy",
        "2M",
        "success",
        {
            "fdmarl_grounded": seeds_glob("communication_tj_grounded_c16_seed{}_2M.json", range(4)),
            "fdmarl": ("communication_tj_autoencoder_2M.json",),  # seeds 0 and 1, beside fdmarl_autoencoder
            "ia2c": seeds_glob("communication_tj_ia2c_seed{}_2M.json", range(6)),
        },
    ),
    Row(
        "traffic_junction_v1-medium",
        "2M",
        "success",
        {
            "fdmarl_grounded": seeds_glob("communication_tj_medium_grounded_c16_seed{}_2M.json", range(2)),
            "fdmarl": seeds_glob("communication_tj_medium_paper_seed{}_2M.json", range(2)),
            "ia2c": seeds_glob("communication_tj_medium_ia2c_seed{}_2M.json", range(2)),
        },
    ),
    Row(
        "grid_meet_v1-8x8",
        "300k",
        "success",
        {
            "fdmarl_grounded": ("communication_8x8_300k_merged.json",),
            "fdmarl": ("communication_8x8_300k_methods_merged.json",),
            "ia2c": ("communication_8x8_300k_merged.json",),
        },
    ),
    Row(
        "grid_meet_v1-16x16",
        "1M",
        "success",
        {
            "fdmarl_grounded": ("influence_grid_meet_v1-16x16_1M.json",),
            "fdmarl_grounded_influence": ("influence_grid_meet_v1-16x16_1M.json",),
            "fdmarl": ("communication_16x16.json",),
            "ia2c": ("communication_16x16.json",),
        },
    ),
    Row(
        "grid_meet_v1-32x32",
        "2M",
        "success",
        {
            "fdmarl_grounded": seeds_glob("communication_32x32_grounded_c16_seed{}_2M.json", range(2)),
            "fdmarl": ("communication_32x32_paper_seed0_2M.json",),
            "ia2c": seeds_glob("communication_32x32_ia2c_seed{}_2M.json", range(2)),
        },
    ),
    Row(
        "simple_speaker_listener_v4",
        "1M",
        "return",
        {
            "fdmarl_grounded": ("influence_simple_speaker_listener_v4_1M.json",),
            "fdmarl_grounded_influence": ("influence_simple_speaker_listener_v4_1M.json",),
            "fdmarl": seeds_glob("communication_speaker_listener_paper_seed{}_1M.json", range(2)),
            "ia2c": seeds_glob("communication_speaker_listener_ia2c_seed{}_1M.json", range(3)),
        },
    ),
    Row(
        "simple_reference_v3",
        "2M",
        "return",
        {
            "fdmarl_grounded": seeds_glob(
                "communication_simple_reference_grounded_c16_factored_local0_seed{}_2M.json", range(3)
            ),
            "ia2c": seeds_glob("communication_simple_reference_ia2c_factored_local0_seed{}_2M.json", range(3)),
        },
    ),
]


def cell(row: Row, method: str) -> str:
    runs = runs_of(row, method)
    if not runs:
        return "-"
    scores = [value(run, row.metric, row.metric) for _, run in runs]
    text = f"{summary(scores, row.metric)} ({len(runs)})"
    if method != "ia2c" and all(CONTENT in run for _, run in runs):
        contents = [value(run, CONTENT, row.metric) for _, run in runs]
        text += f", content {fmt(statistics.fmean(contents), row.metric)}"
    return text


def headline_table() -> list[str]:
    lines = [
        "| task | budget (env steps) | metric | " + " | ".join(METHODS.values()) + " |",
        "|---|---|---|" + "---|" * len(METHODS),
    ]
    for row in HEADLINE:
        unit = "success %" if row.metric == "success" else "team return"
        cells = " | ".join(cell(row, method) for method in METHODS)
        lines.append(f"| {row.task} | {row.budget} | {unit} | {cells} |")
    return [
        *lines,
        "",
        "Mean ± std over seeds (the number of seeds in brackets), 200 evaluation episodes per seed, deterministic "
        "policies; content = the metric with live messages minus with each message replaced by one its sender sent in "
        "another episode (points of success, or return). `-`: not run at that budget.",
    ]


def detail_lines() -> list[str]:
    lines: list[str] = []
    for row in HEADLINE:
        lines += [f"### {row.task}, {row.budget} env steps", "", "| method | seed | metric | content | commit | file |"]
        lines.append("|---|---|---|---|---|---|")
        for method in METHODS:
            for name, run in runs_of(row, method):
                content = run.get(CONTENT)
                content_text = fmt(value(run, CONTENT, row.metric), row.metric) if content is not None else "-"
                lines.append(
                    f"| `{method}` | {run['seed']} | {fmt(value(run, row.metric, row.metric), row.metric)} "
                    f"| {content_text} | `{str(read(name).get('commit', '?'))[:7]}` | `{name}` |"
                )
        lines.append("")
    return lines


def results_page() -> str:
    lines = [
        "# Results",
        "",
        "Written by `python -m benchmarks.reports.results_report` from the files in `benchmarks/results/` (a test regenerates "
        "this page and fails when it differs). Every file's command and commit: `benchmarks/results/INDEX.md`. Budgets "
        "are env steps summed over the env copies; the machine had 2 CPU cores and no GPU.",
        "",
        "## Headline",
        "",
        *headline_table(),
        "",
        "More: [the influence reward](results_influence.md), and the dated [results log](history.md) with every "
        "measurement and its reasoning.",
        "",
        "## Per seed",
        "",
        *detail_lines(),
    ]
    return "\n".join(lines).rstrip() + "\n"


def readme_text(readme: str) -> str:
    if START not in readme or END not in readme:
        raise ValueError(f"README.md has no {START} ... {END} block for the headline table")
    head, rest = readme.split(START, 1)
    _, tail = rest.split(END, 1)
    return head + START + "\n" + "\n".join(headline_table()) + "\n" + END + tail


def index_text() -> str:
    lines = [
        "# Result files",
        "",
        "Written by `python -m benchmarks.reports.results_report`: every JSON file of this folder with the benchmark that "
        "wrote it, its date, commit and command (`-`: not recorded by that benchmark).",
        "",
        "| file | benchmark | date | commit | command |",
        "|---|---|---|---|---|",
    ]
    for path in sorted(RESULTS_DIR.rglob("*.json")):
        try:
            report = json.loads(path.read_text())
        except json.JSONDecodeError:
            report = {}
        report = report if isinstance(report, dict) else {}
        command = str(report.get("command", "-")).replace("|", "\\|")
        commit = str(report.get("commit", "-"))[:7]
        lines.append(
            f"| `{path.relative_to(RESULTS_DIR)}` | {report.get('benchmark', '-')} | {str(report.get('date', '-'))[:10]} "
            f"| `{commit}` | `{command}` |"
        )
    return "\n".join(lines) + "\n"


def pages() -> dict[Path, str]:
    """Every generated page and the text the result files give it."""
    return {
        RESULTS_PAGE: results_page(),
        README: readme_text(README.read_text()),
        INDEX: index_text(),
        influence_report.PAGE: influence_report.page(),
        table2_report.PAGE: table2_report.page(),
        privacy_report.PAGE: privacy_report.page(),
        table5_report.PAGE: table5_report.page(),
        cleanup_report.PAGE: cleanup_report.page(),
        ray_speed_report.PAGE: ray_speed_report.page(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--check", action="store_true", help="exit 1 when a committed page differs from the files")
    args = parser.parse_args()
    stale = [path for path, text in pages().items() if not path.exists() or path.read_text() != text]
    if args.check:
        for path in stale:
            print(f"{path.relative_to(REPOSITORY)} differs from what the result files give: run python -m {__spec__.name}")
        sys.exit(1 if stale else 0)
    for path, text in pages().items():
        path.write_text(text)
        print(f"wrote {path.relative_to(REPOSITORY)}")


if __name__ == "__main__":
    main()
