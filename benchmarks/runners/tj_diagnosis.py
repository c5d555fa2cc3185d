"""
Where a Traffic Junction team's failures come from, and which of them its messages' content prevents.

    python -m benchmarks.runners.tj_diagnosis --teams runs/traffic_junction_v1-easy_fdmarl_no_relay_seed0 ... \\
        [--task traffic_junction_v1-easy] [--episodes 200] [--out benchmarks/results/tj_diagnosis.json]

Teams are folders written by ``FDMARL.save`` (``benchmarks.runners.communication --save-dir DIR``); each plays the
evaluation episodes ``communication.py`` gave it (same env, same seeds), with live messages and with each message's
content shuffled (``evaluate_team(messages="shuffle")``: presence kept, content drawn from the sender's other
episodes). Always-gas, the scripted reference that never brakes, plays the seed-0 episodes.

Every step, each cell holding two or more cars is a collision; it is a *new* collision when the same cars were not
together in one cell at the previous step (cars that overlap and drive on together, or the part of a pile-up that
drives on, stay one collision). New collisions are sorted by cause:

- ``entry``: a car arrived onto its entry cell while another car stood there (v1's arrival rule; avoidable only
  by never standing on an entry cell);
- ``junction``: cars on different routes share a cell (on easy the routes meet only at the junction);
- ``same_road``: cars on the same route, none just arrived (a car drove into one that braked ahead of it).

A ``junction`` or ``same_road`` collision is ``both_moved`` when every car in it moved this step, else one of them
stood (braked) in the cell. The first new collision of a failed episode is its ``cause``. The difference between
the live and shuffled counts per cause says which collisions the content of the messages prevents.
"""

from __future__ import annotations

import argparse
import datetime
import json
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from pettingzoo import ParallelEnv
from pettingzoo.utils import BaseParallelWrapper

from benchmarks.common import RESULTS_DIR
from benchmarks.common.communication_setup import TASKS, env_fns, eval_seed
from benchmarks.common.provenance import git_commit, machine_info, write_report
from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs.traffic_junction_v0 import GAS
from sb3_fdmarl.evaluation import evaluate_team

DEFAULT_OUTPUT = RESULTS_DIR / "tj_diagnosis.json"
CAUSES = ("entry", "junction", "same_road")


def collision_events(env: Any, previous: set[frozenset[int]]) -> tuple[list[dict[str, Any]], set[frozenset[int]]]:
    """
    The new collisions of the step ``env`` (an unwrapped Traffic Junction env) has just made.

    :param env: the env right after ``step``
    :param previous: the groups of cars that shared a cell at the previous step
    :return: the new collisions (``cause``, ``both_moved``, ``cell``, ``slots``) and this step's groups
    """
    cells = env._car_cells()
    alive = np.flatnonzero(env.alive)
    current: dict[int, frozenset[int]] = {}
    for cell in np.unique(cells[alive]):
        slots = frozenset(int(slot) for slot in alive[cells[alive] == cell])
        if len(slots) > 1:
            current[int(cell)] = slots
    events = []
    for cell, slots in current.items():
        if any(slots <= group for group in previous):
            continue
        ids = sorted(slots)
        if env.arrived[ids].any():
            cause = "entry"
        elif len(set(env.route_id[ids].tolist())) > 1:
            cause = "junction"
        else:
            cause = "same_road"
        moved = bool(all(env.last_action[slot] == GAS and not env.arrived[slot] for slot in ids))
        events.append({"cause": cause, "both_moved": cause != "entry" and moved, "cell": cell, "slots": ids})
    return events, set(current.values())


class CollisionRecorder(BaseParallelWrapper):
    """Passes everything through and keeps, per episode, the new collisions of every step."""

    def __init__(self, env: ParallelEnv, episodes: list[list[dict[str, Any]]]):
        super().__init__(env)
        self.episodes = episodes
        self._previous: set[frozenset[int]] = set()

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        self.episodes.append([])
        self._previous = set()
        return self.env.reset(seed=seed, options=options)

    def step(self, actions):
        result = self.env.step(actions)
        events, self._previous = collision_events(self.env.unwrapped, self._previous)
        self.episodes[-1].extend({**event, "t": int(self.env.unwrapped.t)} for event in events)
        return result


