"""
What ``benchmarks.runners.throughput`` derives from its timed runs: the cases it measures, their rates and medians, the
ratios of cases measured side by side, issue 7's targets, the printed tables and the JSON (also rebuilt from a
stored one by ``--resummarize``).
"""

from __future__ import annotations

import datetime
import json
import statistics
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmarks.common.throughput_setup import DIFFICULTIES, ENGINES, TJ_METHODS

TARGETS = {
    "tj_easy_fdmarl_stacked_env_steps_per_s": (">=", 5000.0),
    "tj_hard_over_easy_per_env_step_cost_fdmarl_stacked": ("<=", 2.5),
    "tj_easy_fdmarl_over_ia2c_stacked": (">=", 0.7),
    "tj_medium_fdmarl_over_ia2c_stacked": (">=", 0.7),
    "tj_hard_fdmarl_over_ia2c_stacked": (">=", 0.7),
    "grid_meet_team_over_sb3_a2c_agent_steps": (">=", 1.5),
    "speaker_listener_fdmarl_stacked_env_steps_per_s": (">=", 2800.0),
    "speaker_listener_ia2c_stacked_env_steps_per_s": (">=", 2800.0),
}
BASELINES = {
    "tj_easy_fdmarl_stacked_env_steps_per_s": "issue 7: ~1,430 env steps per CPU-s before the stacked engine",
    "grid_meet_team_over_sb3_a2c_agent_steps": "0.874 (benchmarks/results/grid_meet_throughput.json, commit e614c69)",
    "speaker_listener_fdmarl_stacked_env_steps_per_s": "issue 7: 1,870 before the stacked engine",
    "speaker_listener_ia2c_stacked_env_steps_per_s": "issue 7: 4,019 before the stacked engine",
}


@dataclass
class Case:
    """One model to time: ``build`` makes it (not timed), ``agents`` is the number of agent slots per env step."""

    scenario: str
    name: str
    build: Callable[[], Any]
    agents: int
    settings: dict[str, Any]
    model: Any = None
    layout: dict[str, Any] | None = None
    runs: list[dict[str, float]] = field(default_factory=list)

    @property
    def key(self) -> str:
        return f"{self.scenario}/{self.name}"


def rates(run: dict[str, float], agents: int) -> dict[str, float]:
    return {
        "env_steps_per_s": run["env_steps"] / run["wall_s"],
        "agent_steps_per_s": agents * run["env_steps"] / run["wall_s"],
        "env_steps_per_cpu_s": run["env_steps"] / run["cpu_s"],
        "agent_steps_per_cpu_s": agents * run["env_steps"] / run["cpu_s"],
    }


def case_summary(case: Case) -> dict[str, Any]:
    per_repeat = [dict(run, **rates(run, case.agents)) for run in case.runs]
    medians = {
        f"median_{key}": statistics.median(run[key] for run in per_repeat)
        for key in ("env_steps_per_s", "agent_steps_per_s", "env_steps_per_cpu_s", "agent_steps_per_cpu_s")
    }
    return {
        "scenario": case.scenario,
        "case": case.name,
        "agents": case.agents,
        "settings": case.settings,
        "engine_layout": case.layout,
        **medians,
        "repeats": per_repeat,
    }


def per_repeat_ratio(cases: dict[str, Case], numerator: str, denominator: str, key: str) -> list[float]:
    """``numerator / denominator`` of one rate, repeat by repeat (the two cases measured side by side)."""
    if numerator not in cases or denominator not in cases:
        return []
    a, b = cases[numerator], cases[denominator]
    return [rates(x, a.agents)[key] / rates(y, b.agents)[key] for x, y in zip(a.runs, b.runs, strict=False)]


def compute_ratios(cases: dict[str, Case], difficulties: list[str]) -> dict[str, dict[str, Any]]:
    """Every ratio the targets and the report use: per-repeat values and their median, of wall and of CPU rates."""
    specs: dict[str, tuple[str, str, str, str]] = {}
    for difficulty in difficulties:
        tj = f"tj_{difficulty}"
        for engine in ENGINES:
            specs[f"{tj}_fdmarl_over_ia2c_{engine}"] = (
                f"{tj}/fdmarl/{engine}",
                f"{tj}/ia2c/{engine}",
                "env_steps_per_s",
                "env steps/s of fdmarl / of ia2c",
            )
        for method in TJ_METHODS:
            specs[f"{tj}_{method}_stacked_over_loop"] = (
                f"{tj}/{method}/stacked",
                f"{tj}/{method}/loop",
                "env_steps_per_s",
                "speed-up of the stacked engine over the loop engine",
            )
    if "hard" in difficulties and "easy" in difficulties:
        for method in TJ_METHODS:
            for engine in ENGINES:
                # per-env-step cost ratio hard / easy = env steps/s of easy / of hard
                specs[f"tj_hard_over_easy_per_env_step_cost_{method}_{engine}"] = (
                    f"tj_easy/{method}/{engine}",
                    f"tj_hard/{method}/{engine}",
                    "env_steps_per_s",
                    "per-env-step cost of hard (20 slots) / of easy (5 slots)",
                )
    specs["grid_meet_team_over_sb3_a2c_agent_steps"] = (
        "grid_meet/fdmarl/stacked",
        "grid_meet/sb3_a2c",
        "agent_steps_per_s",
        "agent-steps/s of the FD-MARL team / of plain SB3 A2C",
    )
    specs["speaker_listener_fdmarl_over_ia2c_stacked"] = (
        "speaker_listener/fdmarl/stacked",
        "speaker_listener/ia2c/stacked",
        "env_steps_per_s",
        "env steps/s of fdmarl / of ia2c",
    )
    ratios = {}
    for name, (numerator, denominator, key, meaning) in specs.items():
        values = per_repeat_ratio(cases, numerator, denominator, key)
        per_cpu = per_repeat_ratio(cases, numerator, denominator, key.replace("_per_s", "_per_cpu_s"))
        if values:
            ratios[name] = {
                "meaning": meaning,
                "numerator": numerator,
                "denominator": denominator,
                "rate": key,
                "per_repeat": values,
                "median": statistics.median(values),
                "per_repeat_per_cpu_s": per_cpu,
                "median_per_cpu_s": statistics.median(per_cpu),
            }
    return ratios


