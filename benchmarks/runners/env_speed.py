"""Random-action speed of the registered environments: env steps per second of one env copy in one process.

Usage::

    python -m benchmarks.runners.env_speed [--steps N] [--repeats R] [--output PATH]
    python -m benchmarks.runners.env_speed --n-envs 16 [--steps N] [--repeats R] [--output PATH]
    python -m benchmarks.runners.env_speed --n-envs 16 --env-ids grid_meet-8x8 grid_meet_v1-8x8 grid_meet_v2-8x8 \
        --output benchmarks/results/batched_grid_speed.json

Actions are sampled before the clock starts, so the numbers measure ``env.step`` (plus the resets of the
episodes that end inside the run). An env whose module or package cannot be imported is skipped.

With ``--n-envs N`` it times batched stepping of N copies instead (``sb3_fdmarl.envs.batched``, with
auto-reset): the reference loop over the copies (``ParallelEnvCopies``) against ``batched_env``, the env's
native batched class where it has one; steps/s count env steps summed over the copies.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import RESULTS_DIR, provenance
from sb3_fdmarl.envs import make
from sb3_fdmarl.envs.batched import batched_env
from sb3_fdmarl.envs.registry import SHIPPED_IDS

ENV_IDS = (
    "traffic_junction-easy",
    "traffic_junction-medium",
    "traffic_junction-hard",
    "cleanup",
    "grid_meet-8x8",
    "simple_speaker_listener_v4",
    "simple_reference_v3",
)
DEFAULT_OUTPUT = RESULTS_DIR / "env_speed.json"
DEFAULT_BATCHED_OUTPUT = RESULTS_DIR / "batched_env_speed.json"


def measure(env_id: str, steps: int, seed: int) -> tuple[float, int]:
    """Time ``steps`` random-action steps of ``env_id``; return (env steps per second, number of agents)."""
    env = make(env_id)
    env.reset(seed=seed)
    agents = env.possible_agents
    for i, agent in enumerate(agents):
        env.action_space(agent).seed(seed + i)
    actions = [{agent: env.action_space(agent).sample() for agent in agents} for _ in range(steps)]
    start = time.perf_counter()
    for step_actions in actions:
        if not env.agents:
            env.reset()
        env.step({agent: step_actions[agent] for agent in env.agents})
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed, len(agents)


def measure_batched(env_id: str, n_envs: int, steps: int, seed: int, native: bool) -> tuple[float, str]:
    """Time ``steps`` random-action batched steps of ``n_envs`` copies; return (env steps per second, class name)."""
    env = batched_env([make(env_id) for _ in range(n_envs)], native=native)
    env.reset(seed=seed)
    for i, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(seed + i)
    actions = [
        {agent: np.stack([env.action_space(agent).sample() for _ in range(n_envs)]) for agent in env.possible_agents}
        for _ in range(steps)
    ]
    start = time.perf_counter()
    for step_actions in actions:
        env.step(step_actions)
    elapsed = time.perf_counter() - start
    return steps * n_envs / elapsed, type(env).__name__


def main() -> None:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="env steps per repeat")
    parser.add_argument("--repeats", type=int, default=3, help="repeats per env (the median is reported)")
    parser.add_argument("--output", type=Path, default=None, help="JSON file to write")
    parser.add_argument("--n-envs", type=int, default=0, help="time batched stepping of this many copies instead")
    parser.add_argument(
        "--env-ids", nargs="+", choices=SHIPPED_IDS, default=list(ENV_IDS), metavar="ENV_ID", help="registered env ids"
    )
    args = parser.parse_args()
    start = time.perf_counter()
    if args.n_envs:
        results, skipped = batched_runs(args)
        output = args.output or DEFAULT_BATCHED_OUTPUT
    else:
        results, skipped = single_runs(args)
        output = args.output or DEFAULT_OUTPUT

    report = provenance.report_header("env_speed", args)
    report.update(steps=args.steps, repeats=args.repeats, **({"n_envs": args.n_envs} if args.n_envs else {}))
    report.update(results=results, skipped=skipped)
    provenance.write_report(report, output, start)


def single_runs(args: argparse.Namespace) -> tuple[list[dict[str, Any]], dict[str, str]]:
    results, skipped = [], {}
    print(f"{'env id':<28} {'agents':>6} {'steps/s':>10} {'agent-steps/s':>14}")
    for env_id in args.env_ids:
        try:
            runs = [measure(env_id, args.steps, seed) for seed in range(args.repeats)]
        except ImportError as error:
            skipped[env_id] = str(error)
            print(f"{env_id:<28} skipped: {error}")
            continue
        rates, n_agents = [rate for rate, _ in runs], runs[0][1]
        median = statistics.median(rates)
        results.append({"env_id": env_id, "agents": n_agents, "steps_per_s": rates, "median_steps_per_s": median})
        print(f"{env_id:<28} {n_agents:>6} {median:>10.0f} {median * n_agents:>14.0f}")
    return results, skipped


def batched_runs(args: argparse.Namespace) -> tuple[list[dict[str, Any]], dict[str, str]]:
    results, skipped = [], {}
    print(f"{'env id':<28} {'loop steps/s':>12} {'batched steps/s':>15} {'speed-up':>8}  batched class")
    for env_id in args.env_ids:
        try:
            loop, runs = [], []
            for seed in range(args.repeats):  # side by side, so a busy machine slows both alike
                loop.append(measure_batched(env_id, args.n_envs, args.steps, seed, native=False)[0])
                runs.append(measure_batched(env_id, args.n_envs, args.steps, seed, native=True))
        except ImportError as error:
            skipped[env_id] = str(error)
            print(f"{env_id:<28} skipped: {error}")
            continue
        native, name = [rate for rate, _ in runs], runs[0][1]
        loop_median, native_median = statistics.median(loop), statistics.median(native)
        results.append(
            {
                "env_id": env_id,
                "batched_class": name,
                "loop_steps_per_s": loop,
                "batched_steps_per_s": native,
                "median_loop_steps_per_s": loop_median,
                "median_batched_steps_per_s": native_median,
            }
        )
        print(f"{env_id:<28} {loop_median:>12.0f} {native_median:>15.0f} {native_median / loop_median:>7.1f}x  {name}")
    return results, skipped


if __name__ == "__main__":
    main()
