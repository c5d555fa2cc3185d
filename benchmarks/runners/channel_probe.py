"""
What a trained team's messages say, deterministic and sampled: the signalling probe on any task of ``communication.py``.

    python -m benchmarks.runners.channel_probe --task traffic_junction_v1-easy --teams TEAM_DIR [TEAM_DIR ...]
        [--episodes 60] [--out benchmarks/results/channel_probe.json]

Teams are folders written by ``FDMARL.save`` (``communication.py --save-dir DIR``). Each team plays ``--episodes``
episodes of the task's evaluation env (those of ``communication.py``'s evaluation of a team of its seed), once with
the modes of its message distributions (what the evaluation sends) and once sampled (what receivers hear in
training). Per sender: the held-out R² of a ridge regression from its messages to its private variable
(:func:`~sb3_fdmarl.probes.signalling_probe`; grid_meet: its position, Traffic Junction: route and location, see
:func:`~sb3_fdmarl.probes.private_variable_fn`) with the shuffled-label null, and the spread of its messages over
the steps (std per message dim, averaged over dims). Deterministic R² well above 0 with sampled R² near 0 means the
message mean follows the sender's input but the noise drowns it in what receivers learn from. Where a message comes
from (:func:`~sb3_fdmarl.probes.message_sources`): the held-out R² of a ridge regression to it from the sender's
inbox and from its own observation; an echo (a message that relays what its sender heard) scores high on the first
and low on the second.
"""

from __future__ import annotations

import argparse
import datetime
import json
import time
from pathlib import Path
from typing import Any

import torch as th

from benchmarks.common import RESULTS_DIR
from benchmarks.common.communication_setup import TASKS, env_fns, eval_seed
from benchmarks.common.provenance import git_commit, machine_info
from sb3_fdmarl import FDMARL
from sb3_fdmarl.probes import collect_messages, message_sources, private_variable_fn, signalling_probe

DEFAULT_OUTPUT = RESULTS_DIR / "channel_probe.json"


def probe_team(path: str, task_name: str, n_episodes: int) -> dict[str, Any]:
    """The probe of every sender of the team in ``path``, with deterministic and with sampled messages."""
    _, evaluation = env_fns(TASKS[task_name])
    team = FDMARL.load(path, evaluation, n_envs=1)
    seed = int(json.loads((Path(path) / "manifest.json").read_text())["seed"])
    private_fn = private_variable_fn(evaluation())
    result: dict[str, Any] = {"team": path, "seed": seed, "num_timesteps": team.num_timesteps, "messages": {}}
    for mode, deterministic in (("deterministic", True), ("sampled", False)):
        samples = collect_messages(team, evaluation, private_fn, n_episodes, seed=eval_seed(seed), deterministic=deterministic)
        result["messages"][mode] = {
            sender: {
                "n_steps": len(sample.messages),
                "r2": [float(v) for v in probe["r2"]],
                "r2_mean": probe["r2_mean"],
                "null_mean": probe["null_mean"],
                "message_std": float(sample.messages.std(axis=0).mean()),
                **{f"r2_from_{name}": value for name, value in message_sources(sample).items()},
            }
            for sender, sample in samples.items()
            for probe in [signalling_probe(sample.messages, sample.targets, sample.episodes)]
        }
    return result


def print_result(result: dict[str, Any]) -> None:
    print(f"\n{result['team']} ({result['num_timesteps']:,} env steps)")
    print(
        f"{'sender':>10} {'mode':>13} {'steps':>6} {'R2 per target dim':>24} {'R2 mean':>8} {'null':>7} {'msg std':>8}"
        f" {'msg<-inbox':>10} {'msg<-obs':>9}"
    )
    for mode, senders in result["messages"].items():
        for sender, row in senders.items():
            r2 = " ".join(f"{v:5.2f}" for v in row["r2"])
            print(
                f"{sender:>10} {mode:>13} {row['n_steps']:>6} {r2:>24} {row['r2_mean']:8.2f} {row['null_mean']:7.3f} "
                f"{row['message_std']:8.2f} {row['r2_from_inbox']:10.2f} {row['r2_from_observation']:9.2f}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", required=True, choices=sorted(TASKS))
    parser.add_argument("--teams", nargs="+", required=True, help="team folders written by FDMARL.save")
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    th.set_num_threads(1)
    start = time.time()
    results = []
    for path in args.teams:
        results.append(probe_team(path, args.task, args.episodes))
        print_result(results[-1])
    report = {
        "benchmark": "channel_probe",
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "commit": git_commit(),
        "machine": machine_info(),
        "task": args.task,
        "episodes": args.episodes,
        "teams": results,
        "wall_s": round(time.time() - start, 1),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
