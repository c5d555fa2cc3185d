"""
The README's Python API example against the zoo on the same entry: training speed, side by side.

    python -m benchmarks.runners.api_speed [--timesteps 40000] [--repeats 3]

Each repeat runs, in fresh processes one after the other (alternating which goes first), the README example's team
(``grid_meet_v1-8x8``, the grounded channel, ``FDMARL``'s defaults: no thread setting of the caller's) and
``python -m zoo.train --algo fdmarl_grounded --env grid_meet_v1-8x8`` (its ``--num-threads 1``), each for
``--timesteps`` env steps after a warm-up, and records env steps per wall-clock second of ``learn``. The ratio
reported is the median over repeats of zoo / API (issue 48: within 1.25x).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import REPOSITORY, RESULTS_DIR, provenance

OUT = RESULTS_DIR / "api_speed.json"
API = """
import json, sys, time
from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs import make

env_fn = lambda: make("grid_meet_v1-8x8")
team = FDMARL(
    "MlpCommPolicy", env_fn, n_envs=16, comm_dim=16, influence_coef=0.0, seed=0,
    policy_kwargs=dict(net_arch=[64, 64], learn_comm_std=False, comm_log_std_init=-3.0, message_sees_inbox=False),
    agent_kwargs=dict(n_steps=8, comm_coef=0.0, message_autoencoder_coef=1.0),
)
team.learn(2048)
start = time.perf_counter()
team.learn(int(sys.argv[1]), reset_num_timesteps=False)
print(json.dumps({"env_steps_per_s": int(sys.argv[1]) / (time.perf_counter() - start)}))
"""


def api_rate(timesteps: int) -> float:
    done = subprocess.run(
        [sys.executable, "-c", API, str(timesteps)], cwd=REPOSITORY, capture_output=True, text=True, check=True
    )
    return json.loads(done.stdout.strip().splitlines()[-1])["env_steps_per_s"]


def zoo_rate(timesteps: int) -> float:
    """Wall time of a zoo run minus that of a 2,048-step run of the same command (start-up and warm-up cancel)."""
    elapsed = []
    for n in (2048, 2048 + timesteps):
        with tempfile.TemporaryDirectory() as logs:
            command = [sys.executable, "-m", "zoo.train", "--algo", "fdmarl_grounded", "--env", "grid_meet_v1-8x8"]
            command += ["-n", str(n), "-f", logs, "--seed", "0", "--eval-freq", "0", "--verbose", "0"]
            start = time.perf_counter()
            subprocess.run(command, cwd=REPOSITORY, capture_output=True, text=True, check=True)
            elapsed.append(time.perf_counter() - start)
    return timesteps / (elapsed[1] - elapsed[0])


def main() -> None:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.splitlines()[1])
    parser.add_argument("--timesteps", type=int, default=40_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    rates: dict[str, list[float]] = {"api": [], "zoo": []}
    for repeat in range(args.repeats):
        order = (("api", api_rate), ("zoo", zoo_rate))
        for name, measure in order if repeat % 2 == 0 else reversed(order):
            rates[name].append(measure(args.timesteps))
            print(f"repeat {repeat} {name}: {rates[name][-1]:,.0f} env steps/s", flush=True)
    ratios = [zoo / api for api, zoo in zip(rates["api"], rates["zoo"], strict=True)]
    report = provenance.report_header("api_speed", args)
    report.update(rates=rates, zoo_over_api_median=statistics.median(ratios))
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"zoo / API, median over {args.repeats} repeats: {statistics.median(ratios):.3f}; wrote {args.out}")


if __name__ == "__main__":
    main()