class AlwaysGas:
    """Scripted reference: every car gases every step; sends nothing."""

    comm_dim = 0

    def __init__(self, possible_agents: list[str]):
        self.possible_agents = possible_agents

    def predict(self, observations, inbox=None, deterministic=True, episode_start=False, **kwargs):
        return {agent: GAS for agent in observations}, {}


def summarize(episodes: list[list[dict[str, Any]]], result: dict[str, Any]) -> dict[str, Any]:
    """Success, the cause of each failed episode's first collision, and every new collision, by cause."""
    successes = [episode["metrics"].get("success", 0.0) for episode in result["episodes"]]
    first = Counter(events[0]["cause"] for events, ok in zip(episodes, successes, strict=True) if not ok and events)
    every = Counter(event["cause"] for events in episodes for event in events)
    moved = Counter(event["cause"] for events in episodes for event in events if event["both_moved"])
    return {
        "success": float(np.mean(successes)),
        "failed_episodes": int(sum(1 for ok in successes if not ok)),
        "first_collision_cause": {cause: first.get(cause, 0) for cause in CAUSES},
        "new_collisions": {cause: every.get(cause, 0) for cause in CAUSES},
        "new_collisions_both_moved": {cause: moved.get(cause, 0) for cause in CAUSES[1:]},
    }


def play(team: Any, env_fn: Callable[[], ParallelEnv], episodes: int, seed: int, messages: str) -> dict[str, Any]:
    recorded: list[list[dict[str, Any]]] = []
    result = evaluate_team(team, lambda: CollisionRecorder(env_fn(), recorded), episodes, seed=seed, messages=messages)
    return summarize(recorded[-episodes:], result)  # "shuffle" plays a live pass first


def print_summary(name: str, mode: str, summary: dict[str, Any]) -> None:
    print(
        f"{name} [{mode}]: success {summary['success']:.3f}, failed {summary['failed_episodes']}, first collision "
        f"{summary['first_collision_cause']}, new collisions {summary['new_collisions']} (both moved "
        f"{summary['new_collisions_both_moved']})",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.strip().splitlines()[0])
    parser.add_argument("--task", default="traffic_junction_v1-easy", choices=[t for t in TASKS if "traffic" in t])
    parser.add_argument("--teams", type=Path, nargs="*", default=[], help="team folders (FDMARL.save)")
    parser.add_argument("--episodes", type=int, default=200, help="evaluation episodes per team and message mode")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    th.set_num_threads(1)
    start = time.perf_counter()
    _, evaluation_env_fn = env_fns(TASKS[args.task])
    report: dict[str, Any] = {
        "benchmark": "tj_diagnosis",
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "commit": git_commit(),
        "machine": machine_info(torch_threads_per_worker=1),
        "settings": {"task": args.task, "episodes": args.episodes},
        "always_gas": play(
            AlwaysGas(evaluation_env_fn().possible_agents), evaluation_env_fn, args.episodes, eval_seed(0), "live"
        ),
        "teams": [],
    }
    print_summary("always gas", "seed-0 episodes", report["always_gas"])
    for path in args.teams:
        team = FDMARL.load(path, evaluation_env_fn, n_envs=1)
        seed = eval_seed(int(json.loads((path / "manifest.json").read_text())["seed"]))
        team_report: dict[str, Any] = {"team": str(path), "num_timesteps": team.num_timesteps, "first_eval_seed": seed}
        for mode in ("live", "shuffle"):
            team_report[mode] = play(team, evaluation_env_fn, args.episodes, seed, mode)
            print_summary(path.name, mode, team_report[mode])
        report["teams"].append(team_report)
    write_report(report, args.out, start)


if __name__ == "__main__":
    main()
