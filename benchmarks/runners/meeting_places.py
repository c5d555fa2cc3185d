"""
Where grid_meet_v2 teams meet: does a trained team locate its partner, or follow a rendezvous convention?

    python -m benchmarks.runners.meeting_places --size 8 --seed 0 \
        --teams ia2c:/work/runs/checkpoints/grid_meet_v2-8x8_ia2c_seed0_<hash>/checkpoints/team_500000_steps \
        fdmarl:DIR ... [--episodes 200] [--env-kwargs distance_reward:False] \
        [--out benchmarks/results/meeting_places_8x8_nodist_both_seed0.json]

Teams are folders written by ``FDMARL.save``: a team of ``benchmarks.runners.communication --save-dir`` (the team the
run evaluated), or a run's checkpoint of ``--checkpoint-dir`` (at the budget, the checkpoint precedes the run's last
update when the budget is not a multiple of the env steps per rollout). Every team, and the scripted ``corner``
convention and ``random`` walk beside them, plays the evaluation episodes of the seed (those of
``benchmarks.runners.communication``: episode ``i`` reset with ``100000 + 1000 * seed + i``), the teams with
deterministic policies and live messages.

Per player: the success rate, and over the successful episodes alpha's cell when the agents meet: the share of
meetings in each quarter of the grid (``NW``, ``NE``, ``SW``, ``SE``), the share in the quarter that holds the most,
and the mean Manhattan distance of the meeting cell to the nearest corner of the grid. A team whose meetings crowd
into one quarter far above the random walk's share meets by a convention, which needs no channel: the 3x3 window
shows the grid's border as wall, so agents that walk the same way meet in the same corner.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from benchmarks.common import RESULTS_DIR, provenance
from benchmarks.common.communication_setup import eval_seed
from benchmarks.references.communication_references import GRID_V2_REFERENCES
from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs import grid_meet_v2
from sb3_fdmarl.episode_player import play_episodes
from zoo.utils import StoreDict

QUARTERS = ("NW", "NE", "SW", "SE")
REFERENCES = ("corner", "random")


class MeetingRecorder:
    """A grid_meet_v2 env that records, at the end of each episode, whether the agents met and alpha's cell."""

    def __init__(self, env: grid_meet_v2.GridMeetV2Env, ends: list[tuple[bool, tuple[int, int]]]):
        self.env, self.ends = env, ends

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def step(self, actions: dict[str, int]) -> Any:
        result = self.env.step(actions)
        if not self.env.agents:
            row, col = (int(coordinate) for coordinate in self.env.positions[0])
            self.ends.append((bool(result[4]["alpha"]["success"] > 0), (row, col)))
        return result


def quarter(cell: tuple[int, int], size: int) -> str:
    row, col = cell
    return ("N" if row < size / 2 else "S") + ("W" if col < size / 2 else "E")


def corner_distance(cell: tuple[int, int], size: int) -> int:
    row, col = cell
    return min(row, size - 1 - row) + min(col, size - 1 - col)


def summary(ends: list[tuple[bool, tuple[int, int]]], size: int) -> dict[str, Any]:
    """Success and where the successful episodes met."""
    cells = [cell for met, cell in ends if met]
    counts = Counter(quarter(cell, size) for cell in cells)
    shares = {name: counts[name] / len(cells) if cells else 0.0 for name in QUARTERS}
    return {
        "episodes": len(ends),
        "success": len(cells) / len(ends),
        "quarter_shares": shares,
        "top_quarter": max(QUARTERS, key=lambda name: shares[name]) if cells else None,
        "top_quarter_share": max(shares.values()),
        "mean_corner_distance": float(np.mean([corner_distance(cell, size) for cell in cells])) if cells else None,
    }


def default_file_name(args: argparse.Namespace) -> str:
    """``meeting_places_<size>x<size>_<dist|nodist>_<both|alpha>_seed<s>.json``, the setting as Table V names it."""
    distance = "dist" if args.env_kwargs.get("distance_reward", False) else "nodist"
    rewarded = args.env_kwargs.get("rewarded_agents", "both")
    return f"meeting_places_{args.size}x{args.size}_{distance}_{rewarded}_seed{args.seed}.json"


def play_team(folder: Path, size: int, env_kwargs: dict[str, Any], seeds: list[int]) -> list[tuple[bool, tuple[int, int]]]:
    ends: list[tuple[bool, tuple[int, int]]] = []
    team = FDMARL.load(str(folder), lambda: grid_meet_v2.parallel_env(size=size, **env_kwargs))
    recorder = MeetingRecorder(grid_meet_v2.parallel_env(size=size, **env_kwargs), ends)
    play_episodes(team, lambda: recorder, list(seeds), True, lambda sent, episode: sent, 1)  # type: ignore[arg-type, list-item]
    return ends


def play_reference(name: str, size: int, env_kwargs: dict[str, Any], seeds: list[int]) -> list[tuple[bool, tuple[int, int]]]:
    ends: list[tuple[bool, tuple[int, int]]] = []
    env = MeetingRecorder(grid_meet_v2.parallel_env(size=size, **env_kwargs), ends)
    policy, rng = GRID_V2_REFERENCES[name](), np.random.default_rng(seeds[0])
    for seed in seeds:
        observations, _ = env.reset(seed=seed)
        policy.reset(env)  # type: ignore[arg-type]
        previous = None
        while env.agents:
            actions = policy.act(env, observations, previous, rng)  # type: ignore[arg-type]
            previous = observations
            observations, *_ = env.step(actions)
    return ends


def main() -> None:
    parser = argparse.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--size", type=int, choices=(8, 16, 32), required=True)
    parser.add_argument("--seed", type=int, default=0, help="the teams' training seed (it picks the episodes)")
    parser.add_argument("--teams", nargs="+", action=StoreDict, default={}, help="LABEL:FOLDER ...")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--env-kwargs", nargs="+", action=StoreDict, default={}, help="grid_meet_v2 kwargs: k:v ...")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="JSON file (default meeting_places_<size>x<size>_<dist>_<rewarded>_seed<s>.json)",
    )
    args = parser.parse_args()
    th.set_num_threads(1)
    start = time.perf_counter()
    seeds = [eval_seed(args.seed) + episode for episode in range(args.episodes)]
    report = provenance.report_header("meeting_places", args)
    report["players"] = {}
    for name in REFERENCES:
        report["players"][name] = {
            "kind": "reference",
            **summary(play_reference(name, args.size, args.env_kwargs, seeds), args.size),
        }
    for label, folder in args.teams.items():
        ends = play_team(Path(str(folder)), args.size, args.env_kwargs, seeds)
        report["players"][label] = {"kind": "team", "folder": str(folder), **summary(ends, args.size)}
    for label, player in report["players"].items():
        shares = " ".join(f"{name} {100 * share:.0f}%" for name, share in player["quarter_shares"].items())
        distance = player["mean_corner_distance"]
        print(f"{label:<10} success {100 * player['success']:.1f}%  meetings: {shares}  corner distance {distance}")
    provenance.write_report(report, args.out or RESULTS_DIR / default_file_name(args), start)


if __name__ == "__main__":
    main()
