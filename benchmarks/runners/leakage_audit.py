"""
What trained teams' messages give away (issue 51): the leakage audit of :mod:`sb3_fdmarl.leakage` on saved teams.

    python -m benchmarks.runners.leakage_audit --task traffic_junction_v1-easy --teams TEAM_DIR [TEAM_DIR ...]
        [--episodes 100] [--out benchmarks/results/leakage_audit.json]

Teams are folders written by ``FDMARL.save`` (``benchmarks.runners.communication --save-dir DIR``, with
``-params message_noise_multiplier:Z message_clip:C`` for differentially private messages). Each team plays
``--episodes`` episodes of the task's evaluation env (those of ``communication.py``'s evaluation of its seed) with
sampled messages (what receivers hear in training). Per sender, an MLP attacker that sees only the sender's messages
is trained on 70 % of the episodes to recover the sender's observation (every entry) and its task features (Traffic
Junction: the route, a binary attribute on easy, and the cell; grid_meet: the cell) and scored on the other 30 %:
held-out R² or accuracy, live, on shuffled messages (chance) and on the observation itself (the ceiling). The record
also holds each agent's ``message_privacy`` entry of the team's manifest (noise, clip, epsilon per episode and
lifetime) when it has one. The summary averages every score over the senders.
"""

from __future__ import annotations

import argparse
import datetime
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from benchmarks.common import RESULTS_DIR
from benchmarks.common.communication_setup import TASKS, env_fns, eval_seed
from benchmarks.common.provenance import git_commit, machine_info
from sb3_fdmarl import FDMARL
from sb3_fdmarl.leakage import audit_team

DEFAULT_OUTPUT = RESULTS_DIR / "leakage_audit.json"
SOURCES = ("live", "chance", "ceiling")


def summarise(audit: dict[str, dict[str, dict[str, Any]]]) -> dict[str, dict[str, float]]:
    """``{target: {source: mean score over the senders}}`` of one team's audit."""
    targets = {name for sender in audit.values() for name in sender}
    return {
        name: {
            source: float(np.nanmean([sender[name][source]["score"] for sender in audit.values() if source in sender[name]]))
            for source in SOURCES
            if any(source in sender[name] for sender in audit.values())
        }
        for name in sorted(targets)
    }


def audit_saved_team(path: str, task_name: str, n_episodes: int) -> dict[str, Any]:
    """The audit of the team saved in ``path`` on ``task_name``'s evaluation episodes."""
    _, evaluation = env_fns(TASKS[task_name])
    team = FDMARL.load(path, evaluation, n_envs=1)
    manifest = json.loads((Path(path) / "manifest.json").read_text())
    start = time.perf_counter()
    audit = audit_team(team, evaluation, n_episodes=n_episodes, seed=eval_seed(int(manifest["seed"])))
    return {
        "team": path,
        "seed": manifest["seed"],
        "num_timesteps": team.num_timesteps,
        "message_privacy": manifest.get("message_privacy", {}),
        "senders": audit,
        "summary": summarise(audit),
        "wall_s": round(time.perf_counter() - start, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", required=True, choices=sorted(TASKS))
    parser.add_argument("--teams", nargs="+", required=True, help="team folders written by FDMARL.save")
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes per team (70 %% fit, 30 %% score)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    if args.episodes < 4:
        raise SystemExit(f"--episodes must be >= 4 (the attacker is scored on held-out episodes), got {args.episodes}")
    th.set_num_threads(1)
    start = time.time()
    report: dict[str, Any] = {
        "benchmark": "leakage_audit",
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "commit": git_commit(),
        "machine": machine_info(),
        "task": args.task,
        "episodes": args.episodes,
        "teams": [],
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for path in args.teams:
        report["teams"].append(audit_saved_team(path, args.task, args.episodes))
        print(f"\n{path}: {report['teams'][-1]['num_timesteps']:,} env steps")
        for name, scores in report["teams"][-1]["summary"].items():
            print(f"  {name:>12}: " + "  ".join(f"{source} {value:6.3f}" for source, value in scores.items()))
        report["wall_s"] = round(time.time() - start, 1)
        args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
