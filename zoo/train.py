"""
Train or tune an FD-MARL team from ``hyperparams/<algo>.yml``.

Examples
--------
Train, evaluating every 10k steps and checkpointing every 50k::

    python -m zoo.train --algo fdmarl --env grid_meet-8x8 -n 200000 -f logs --seed 0 --eval-freq 10000 --save-freq 50000

Continue a killed run from its last checkpoint (settings are read from the run's ``args.yml`` / ``config.yml``)::

    python -m zoo.train --resume logs/fdmarl/grid_meet-8x8_1

Tune with Optuna; running the same command again (on this or another machine sharing the storage) adds trials::

    python -m zoo.train --algo fdmarl --env grid_meet-8x8 -n 50000 --optimize --n-trials 50 --storage logs/study.log
"""

import shlex
import sys

import torch as th

from zoo.algos import ALGO_CATALOGUE, ALGOS
from zoo.exp_manager import ExperimentManager
from zoo.run_folder import MAX_RUN_SEED
from zoo.storage import DEFAULT_HEARTBEAT_S
from zoo.utils import ArgumentParser, StoreDict, ZooError, device_error


def parse_args(argv: list[str] | None = None):
    """Command-line arguments of ``python -m zoo.train``."""
    parser = ArgumentParser(prog="python -m zoo.train", description=__doc__.splitlines()[1])
    parser.add_argument(
        "--algo", choices=ALGOS, help="; ".join(f"{name}: {algo.title}" for name, algo in ALGO_CATALOGUE.items())
    )
    parser.add_argument("--env", help="environment id of sb3_fdmarl.envs.registry (--list names them)")
    parser.add_argument("--list", action="store_true", help="print the algos and the env ids, then exit")
    parser.add_argument("-n", "--n-timesteps", type=int, default=-1, help="env steps (summed over env copies); overrides YAML")
    parser.add_argument("-f", "--log-folder", default="logs", help="log folder")
    parser.add_argument("--seed", type=int, default=-1, help="random seed (-1: draw one, recorded in args.yml)")
    parser.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict, default={}, help="override YAML: k:v ...")
    parser.add_argument("--env-kwargs", nargs="+", action=StoreDict, default={}, help="env keyword arguments: key:value ...")
    parser.add_argument("-conf", "--conf-file", default=None, help="YAML file to use instead of hyperparams/<algo>.yml")
    parser.add_argument("--eval-freq", type=int, default=10_000, help="evaluate the team every N env steps (<= 0: never)")
    parser.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation")
    parser.add_argument("--n-eval-envs", type=int, default=1, help="env copies that play the evaluation episodes side by side")
    parser.add_argument("--save-freq", type=int, default=-1, help="checkpoint the team every N env steps (<= 0: never)")
    parser.add_argument("--log-interval", type=int, default=10, help="write the agents' logs every N rollouts")
    parser.add_argument("-tb", "--tensorboard-log", default=None, help="TensorBoard log folder")
    parser.add_argument("-P", "--progress", action="store_true", help="show a progress bar (tqdm + rich)")
    parser.add_argument("--device", default="cpu", help="torch device of every agent")
    parser.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="train every agent in a Ray actor of its own on this cluster (engine: ray; auto, HOST:PORT or local)",
    )
    parser.add_argument("--num-threads", type=int, default=1, help="torch threads of this process (<= 0: torch's default)")
    parser.add_argument("--verbose", type=int, default=1, help="0 quiet, 1 summaries, 2 also every logged value")
    parser.add_argument("--resume", metavar="RUN_FOLDER", help="continue logs/<algo>/<env>_<N> from its last checkpoint")
    parser.add_argument("-optimize", "--optimize-hyperparameters", "--optimize", dest="optimize", action="store_true")
    parser.add_argument("--n-trials", type=int, default=50, help="trials to run now (a continued study grows by this many)")
    parser.add_argument("--n-jobs", type=int, default=1, help="trials run in parallel threads")
    parser.add_argument("--sampler", choices=["tpe", "random"], default="tpe")
    parser.add_argument("--pruner", choices=["median", "halving", "none"], default="median")
    parser.add_argument("--n-startup-trials", type=int, default=5, help="random trials before TPE / before pruning")
    parser.add_argument("--n-evaluations", type=int, default=4, help="evaluations (pruning points) per trial")
    parser.add_argument("--storage", default=None, help="RDB URL (sqlite:///..., postgresql://...) or journal file (*.log)")
    parser.add_argument("--study-name", default=None, help="study name (default: <algo>_<env>)")
    parser.add_argument(
        "--heartbeat-interval",
        type=int,
        default=DEFAULT_HEARTBEAT_S,
        help="seconds between trial heartbeats in an RDB storage; a dead worker's trial is failed and retried (0: off)",
    )
    args = parser.parse_args(argv)
    if args.list:
        return args
    if args.resume is None and (args.algo is None or args.env is None):
        parser.error("--algo and --env are required (unless --resume)")
    if args.resume is not None and args.optimize:
        parser.error("--resume continues a training run; it cannot be combined with --optimize")
    for name in ("eval_episodes", "n_eval_envs", "n_trials", "n_jobs", "n_evaluations"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1")
    if not -1 <= args.seed <= MAX_RUN_SEED:
        parser.error(f"--seed must be -1 (draw one) or an integer in [0, {MAX_RUN_SEED}], got {args.seed}")
    if (message := device_error(args.device)) is not None:
        parser.error(message)
    if args.heartbeat_interval < 0:
        parser.error(f"--heartbeat-interval must be >= 0 (0: off), got {args.heartbeat_interval}")
    return args


def print_catalogue() -> None:
    """The algos (each with its own ``hyperparams/<algo>.yml``) and the registered env ids."""
    from sb3_fdmarl.envs import registered_ids

    print("algos:")
    for name, algo in ALGO_CATALOGUE.items():
        print(f"  {name:<27} {algo.title}")
    print("env ids:")
    for env_id in registered_ids():
        print(f"  {env_id}")


def main(argv: list[str] | None = None) -> int:
    """Run ``python -m zoo.train``; user errors are printed on one line and give exit code 2."""
    args = parse_args(argv)
    if args.list:
        print_catalogue()
        return 0
    if args.num_threads > 0:
        th.set_num_threads(args.num_threads)
    command = shlex.join(["python", "-m", "zoo.train", *(sys.argv[1:] if argv is None else argv)])
    try:
        if args.resume is not None:
            manager = ExperimentManager.from_run_folder(args.resume, command, ray_address=args.ray_address)
            team = manager.setup_resume()
        else:
            manager = ExperimentManager(args, command)
            if args.optimize:
                manager.hyperparameters_optimization()
                return 0
            team = manager.setup_experiment()
        manager.learn(team)
        manager.save_trained_team(team)
    except ZooError as error:
        print(f"python -m zoo.train: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