def evaluate_targets(summaries: dict[str, dict[str, Any]], ratios: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    values: dict[str, tuple[float, float | None]] = {}
    for name, (case_key, rate) in {
        "tj_easy_fdmarl_stacked_env_steps_per_s": ("tj_easy/fdmarl/stacked", "env_steps"),
        "speaker_listener_fdmarl_stacked_env_steps_per_s": ("speaker_listener/fdmarl/stacked", "env_steps"),
        "speaker_listener_ia2c_stacked_env_steps_per_s": ("speaker_listener/ia2c/stacked", "env_steps"),
    }.items():
        if case_key in summaries:
            summary = summaries[case_key]
            values[name] = (summary[f"median_{rate}_per_s"], summary[f"median_{rate}_per_cpu_s"])
    for name in TARGETS:
        if name in ratios:
            values[name] = (ratios[name]["median"], ratios[name]["median_per_cpu_s"])
    targets = {}
    for name, (op, threshold) in TARGETS.items():
        if name not in values:
            continue
        value, per_cpu = values[name]
        met = value >= threshold if op == ">=" else value <= threshold
        targets[name] = {"target": f"{op} {threshold:g}", "value": value, "met": met}
        if per_cpu is not None:
            targets[name]["value_per_cpu_s"] = per_cpu
            targets[name]["met_per_cpu_s"] = per_cpu >= threshold if op == ">=" else per_cpu <= threshold
        if name in BASELINES:
            targets[name]["before"] = BASELINES[name]
    return targets


def print_tables(summaries: dict[str, dict[str, Any]], ratios: dict[str, dict[str, Any]], targets: dict[str, Any]) -> None:
    header = (
        f"{'scenario':<18} {'case':<16} {'agents':>6} {'env steps/s':>12} {'agent-steps/s':>14} "
        f"{'env steps/cpu-s':>16}   {'repeats (env steps/s)':<40}"
    )
    print("\nmedians over repeats")
    print(header)
    print("-" * len(header))
    for summary in summaries.values():
        per_repeat = " ".join(f"{run['env_steps_per_s']:.0f}" for run in summary["repeats"])
        print(
            f"{summary['scenario']:<18} {summary['case']:<16} {summary['agents']:>6} "
            f"{summary['median_env_steps_per_s']:>12.0f} "
            f"{summary['median_agent_steps_per_s']:>14.0f} {summary['median_env_steps_per_cpu_s']:>16.0f}   {per_repeat:<40}"
        )
    print("\nratios (median of per-repeat ratios; of wall-clock rates, of CPU-time rates)")
    for name, ratio in ratios.items():
        print(f"  {name:<58} {ratio['median']:>7.3f} {ratio['median_per_cpu_s']:>7.3f}   ({ratio['meaning']})")
    print("\ntargets")
    for name, target in targets.items():
        extra = f", per CPU-s {target['value_per_cpu_s']:.3f}" if "value_per_cpu_s" in target else ""
        print(f"  {name:<58} {target['value']:>9.3f} {target['target']:>9}  {'MET' if target['met'] else 'not met'}{extra}")


def build_result(cases: list[Case], meta: dict[str, Any]) -> dict[str, Any]:
    """The JSON: ``meta`` (date, commit, machine, settings, ...) plus everything derived from the cases' runs."""
    by_key = {case.key: case for case in cases}
    summaries = {case.key: case_summary(case) for case in cases if case.runs}
    difficulties = [d for d in DIFFICULTIES if any(case.scenario == f"tj_{d}" for case in cases)]
    ratios = compute_ratios(by_key, difficulties)
    return dict(meta, targets=evaluate_targets(summaries, ratios), ratios=ratios, cases=summaries)


def resummarize(path: Path, out: Path) -> dict[str, Any]:
    """Recompute medians, ratios and targets from the per-repeat runs stored in an earlier JSON of this script."""
    stored = json.loads(path.read_text())
    cases = []
    for summary in stored["cases"].values():
        case = Case(summary["scenario"], summary["case"], lambda: None, summary["agents"], summary["settings"])
        case.layout = summary["engine_layout"]
        case.runs = [{key: run[key] for key in ("env_steps", "wall_s", "cpu_s")} for run in summary["repeats"]]
        cases.append(case)
    meta = {key: value for key, value in stored.items() if key not in ("targets", "ratios", "cases")}
    meta["resummarized"] = {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "how": "python -m benchmarks.runners.throughput --resummarize: medians, ratios (of wall-clock and of CPU-time "
        "rates) and targets recomputed from the stored per-repeat runs (no new runs)",
    }
    result = build_result(cases, meta)
    out.write_text(json.dumps(result, indent=2) + "\n")
    return result
