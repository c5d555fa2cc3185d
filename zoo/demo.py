"""
``make demo``: train an FD-MARL team and independent A2C learners on grid_meet 8x8 with ``zoo.train``,
then evaluate both final teams on the same 200 fresh layouts and print their success rates.

    python -m zoo.demo [--n-timesteps 150000] [--log-folder logs] [--seed 0]
"""

import argparse
import glob
import os
import sys

import torch as th

from sb3_fdmarl import FDMARL, evaluate_team
from sb3_fdmarl.envs.registry import make
from zoo import train

ENV_ID = "grid_meet-8x8"
ENV_KWARGS = {"distance_reward": False}
ALGOS = {"fdmarl": "FD-MARL (comm 8, influence reward)", "ia2c": "independent A2C (no channel)"}


def latest_run_folder(log_folder: str, algo: str) -> str:
    runs = glob.glob(os.path.join(log_folder, algo, f"{ENV_ID}_*"))
    return max(runs, key=lambda path: int(path.rsplit("_", 1)[1]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-n", "--n-timesteps", type=int, default=150_000, help="env steps per team")
    parser.add_argument("-f", "--log-folder", default="logs")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=200)
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    env_kwargs = [f"{key}:{value}" for key, value in ENV_KWARGS.items()]
    results = {}
    for algo, title in ALGOS.items():
        print(f"\n=== training {title} on {ENV_ID} for {args.n_timesteps} env steps", flush=True)
        train_args = ["--algo", algo, "--env", ENV_ID, "-n", str(args.n_timesteps), "-f", args.log_folder]
        train_args += ["--seed", str(args.seed), "--eval-freq", str(args.n_timesteps // 4), "-P", "--verbose", "0"]
        exit_code = train.main([*train_args, "--env-kwargs", *env_kwargs])
        if exit_code != 0:
            return exit_code
        run_folder = latest_run_folder(args.log_folder, algo)
        env_fn = lambda: make(ENV_ID, **ENV_KWARGS)  # noqa: E731
        team = FDMARL.load(os.path.join(run_folder, "team"), env_fn)
        evaluation = evaluate_team(team, env_fn, n_episodes=args.eval_episodes, seed=1_000_000)
        results[algo] = (run_folder, evaluation)

    print(f"\n{ENV_ID} (no distance reward), {args.eval_episodes} evaluation episodes, deterministic policies")
    print(f"{'team':<40} {'success %':>9} {'traj. diff':>10} {'team return':>12}  logs")
    for algo, (run_folder, evaluation) in results.items():
        metrics = evaluation["metrics"]
        success = 100 * metrics["success"]["mean"]
        difference = metrics.get("trajectory_difference", {}).get("mean", float("nan"))
        team_return = evaluation["episode_return"]["mean"]
        print(f"{ALGOS[algo]:<40} {success:>9.1f} {difference:>10.2f} {team_return:>12.1f}  {run_folder}")
    print("\nLonger runs and more seeds: python benchmarks/grid_meet.py")
    return 0


if __name__ == "__main__":
    sys.exit(main())
