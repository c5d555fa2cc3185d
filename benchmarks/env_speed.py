"""Random-action speed of the registered environments: env steps per second of one env copy in one process.

Usage::

    python benchmarks/env_speed.py [--steps N] [--repeats R] [--output PATH]

Actions are sampled before the clock starts, so the numbers measure ``env.step`` (plus the resets of the
episodes that end inside the run). An env whose module or package cannot be imported is skipped.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from sb3_fdmarl.envs import make

ENV_IDS = (
    "traffic_junction-easy",
    "traffic_junction-medium",
    "traffic_junction-hard",
    "cleanup",
    "grid_meet-8x8",
    "simple_speaker_listener_v4",
    "simple_reference_v3",
)
DEFAULT_OUTPUT = Path(__file__).parent / "results" / "env_speed.json"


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


def machine_info() -> dict[str, Any]:
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="env steps per repeat")
    parser.add_argument("--repeats", type=int, default=3, help="repeats per env (the median is reported)")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="JSON file to write")
    args = parser.parse_args()

    results, skipped = [], {}
    print(f"{'env id':<28} {'agents':>6} {'steps/s':>10} {'agent-steps/s':>14}")
    for env_id in ENV_IDS:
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

    report = {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": machine_info(),
        "steps": args.steps,
        "repeats": args.repeats,
        "results": results,
        "skipped": skipped,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
