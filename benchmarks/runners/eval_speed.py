"""
Evaluation speed: ``channel_values`` (live, zeroed and shuffled messages) on one env copy against several side by side.

    python -m benchmarks.runners.eval_speed               # TJ easy, grid_meet 8x8, SMAX 3s5z_vs_3s6z; 1 vs 16 copies
    python -m benchmarks.runners.eval_speed --cases tj_easy --n-envs 1 4 16 --episodes 64 --repeats 5

Each case builds an FD-MARL team (``MlpCommPolicy``, 64-64 networks, comm 8, seed 0) and trains it
for ``--train-steps`` env steps so that its policies are not uniform, then times ``channel_values(team, env_fn,
n_episodes=E, n_envs=N)`` for every ``N`` of ``--n-envs``, in alternating order over ``--repeats`` repeats, one torch
thread. Reported per case and ``N``: the median wall time, env steps per second (episode lengths summed over the three
modes) and the speed-up over one copy; and whether the deterministic episodes of every ``N`` (live, zeroed and
shuffled) equal one copy's (returns, lengths, metrics). Written to ``--out`` (default ``benchmarks/results/eval_speed.json``).
"""

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch as th

from benchmarks.common import RESULTS_DIR, provenance
from sb3_fdmarl import FDMARL, channel_values
from sb3_fdmarl.envs import grid_meet_v0, make, traffic_junction_v0

DEFAULT_OUTPUT = RESULTS_DIR / "eval_speed.json"


def _smax_env() -> Any:
    return make("smax-3s5z_vs_3s6z")


CASES: dict[str, Callable[[], Any]] = {
    "tj_easy": lambda: traffic_junction_v0.parallel_env(difficulty="easy"),
    "grid_meet_8x8": lambda: grid_meet_v0.parallel_env(size=8),
    "smax_3s5z_vs_3s6z": _smax_env,
}


def episode_table(result: dict[str, Any]) -> list[tuple]:
    """The episodes of the three modes, comparable across ``n_envs``."""
    return [
        (episode["return"], episode["length"], sorted(episode["metrics"].items()))
        for mode in ("live", "zero", "shuffle")
        for episode in result["evaluations"][mode]["episodes"]
    ]


def env_steps(result: dict[str, Any]) -> int:
    return sum(episode["length"] for evaluation in result["evaluations"].values() for episode in evaluation["episodes"])


def measure_case(name: str, args: argparse.Namespace) -> dict[str, Any]:
    env_fn = CASES[name]
    team = FDMARL("MlpCommPolicy", env_fn, n_envs=8, comm_dim=8, seed=0, policy_kwargs=dict(net_arch=[64, 64]))
    team.learn(args.train_steps)
    channel_values(team, env_fn, n_episodes=2, seed=0, metric="episode_return", n_envs=2)  # warm-up (SMAX compiles)
    times: dict[int, list[float]] = {n_envs: [] for n_envs in args.n_envs}
    tables: dict[int, list[tuple]] = {}
    steps: dict[int, int] = {}
    for repeat in range(args.repeats):
        for n_envs in args.n_envs if repeat % 2 == 0 else list(reversed(args.n_envs)):
            start = time.perf_counter()
            result = channel_values(team, env_fn, n_episodes=args.episodes, seed=0, metric="episode_return", n_envs=n_envs)
            times[n_envs].append(time.perf_counter() - start)
            tables[n_envs], steps[n_envs] = episode_table(result), env_steps(result)
    one = min(args.n_envs)
    rows = {}
    for n_envs in args.n_envs:
        median = statistics.median(times[n_envs])
        rows[str(n_envs)] = {
            "median_s": round(median, 3),
            "repeats_s": [round(value, 3) for value in times[n_envs]],
            "env_steps": steps[n_envs],
            "env_steps_per_s": round(steps[n_envs] / median, 1),
            "speedup_over_fewest": round(statistics.median(times[one]) / median, 2),
            "deterministic_episodes_equal_fewest": tables[n_envs] == tables[one],
        }
        print(
            f"{name}, {n_envs} copies: {median:.2f} s ({rows[str(n_envs)]['env_steps_per_s']:.0f} env steps/s), "
            f"x{rows[str(n_envs)]['speedup_over_fewest']:.2f} over {one}, "
            f"same deterministic episodes: {rows[str(n_envs)]['deterministic_episodes_equal_fewest']}"
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    parser.add_argument("--n-envs", nargs="+", type=int, default=[1, 16])
    parser.add_argument("--episodes", type=int, default=48, help="episodes per mode")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--train-steps", type=int, default=4096)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    if min(args.n_envs) < 1 or args.episodes < 2 or args.repeats < 1:
        parser.error("--n-envs must be >= 1, --episodes >= 2 and --repeats >= 1")
    th.set_num_threads(1)
    start = time.perf_counter()
    report = {**provenance.report_header("eval_speed", args, torch_threads=1), "cases": {}}
    for name in args.cases:
        report["cases"][name] = measure_case(name, args)
        provenance.write_report(report, args.out, start)


if __name__ == "__main__":
    main()
