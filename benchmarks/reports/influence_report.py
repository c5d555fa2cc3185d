"""
The results page of the influence reward (issue 47), written from its result files only.

    python -m benchmarks.reports.influence_report    # writes docs/results_influence.md
    python -m benchmarks.reports.influence_report --check    # exits 1 when the committed page differs from the files

Paired comparisons: every task of ``PAIRED`` pairs ``fdmarl_grounded_influence`` (B) with ``fdmarl_grounded`` (A) seed
by seed on the same evaluation episodes; the one-sided p-value of "B above A" is an exact sign-flip permutation test of
the paired differences (all 2^n sign assignments). Influence columns are the probe of
``sb3_fdmarl.influence_probe`` (nats per counted step), with policy counterfactuals and with marginal ones (``c~``:
messages the agent sent at other steps).
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
from typing import Any

from benchmarks.common import REPOSITORY, RESULTS_DIR

PAGE = REPOSITORY / "docs" / "results_influence.md"
A, B = "fdmarl_grounded", "fdmarl_grounded_influence"
PAIRED: dict[str, tuple[str | tuple[str, ...], str]] = {  # task: (result file or files, metric)
    "grid_meet_v1-16x16": ("influence_grid_meet_v1-16x16_1M.json", "success"),
    "simple_speaker_listener_v4": ("influence_simple_speaker_listener_v4_1M.json", "return"),
    "traffic_junction_v1-medium, comm_dim 16 (grounded runs at c3afac8, + influence at acb1caf)": (
        (
            "communication_tj_medium_grounded_c16_seed0_2M.json",
            "communication_tj_medium_grounded_c16_seed1_2M.json",
            "communication_tj_medium_grounded_influence_c16_seed0_2M.json",
            "communication_tj_medium_grounded_influence_c16_seed1_2M.json",
        ),
        "success",
    ),
}
VARIANTS = {  # other runs of B, each beside the A runs of its task's paired file
    "grid_meet_v1-16x16, decoder also reconstructs the sent action": "influence_grid_meet_v1-16x16_1M_decoder_action.json",
    "grid_meet_v1-16x16, counterfactuals among the messages sent (`counterfactual_messages: marginal`)": (
        "influence_grid_meet_v1-16x16_1M_marginal.json"
    ),
}
SCREEN = "influence_screen_grid_meet_v1-8x8_300k_{}.json"
SCREEN_ROWS = {  # file suffix: (message policy gradient, comm reward)
    "grounded": ("none (`fdmarl_grounded`)", "-"),
    "c01_i0": ("`comm_coef` 0.1", "env reward"),
    "c01_i01": ("`comm_coef` 0.1", "env reward + 0.1 x action influence"),
    "c01_i1": ("`comm_coef` 0.1", "env reward + 1.0 x action influence"),
    "c001_i1": ("`comm_coef` 0.01", "env reward + 1.0 x action influence"),
    "r0_c01_i1": ("`comm_coef` 0.1", "1.0 x action influence alone (`r_env_weight` 0, `fdmarl_grounded_influence`)"),
}
THROUGHPUT = "throughput_commits_591611f_tj_v1_easy_entries.json"
GRADIENTS = "gradient_split_grounded_influence.json"


def learners(names: str | tuple[str, ...]) -> list[dict[str, Any]]:
    """The learner runs of the result files ``names`` (one name or several), those that exist."""
    runs = []
    for name in (names,) if isinstance(names, str) else names:
        path = RESULTS_DIR / name
        if path.exists():
            runs += [run for run in json.loads(path.read_text())["runs"] if run["kind"] == "learner"]
    return runs


def value(run: dict[str, Any], metric: str) -> float:
    return 100 * run[metric] if metric == "success" else run[metric]


def one_sided_p(differences: list[float]) -> float:
    """P(mean of randomly signed differences >= the observed mean): exact over every sign assignment."""
    observed = statistics.fmean(differences)
    flips = list(itertools.product((1, -1), repeat=len(differences)))
    at_least = sum(
        statistics.fmean(s * d for s, d in zip(signs, differences, strict=True)) >= observed - 1e-12 for signs in flips
    )
    return at_least / len(flips)


PROBE_KEYS = ("influence_message", "influence_action", "influence_message_marginal", "influence_action_marginal")


def probe_cell(a: dict[str, Any], b: dict[str, Any], key: str) -> str:
    """Both runs' probe value of ``key`` (runs measured before the marginal counterfactuals have none: ``-``)."""
    return " / ".join(f"{run[key]:.4f}" if key in run else "-" for run in (a, b))


def fmt(number: float, metric: str) -> str:
    return f"{number:.1f}" if metric == "success" else f"{number:.2f}"


