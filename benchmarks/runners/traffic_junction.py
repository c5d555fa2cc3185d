"""Traffic Junction learning benchmark: FD-MARL (messages + influence reward) against independent A2C.

Usage::

    python -m benchmarks.runners.traffic_junction [--seeds 0 1 2] [--timesteps N] [--difficulty easy|medium]
        [--eval-episodes E] [--out benchmarks/results/traffic_junction.json]

Protocol (the paper's metrics, as the docs' results pages state them):

- methods: ``fdmarl`` (``comm_dim=8``, ``influence_coef=0.1``), optionally ``fdmarl_noinf`` (``influence_coef=0``),
  and ``ia2c`` (``comm_dim=0``: independent A2C
  learners, no channel), with the same A2C settings (``AGENT_KWARGS``, ``POLICY_KWARGS``);
- training on the level's arrival curriculum (start -> end rate), driven by
  :class:`~sb3_fdmarl.curriculum.ArrivalCurriculumCallback` over ``CURRICULUM_FRACTION`` of training (IC3Net
  raises the rate from epoch 250 to 1250 of 2000);
- evaluation on separate episodes (seeds ``EVAL_SEED_OFFSET + 1000 * seed + i``) at the final rate,
  ``p_arrive=(end, end)``, both with the policies' modes (deterministic) and with sampled actions and messages;
- three scripted references on the very same evaluation episodes: always-gas, uniform random actions and
  ``informed`` (privileged: what a perfect channel allows; ``benchmarks.references.traffic_junction_references``);
- env steps are ``env.step`` calls summed over the training env copies (``team.num_timesteps``); training
  speed is env steps per second of ``learn`` wall time and per second of this process's CPU time (the latter
  is what to compare on a shared machine), in one process with one torch thread.

Every number is mean +- std over seeds. The JSON holds the date, git commit, machine, settings and per-seed
numbers, and is rewritten after every run so an interrupted benchmark keeps what it finished.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from pettingzoo import ParallelEnv

from benchmarks.common import RESULTS_DIR
from benchmarks.common.communication_setup import CURRICULUM_FRACTION
from benchmarks.common.provenance import git_commit, machine_info
from benchmarks.references.traffic_junction_references import REFERENCES, ScriptedPolicy
from sb3_fdmarl import FDMARL, evaluate_team
from sb3_fdmarl.curriculum import ArrivalCurriculumCallback
from sb3_fdmarl.envs import make
from sb3_fdmarl.envs.traffic_junction_v0 import LAYOUTS

METHODS: dict[str, dict[str, Any]] = {
    "fdmarl": dict(comm_dim=8, influence_coef=0.1),
    "fdmarl_noinf": dict(comm_dim=8, influence_coef=0.0),
    "ia2c": dict(comm_dim=0, influence_coef=0.0),
}
N_ENVS = 16
AGENT_KWARGS: dict[str, Any] = dict(n_steps=10, learning_rate=7e-4, ent_coef=0.01, gamma=0.99, gae_lambda=1.0, vf_coef=0.5)
POLICY_KWARGS: dict[str, Any] = dict(net_arch=[64, 64])
EVAL_SEED_OFFSET = 100_000
DEFAULT_OUTPUT = RESULTS_DIR / "traffic_junction.json"


def env_fns(difficulty: str) -> tuple[Callable[[], ParallelEnv], Callable[[], ParallelEnv]]:
    """Training env (the level's curriculum, driven by the callback) and evaluation env (final rate)."""
    env_id = f"traffic_junction-{difficulty}"
    end = LAYOUTS[difficulty].p_arrive[1]
    return functools.partial(make, env_id), functools.partial(make, env_id, p_arrive=(end, end))


def eval_seed(seed: int) -> int:
    return EVAL_SEED_OFFSET + 1000 * seed


def train_and_evaluate(method: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """Train one team on the curriculum and evaluate it at the final arrival rate."""
    train_env, eval_env = env_fns(args.difficulty)
    team = FDMARL(
        "MlpCommPolicy",
        train_env,
        n_envs=N_ENVS,
        seed=seed,
        policy_kwargs=POLICY_KWARGS,
        agent_kwargs=AGENT_KWARGS,
        **METHODS[method],
    )
    start, start_cpu = time.perf_counter(), time.process_time()
    team.learn(args.timesteps, callback=ArrivalCurriculumCallback(curriculum_fraction=CURRICULUM_FRACTION))
    train_wall, train_cpu = time.perf_counter() - start, time.process_time() - start_cpu
    final_rate = team.envs[0].unwrapped.arrival_rate
    start = time.perf_counter()
    greedy = evaluate_team(team, eval_env, n_episodes=args.eval_episodes, deterministic=True, seed=eval_seed(seed))
    sampled = evaluate_team(team, eval_env, n_episodes=args.eval_episodes, deterministic=False, seed=eval_seed(seed))
    return {
        "seed": seed,
        "success": greedy["metrics"]["success"]["mean"],
        "success_sampled": sampled["metrics"]["success"]["mean"],
        "eval_return": greedy["episode_return"]["mean"],
        "eval_return_sampled": sampled["episode_return"]["mean"],
        "env_steps": team.num_timesteps,
        "train_wall_s": train_wall,
        "env_steps_per_s": team.num_timesteps / train_wall,
        "agent_steps_per_s": team.num_timesteps * len(team.possible_agents) / train_wall,
        "train_cpu_s": train_cpu,
        "env_steps_per_cpu_s": team.num_timesteps / train_cpu,
        "final_training_arrival_rate": final_rate,
        "eval_wall_s": time.perf_counter() - start,
    }


def evaluate_scripted(policy: ScriptedPolicy, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """Success and team return of a scripted policy on the evaluation episodes of ``seed``."""
    env = env_fns(args.difficulty)[1]()
    rng = np.random.default_rng(eval_seed(seed))
    successes, returns = [], []
    for episode in range(args.eval_episodes):
        env.reset(seed=eval_seed(seed) + episode)
        team_return, infos = 0.0, {}
        while env.agents:
            _, rewards, _, _, infos = env.step(policy(env, rng))
            team_return += sum(rewards.values())
        successes.append(next(iter(infos.values()))["success"])
        returns.append(team_return)
    return {"seed": seed, "success": float(np.mean(successes)), "eval_return": float(np.mean(returns))}


def summarize(runs: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    keys = [key for key, value in runs[0].items() if key != "seed" and isinstance(value, (int, float))]
    return {
        key: {"mean": float(np.mean([r[key] for r in runs])), "std": float(np.std([r[key] for r in runs]))} for key in keys
    }


def settings(args: argparse.Namespace) -> dict[str, Any]:
    start, end = LAYOUTS[args.difficulty].p_arrive
    return {
        "env_id": f"traffic_junction-{args.difficulty}",
        "seeds": args.seeds,
        "timesteps": args.timesteps,
        "eval_episodes": args.eval_episodes,
        "eval_p_arrive": [end, end],
        "train_p_arrive": [start, end],
        "curriculum_fraction": list(CURRICULUM_FRACTION),
        "methods": {name: METHODS[name] for name in args.methods},
        "policy": "MlpCommPolicy",
        "n_envs": N_ENVS,
        "agent_kwargs": AGENT_KWARGS,
        "policy_kwargs": POLICY_KWARGS,
        "eval_seeds": f"{EVAL_SEED_OFFSET} + 1000 * seed + episode",
    }


def format_cell(summary: dict[str, dict[str, float]], key: str, fmt: str) -> str:
    if key not in summary:
        return "-"
    return f"{summary[key]['mean']:{fmt}} ± {summary[key]['std']:{fmt}}"


def print_table(summaries: dict[str, dict[str, dict[str, float]]], n_seeds: int) -> None:
    columns = [
        ("success", "success", ".3f"),
        ("success_sampled", "success (sampled)", ".3f"),
        ("eval_return", "eval return", ".1f"),
        ("env_steps", "env steps", ".0f"),
        ("train_wall_s", "train wall s", ".0f"),
        ("env_steps_per_s", "env steps/s", ".0f"),
        ("env_steps_per_cpu_s", "env steps/cpu-s", ".0f"),
    ]
    header = f"{'method':<12}" + "".join(f"{title:>22}" for _, title, _ in columns)
    print(f"\nmean ± std over {n_seeds} seeds")
    print(header)
    print("-" * len(header))
    for name, summary in summaries.items():
        print(f"{name:<12}" + "".join(f"{format_cell(summary, key, fmt):>22}" for key, _, fmt in columns))


def main() -> None:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds")
    parser.add_argument("--timesteps", type=int, default=300_000, help="training env steps per run (over all env copies)")
    parser.add_argument("--difficulty", choices=["easy", "medium"], default="easy", help="Traffic Junction level")
    parser.add_argument("--eval-episodes", type=int, default=100, help="evaluation episodes per run and mode")
    parser.add_argument("--methods", nargs="+", choices=sorted(METHODS), default=["fdmarl", "ia2c"], help="learners to train")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUTPUT, help="JSON file to write")
    args = parser.parse_args()
    th.set_num_threads(1)

    report: dict[str, Any] = {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "git_commit": git_commit(),
        "machine": machine_info(torch_threads=th.get_num_threads()),
        "settings": settings(args),
        "runs": {name: [] for name in [*args.methods, *REFERENCES]},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:
        for name, policy in REFERENCES.items():
            report["runs"][name].append(evaluate_scripted(policy, seed, args))
        for method in args.methods:
            run = train_and_evaluate(method, seed, args)
            report["runs"][method].append(run)
            print(
                f"seed {seed} {method}: success {run['success']:.3f} (sampled {run['success_sampled']:.3f}), "
                f"return {run['eval_return']:.1f}, {run['env_steps']} env steps in {run['train_wall_s']:.0f} s",
                flush=True,
            )
            report["summary"] = {name: summarize(runs) for name, runs in report["runs"].items() if runs}
            args.out.write_text(json.dumps(report, indent=2) + "\n")
    print_table(report["summary"], len(args.seeds))
    print(
        f"\nevaluated at p_arrive={settings(args)['eval_p_arrive']}, {args.eval_episodes} episodes per seed; wrote {args.out}"
    )


if __name__ == "__main__":
    main()
