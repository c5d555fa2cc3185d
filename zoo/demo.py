"""
``make demo``: train the shipped method (``fdmarl_grounded``, the grounded channel), the paper's method (``fdmarl``) and
independent A2C learners (``ia2c``) on grid_meet_v1 8x8 with ``slack=1`` (episodes end one step after the shortest
meeting time, so meeting by a fixed convention often fails: go-to-centre succeeds in 51 % of them, the memoryless
informed reference in 87.5 %) with ``zoo.train``, then evaluate the three final teams on the same 200 fresh layouts and
print their success rates with the channel value (live - zeroed messages) and the content value (live - each message
replaced by one its sender sent in another episode).

    python -m zoo.demo [--n-timesteps 250000] [--slack 1] [--log-folder logs] [--seed 0]
"""

import argparse
import glob
import os
import sys

import torch as th

from sb3_fdmarl import FDMARL
from sb3_fdmarl.evaluation import channel_values
from zoo import train
from zoo.enjoy import evaluation_env, run_config
from zoo.utils import ArgumentParser

ENV_ID = "grid_meet_v1-8x8"
DEMO_SLACK = 1
"""Where the channel shows at the demo's budget: 250k env steps, seeds 0 / 1 / 2, the grounded channel 89.0 / 87.5 /
90.5 % against independent A2C's 57.5 / 53.0 / 56.5 % (benchmarks/results/demo_slack1_250k_grounded_actiontarget.json)."""
ALGOS = {
    "fdmarl_grounded": "fdmarl_grounded (shipped)",
    "fdmarl": "fdmarl (the paper's method)",
    "ia2c": "ia2c (no channel)",
}


def latest_run_folder(log_folder: str, algo: str) -> str:
    runs = glob.glob(os.path.join(log_folder, algo, f"{ENV_ID}_*"))
    return max(runs, key=lambda path: int(path.rsplit("_", 1)[1]))


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(
        prog="python -m zoo.demo", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("-n", "--n-timesteps", type=int, default=250_000, help="env steps per team")
    parser.add_argument("-f", "--log-folder", default="logs")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=200)
    parser.add_argument("--slack", type=int, default=DEMO_SLACK, help="steps allowed beyond the shortest meeting time")
    args = parser.parse_args(argv)
    if args.seed < 0:
        parser.error(f"--seed must be an integer >= 0, got {args.seed}")
    if args.slack < 0:
        parser.error(f"--slack must be >= 0, got {args.slack}")
    th.set_num_threads(1)
    results = {}
    for algo, title in ALGOS.items():
        print(f"\n=== training {title} on {ENV_ID} (slack {args.slack}) for {args.n_timesteps} env steps", flush=True)
        train_args = ["--algo", algo, "--env", ENV_ID, "-n", str(args.n_timesteps), "-f", args.log_folder]
        train_args += ["--seed", str(args.seed), "--eval-freq", str(args.n_timesteps // 4), "-P", "--verbose", "0"]
        train_args += ["--env-kwargs", f"slack:{args.slack}"]
        exit_code = train.main(train_args)
        if exit_code != 0:
            return exit_code
        run_folder = latest_run_folder(args.log_folder, algo)
        env_fn, _, _ = evaluation_env(ENV_ID, run_config(run_folder, algo, ENV_ID), {})
        team = FDMARL.load(os.path.join(run_folder, "team"), env_fn)
        results[algo] = (run_folder, channel_values(team, env_fn, n_episodes=args.eval_episodes, seed=1_000_000))

    print(f"\n{ENV_ID}, slack {args.slack}, {args.eval_episodes} evaluation episodes, deterministic policies (success %)")
    print(f"{'team':<40} {'success':>8} {'channel value':>14} {'content value':>14}  logs")
    for algo, (run_folder, values) in results.items():
        print(
            f"{ALGOS[algo]:<40} {100 * values['live']:>8.1f} {100 * values['channel_value']:>14.1f} "
            f"{100 * values['content_value']:>14.1f}  {run_folder}"
        )
    print("\nLonger runs, more seeds and scripted references: python -m benchmarks.runners.communication")
    return 0


if __name__ == "__main__":
    sys.exit(main())
