"""Where a team update's CPU time goes, phase by phase, for FD-MARL and independent A2C side by side.

Usage::

    python -m benchmarks.runners.cost_split [--difficulty easy] [--repeats 5] [--timesteps 20480] [--out PATH]

What it measures: ``benchmarks.runners.throughput``'s Traffic Junction settings (16 env copies, stacked engine, n_steps 8,
64-64 networks; ``fdmarl``: comm 8, influence 0.1; ``ia2c``: no channel), one process, one torch thread. Each
repeat trains both teams for ``--timesteps`` env steps (order alternating) after an untimed warm-up, with the
process CPU time of these phases summed: the agents' decisions, the env step, the influence estimate, the MOC
update and the A2C update (both heads, one backward) of every stacked group; ``other`` is the rest of ``learn``
(inputs, routing, buffer adds, GAE, callbacks, logging). Reported per update (``n_envs * n_steps`` env steps), as
medians over repeats, and the FD-MARL / independent A2C throughput ratio twice: measured, and with the influence
estimate and the MOC update taken out (what the ratio would be if both cost nothing; issue 7 asks for >= 0.7).
"""

import argparse
import statistics
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch as th

from benchmarks.common import RESULTS_DIR
from benchmarks.common.provenance import git_commit, machine_info, write_report
from benchmarks.common.throughput_setup import POLICY_KWARGS, TJ_AGENT_KWARGS, TJ_METHODS
from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs import traffic_junction_v0

N_ENVS = 16
WARMUP_TIMESTEPS = 2048
PHASES = ("decide", "env_step", "influence", "moc_update", "a2c_update", "other")


def _timed(function: Callable[..., Any], totals: dict[str, float], phase: str) -> Callable[..., Any]:
    def timed(*args: Any, **kwargs: Any) -> Any:
        start = time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            totals[phase] += time.process_time() - start

    return timed


def build_team(method: str, difficulty: str) -> tuple[FDMARL, dict[str, float]]:
    """A team of ``method`` whose engine phases add their CPU seconds to the returned totals."""
    team = FDMARL(
        "MlpCommPolicy",
        lambda: traffic_junction_v0.parallel_env(difficulty=difficulty),
        n_envs=N_ENVS,
        seed=0,
        engine="stacked",
        policy_kwargs=POLICY_KWARGS,
        agent_kwargs=TJ_AGENT_KWARGS,
        **TJ_METHODS[method],
    )
    if team.engine.loop.agents:
        raise RuntimeError(f"agents {sorted(team.engine.loop.agents)} run on the loop engine: not a stacked measurement")
    team.learn(WARMUP_TIMESTEPS)
    totals: dict[str, float] = defaultdict(float)
    engine = team.engine
    engine.decide = _timed(engine.decide, totals, "decide")
    engine.compute_influence = _timed(engine.compute_influence, totals, "influence")
    team.vec_env.step = _timed(team.vec_env.step, totals, "env_step")
    for _, group in engine.groups:
        group._train_mocs = _timed(group._train_mocs, totals, "moc_update")
        group._train_policies = _timed(group._train_policies, totals, "a2c_update")
    return team, totals


def measure(team: FDMARL, totals: dict[str, float], timesteps: int) -> dict[str, float]:
    """CPU milliseconds per update of every phase over ``learn(timesteps)``."""
    totals.clear()
    start_steps, start = team.num_timesteps, time.process_time()
    team.learn(timesteps, reset_num_timesteps=False)
    total = time.process_time() - start
    updates = (team.num_timesteps - start_steps) / (team.n_envs * team.n_steps)
    split = {phase: 1000 * totals[phase] / updates for phase in PHASES if phase != "other"}
    split["other"] = 1000 * total / updates - sum(split.values())
    split["total"] = 1000 * total / updates
    return split


def main() -> None:
    parser = argparse.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--difficulty", default="easy", choices=["easy", "medium", "hard"])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--timesteps", type=int, default=20480)
    parser.add_argument("--out", type=Path, default=RESULTS_DIR / "cost_split.json")
    args = parser.parse_args()
    th.set_num_threads(1)
    start, commit = time.perf_counter(), git_commit()
    teams = {method: build_team(method, args.difficulty) for method in ("fdmarl", "ia2c")}
    runs: dict[str, list[dict[str, float]]] = {method: [] for method in teams}
    for repeat in range(args.repeats):
        order = list(teams) if repeat % 2 == 0 else list(reversed(teams))
        for method in order:
            runs[method].append(measure(*teams[method], args.timesteps))
            print(f"repeat {repeat} {method}: {runs[method][-1]['total']:.2f} ms per update")
    medians = {
        method: {key: statistics.median(run[key] for run in method_runs) for key in method_runs[0]}
        for method, method_runs in runs.items()
    }
    ratios = [ia2c["total"] / fdmarl["total"] for fdmarl, ia2c in zip(runs["fdmarl"], runs["ia2c"], strict=True)]
    free = [
        ia2c["total"] / (fdmarl["total"] - fdmarl["influence"] - fdmarl["moc_update"])
        for fdmarl, ia2c in zip(runs["fdmarl"], runs["ia2c"], strict=True)
    ]
    report = {
        "benchmark": "cost_split",
        "date": time.strftime("%Y-%m-%d"),
        "commit": commit,
        "machine": machine_info(torch_threads=1),
        "settings": dict(vars(args), out=str(args.out), n_envs=N_ENVS, warmup_timesteps=WARMUP_TIMESTEPS, **TJ_AGENT_KWARGS),
        "unit": "process CPU milliseconds per update (n_envs * n_steps env steps), medians over repeats",
        "per_update_ms": medians,
        "fdmarl_over_ia2c_throughput": statistics.median(ratios),
        "fdmarl_over_ia2c_throughput_without_influence_and_moc": statistics.median(free),
        "runs": runs,
    }
    print(f"{'phase':<12}" + "".join(f"{method:>10}" for method in medians))
    for key in (*PHASES, "total"):
        print(f"{key:<12}" + "".join(f"{medians[method][key]:>10.2f}" for method in medians))
    print(
        f"fdmarl / ia2c throughput {report['fdmarl_over_ia2c_throughput']:.3f}; without influence and MOC update "
        f"{report['fdmarl_over_ia2c_throughput_without_influence_and_moc']:.3f}"
    )
    write_report(report, args.out, start)


if __name__ == "__main__":
    main()