def paired_section(task: str, names: str | tuple[str, ...], metric: str) -> list[str]:
    runs = learners(names)
    name = names if isinstance(names, str) else "`, `".join(path for path in names if (RESULTS_DIR / path).exists())
    by_seed = {(run["method"], run["seed"]): run for run in runs}
    seeds = sorted(seed for method, seed in by_seed if method == A and (B, seed) in by_seed)
    unit = "success %" if metric == "success" else "team return"
    lines = [f"### {task}, {runs[0]['timesteps'] if runs else '?'} env steps ({unit}; `{name}`)", ""]
    if not seeds:
        return [*lines, "No paired seed finished yet.", ""]
    lines += [
        "| seed | grounded | + action influence | difference | content, grounded | content, + influence "
        "| eq. (2), grounded / + | action, grounded / + | eq. (2), marginal c~ | action, marginal c~ |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    differences = []
    for seed in seeds:
        a, b = by_seed[A, seed], by_seed[B, seed]
        difference = value(b, metric) - value(a, metric)
        differences.append(difference)
        content = [
            f"{100 * run['content_value']:.1f}" if metric == "success" else f"{run['content_value']:+.2f}" for run in (a, b)
        ]
        lines.append(
            f"| {seed} | {fmt(value(a, metric), metric)} | {fmt(value(b, metric), metric)} | {difference:+.1f} "
            f"| {content[0]} | {content[1]} | " + " | ".join(probe_cell(a, b, key) for key in PROBE_KEYS) + " |"
        )
    means = [statistics.fmean(value(by_seed[m, s], metric) for s in seeds) for m in (A, B)]
    spread = statistics.stdev(differences) if len(differences) > 1 else float("nan")
    lines += [
        "",
        f"Means over {len(seeds)} seeds: grounded {fmt(means[0], metric)}, + action influence {fmt(means[1], metric)}; "
        f"paired difference {statistics.fmean(differences):+.2f} (std {spread:.2f}), "
        + (
            f'one-sided p = {one_sided_p(differences):.3f} for "+ action influence above grounded".'
            if len(differences) > 1
            else "no test with one seed."
        ),
        "",
    ]
    return lines


def variant_lines() -> list[str]:
    lines = [
        "### Variants of the combined method",
        "",
        "| variant | seed | success % | grounded, same seed | content |",
        "|---|---|---|---|---|",
    ]
    grounded = {run["seed"]: run for run in learners(PAIRED["grid_meet_v1-16x16"][0]) if run["method"] == A}
    for title, name in VARIANTS.items():
        for run in sorted(learners(name), key=lambda run: run["seed"]):
            if run["method"] != B:
                continue
            same = grounded.get(run["seed"])
            reference = f"{100 * same['success']:.1f}" if same else "-"
            lines.append(
                f"| {title} | {run['seed']} | {100 * run['success']:.1f} | {reference} | {100 * run['content_value']:.1f} |"
            )
    return [*lines, ""]


def screen_lines() -> list[str]:
    lines = [
        "### A message policy gradient on the grounded channel: grid_meet_v1 8x8, 300k env steps",
        "",
        "| message policy gradient | comm reward | success %, seeds 0 / 1 | content value, seeds 0 / 1 |",
        "|---|---|---|---|",
    ]
    for suffix, (gradient, reward) in SCREEN_ROWS.items():
        runs = sorted(learners(SCREEN.format(suffix)), key=lambda run: run["seed"])
        success = " / ".join(f"{100 * run['success']:.1f}" for run in runs)
        content = " / ".join(f"{100 * run['content_value']:.1f}" for run in runs)
        lines.append(f"| {gradient} | {reward} | {success} | {content} |")
    return [*lines, "", f"Files: `{SCREEN.format('<row>')}`.", ""]


def gradient_lines() -> list[str]:
    path = RESULTS_DIR / GRADIENTS
    if not path.exists():
        return []
    cases = json.loads(path.read_text())["median_gradient_norms"]
    lines = [
        f"### Gradient norm of each loss term of one agent's update (`{GRADIENTS}`)",
        "",
        "| case | action policy gradient | value | message policy gradient | message autoencoder | sum (clipped to 0.5) |",
        "|---|---|---|---|---|---|",
    ]
    for case, norms in cases.items():
        terms = ("action_policy_gradient", "value", "message_policy_gradient", "message_autoencoder", "sum")
        lines.append(f"| {case} | " + " | ".join(f"{norms[term]:.3f}" for term in terms) + " |")
    return [*lines, ""]


def throughput_lines() -> list[str]:
    path = RESULTS_DIR / THROUGHPUT
    if not path.exists():
        return []
    report = json.loads(path.read_text())
    cases = report["cases"]
    lines = [
        f"### Training throughput at the traffic_junction_v1-easy entries' settings (`{THROUGHPUT}`)",
        "",
        f"Env steps per CPU-second, medians of {report['settings']['repeats']} interleaved repeats, "
        f"base `{report['base'][:7]}`, head `{report['head'][:7]}`:",
        "",
        "| method | base | head | head / base |",
        "|---|---|---|---|",
    ]
    for case, row in cases.items():
        method = case.split("/", 1)[1]
        lines.append(f"| {method} | {row['base_median']:,.0f} | {row['head_median']:,.0f} | {row['head_over_base']:.3f} |")
    grounded, ia2c = cases.get("v1-easy/fdmarl_grounded"), cases.get("v1-easy/ia2c")
    if grounded and ia2c:
        lines += ["", f"`fdmarl_grounded` over `ia2c` at the head: {grounded['head_median'] / ia2c['head_median']:.3f}."]
    return [*lines, ""]


def page() -> str:
    lines = [
        "# Results: the influence reward",
        "",
        "Written by `python -m benchmarks.reports.influence_report` from `benchmarks/results/` (do not edit by hand).",
        "What the methods are: `influence.md`.",
        "",
    ]
    for task, (name, metric) in PAIRED.items():
        lines += paired_section(task, name, metric)
    lines += variant_lines() + screen_lines() + gradient_lines() + throughput_lines()
    return "\n".join(lines).rstrip() + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.splitlines()[1])
    parser.add_argument("--check", action="store_true", help="compare with the committed page instead of writing it")
    args = parser.parse_args()
    text = page()
    if args.check:
        if not PAGE.exists() or PAGE.read_text() != text:
            print(f"{PAGE.relative_to(REPOSITORY)} differs from its result files: run python -m {__spec__.name}")
            sys.exit(1)
        return
    PAGE.write_text(text)
    print(f"wrote {PAGE.relative_to(REPOSITORY)}")


if __name__ == "__main__":
    main()
