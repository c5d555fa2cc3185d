"""Training throughput of two checkouts side by side: Traffic Junction and grid_meet_v1 cases, interleaved processes.

Usage::

    python -m benchmarks.runners.throughput_commits --base 6b8ef47 [--head WORKTREE] [--difficulties easy hard]
        [--grid-meet-v1 8 16 32] [--methods fdmarl ia2c] [--repeats 5] [--timesteps 10240] [--out PATH]
    python -m benchmarks.runners.throughput_commits --base 591611f --difficulties --tj-v1-easy-entries \
        --methods fdmarl_grounded fdmarl ia2c       # the traffic_junction_v1-easy zoo entries' settings

What it measures: for every case (env x method, ``benchmarks.runners.throughput``'s settings: 16 env copies,
stacked engine, n_steps 8, 64-64 networks, comm 8 and influence 0.1 for ``fdmarl``; the envs are Traffic Junction v0
at each of ``--difficulties`` and grid_meet_v1 at each of ``--grid-meet-v1`` sizes, with ``distance_reward="potential"``
as the zoo entries; ``--difficulties`` with no value measures no Traffic Junction case), env steps per second of
process CPU time of ``learn(timesteps)`` after a warm-up ``learn`` (neither construction nor warm-up is timed), one
fresh process per measurement with one torch thread. ``--base`` is checked out in a temporary ``git worktree``;
``--head`` (default: this checkout, uncommitted edits included) is used as it is. The two alternate in every repeat
(base first on even repeats, head first on odd ones), so each ratio compares measurements taken minutes apart at
most; the reported ratio is the median of the per-repeat ratios head / base (CPU time, fair on a shared machine).

``--tj-v1-easy-entries`` adds the case ``v1-easy``: Traffic Junction v1 easy with the settings of its zoo entries
(``ENTRY_SETTINGS``: n_steps 10, learning rate 7e-4, 64-64 networks; ``fdmarl_grounded`` the grounded channel with 16
message dims, ``fdmarl`` the paper's method with 8, ``ia2c`` no channel), which both checkouts build from the same
keyword arguments whatever their zoo calls them.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from benchmarks.common import REPOSITORY, RESULTS_DIR
from benchmarks.common.throughput_setup import POLICY_KWARGS, TJ_AGENT_KWARGS
from benchmarks.common.throughput_setup import TJ_METHODS as METHODS

WARMUP_TIMESTEPS = 2048
GRID_MEET_V1 = "grid_meet_v1-"
TJ_V1_EASY = "v1-easy"
ENTRY_AGENT_KWARGS = dict(n_steps=10, learning_rate=7e-4)
ENTRY_SETTINGS: dict[str, dict[str, Any]] = {
    "fdmarl_grounded": dict(
        comm_dim=16,
        influence_coef=0.1,
        agent_kwargs=dict(ENTRY_AGENT_KWARGS, comm_coef=0.0, message_autoencoder_coef=1.0),
        policy_kwargs=dict(net_arch=[64, 64], learn_comm_std=False, comm_log_std_init=-3.0, message_sees_inbox=False),
    ),
    "fdmarl": dict(comm_dim=8, influence_coef=0.1, agent_kwargs=ENTRY_AGENT_KWARGS, policy_kwargs=dict(net_arch=[64, 64])),
    "ia2c": dict(comm_dim=0, influence_coef=0.0, agent_kwargs=ENTRY_AGENT_KWARGS, policy_kwargs=dict(net_arch=[64, 64])),
}


def measure(env_name: str, method: str, timesteps: int) -> dict[str, Any]:
    """
    One measurement in this process, with whatever ``sb3_fdmarl`` the import path holds.

    :param env_name: a Traffic Junction difficulty or ``grid_meet_v1-<size>x<size>``
    """
    import time

    import torch as th

    import sb3_fdmarl
    from sb3_fdmarl import FDMARL
    from sb3_fdmarl.envs import grid_meet_v1, traffic_junction_v0, traffic_junction_v1

    def env_fn() -> Any:
        if env_name == TJ_V1_EASY:
            return traffic_junction_v1.parallel_env(difficulty="easy")
        if env_name.startswith(GRID_MEET_V1):
            size = int(env_name[len(GRID_MEET_V1) :].split("x")[0])
            return grid_meet_v1.parallel_env(size=size, distance_reward="potential")
        return traffic_junction_v0.parallel_env(difficulty=env_name)

    th.set_num_threads(1)
    if env_name == TJ_V1_EASY:
        settings = dict(ENTRY_SETTINGS[method])
    else:
        settings = dict(policy_kwargs=dict(POLICY_KWARGS), agent_kwargs=dict(TJ_AGENT_KWARGS), **METHODS[method])
    team = FDMARL("MlpCommPolicy", env_fn, n_envs=16, seed=0, engine="stacked", **settings)
    team.learn(WARMUP_TIMESTEPS)
    start = time.process_time()
    team.learn(timesteps, reset_num_timesteps=False)
    return dict(env_steps_per_cpu_s=timesteps / (time.process_time() - start), sb3_fdmarl_path=sb3_fdmarl.__file__)


def run_measurement(checkout: Path, env_name: str, method: str, timesteps: int) -> dict[str, Any]:
    """
    One measurement in a fresh process that imports ``sb3_fdmarl`` from ``checkout``.

    :param checkout: the working tree whose library is measured
    :param env_name: a Traffic Junction difficulty, ``grid_meet_v1-<size>x<size>`` or ``v1-easy``
    :param method: a key of ``METHODS`` (of ``ENTRY_SETTINGS`` for ``v1-easy``)
    :param timesteps: env steps of the timed ``learn``
    """
    # The checkout comes first on the path (its sb3_fdmarl); a checkout from before 2026-12-24 has no benchmarks
    # package, so this module is found in this repository, after it (a newer checkout measures with its own copy).
    path = os.pathsep.join([str(checkout), str(REPOSITORY)])
    env = dict(os.environ, PYTHONPATH=path, OMP_NUM_THREADS="1")
    command = [sys.executable, "-m", __spec__.name, "--measure", env_name, method, str(timesteps)]
    done = subprocess.run(command, env=env, cwd=checkout, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"measurement at {checkout} failed:\n{done.stderr[-2000:]}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if not result["sb3_fdmarl_path"].startswith(str(checkout)):
        raise RuntimeError(f"measured {result['sb3_fdmarl_path']}, not the checkout {checkout}")
    return result


def git(*args: str, cwd: Path = REPOSITORY) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True, text=True).stdout.strip()


def main() -> None:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.splitlines()[0])
    parser.add_argument("--base", help="git revision to compare against (required)")
    parser.add_argument("--head", type=Path, default=REPOSITORY, help="checkout to measure (default: this one, as it is)")
    parser.add_argument("--difficulties", nargs="*", default=["easy"], choices=["easy", "medium", "hard"])
    parser.add_argument("--grid-meet-v1", nargs="*", type=int, default=[], choices=[8, 16, 32], help="grid sizes")
    parser.add_argument(
        "--tj-v1-easy-entries", action="store_true", help="also the traffic_junction_v1-easy entries' settings"
    )
    parser.add_argument("--methods", nargs="+", default=["fdmarl", "ia2c"], choices=sorted({*METHODS, *ENTRY_SETTINGS}))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--timesteps", type=int, default=10240)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--measure", nargs=3, metavar=("ENV", "METHOD", "TIMESTEPS"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        env_name, method, timesteps = args.measure
        print(json.dumps(measure(env_name, method, int(timesteps))))
        return
    if args.base is None:
        raise SystemExit("--base is required: the git revision to compare against")
    if args.repeats < 1 or args.timesteps < 1:
        raise SystemExit(f"--repeats and --timesteps must be >= 1, got {args.repeats} and {args.timesteps}")
    base_commit = git("rev-parse", "--verify", f"{args.base}^{{commit}}")
    head = args.head.resolve()
    head_commit, head_dirty = git("rev-parse", "HEAD", cwd=head), bool(git("status", "--porcelain", "sb3_fdmarl", cwd=head))
    env_names = [*args.difficulties, *(f"{GRID_MEET_V1}{size}x{size}" for size in args.grid_meet_v1)]
    env_names += [TJ_V1_EASY] if args.tj_v1_easy_entries else []
    if not env_names:
        raise SystemExit("nothing to measure: give --difficulties, --grid-meet-v1 or --tj-v1-easy-entries")
    cases = [
        (env_name, method)
        for env_name in env_names
        for method in args.methods
        if method in (ENTRY_SETTINGS if env_name == TJ_V1_EASY else METHODS)
    ]
    rates: dict[str, dict[str, list[float]]] = {f"{d}/{m}": dict(base=[], head=[]) for d, m in cases}
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        git("worktree", "add", "--detach", str(base), base_commit)
        try:
            for repeat in range(args.repeats):
                for env_name, method in cases:
                    order = [("base", base), ("head", head)]
                    for name, checkout in order if repeat % 2 == 0 else reversed(order):
                        rate = run_measurement(checkout, env_name, method, args.timesteps)["env_steps_per_cpu_s"]
                        rates[f"{env_name}/{method}"][name].append(rate)
                        print(f"repeat {repeat} {env_name}/{method} {name}: {rate:,.0f} env steps/CPU-s", flush=True)
        finally:
            git("worktree", "remove", "--force", str(base))
    summary = {
        case: dict(
            base_median=statistics.median(pair["base"]),
            head_median=statistics.median(pair["head"]),
            head_over_base=statistics.median([h / b for b, h in zip(pair["base"], pair["head"], strict=True)]),
            **pair,
        )
        for case, pair in rates.items()
    }
    report = dict(
        benchmark="throughput_commits",
        date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        base=base_commit,
        head=head_commit,
        head_has_uncommitted_sb3_fdmarl_edits=head_dirty,
        settings=dict(
            repeats=args.repeats,
            timesteps=args.timesteps,
            warmup_timesteps=WARMUP_TIMESTEPS,
            agent_kwargs=TJ_AGENT_KWARGS,
            policy_kwargs=POLICY_KWARGS,
            methods=METHODS,
            entry_settings=ENTRY_SETTINGS,
            n_envs=16,
            engine="stacked",
            grid_meet_v1_env_kwargs=dict(distance_reward="potential"),
        ),
        load_average_at_end=list(os.getloadavg()),
        cases=summary,
    )
    out = args.out or RESULTS_DIR / f"throughput_commits_{base_commit[:7]}_{head_commit[:7]}.json"
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"{'case':26s} {'base':>8s} {'head':>8s} {'head/base':>9s}")
    for case, row in summary.items():
        print(f"{case:26s} {row['base_median']:8,.0f} {row['head_median']:8,.0f} {row['head_over_base']:9.3f}")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
