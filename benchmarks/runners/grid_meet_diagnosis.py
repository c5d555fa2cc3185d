"""
Why FD-MARL plateaus on grid_meet_v1: how precise a channel the task needs, and how precise a trained team's is.

    python -m benchmarks.runners.grid_meet_diagnosis --size 16 [--sigmas 0 0.5 1 2 3] [--noise-episodes 400] [--episodes 200]
        [--teams runs/grid_meet_v1-16x16_fdmarl_paper_seed0 ...] [--out benchmarks/results/grid_meet_diagnosis.json]

Teams are folders written by ``FDMARL.save`` (``benchmarks.runners.communication --save-dir DIR`` keeps every team it
trains). The episodes of a team trained with seed ``s`` are those of ``communication.py``'s evaluation of it
(episode ``i`` reset with ``100000 + 1000 * s + i``); the noisy references play the layouts of seed 0's episodes.

1. **The precision the task needs** (no learning): ``benchmarks.references.grid_meet_references``'s memoryless
   informed reference, but the partner's previous cell reaches it through a noisy channel: each coordinate gets
   independent Gaussian noise of ``sigma`` cells at every step (rounded, clipped to the grid). Success against
   ``sigma``.
2. **The precision a team's messages reach**: each sender's messages on its team's episodes, deterministic (what
   the evaluation sends) and sampled (what receivers hear in training, message noise included), and a probe that
   reads the sender's cell from them (:func:`~sb3_fdmarl.probes.signalling_probe`, ridge regression held out by
   episode, on the message alone and on the message with its quadratic features). Its error in cells is the
   root mean square over the held-out steps, ``sqrt(1 - R2)`` times the spread of the cell around the train mean.
3. **How the team fails**: deterministic success with live messages; for the failed episodes, the Manhattan
   distance between the agents at the last step they act on before the deadline; and the share of moves that bring
   an agent closer to the partner's previous cell (what the informed agents do), with live and shuffled messages.
   With live messages, each failed episode is also classified: its shortest meeting time, whether the informed
   reference with wall memory (``informed_memory``) meets on the same layout, and whether the team's two cells
   repeated a pair within the episode (the deterministic policies went round a cycle, e.g. both agents stepping
   onto each other's last cells again and again).

Reading: if the team's success sits near the noisy reference's at the sigma its probe error shows, the precision
of the messages explains the plateau; if the messages are precise and the team still fails, the receivers' use of
them (or the memoryless policy) does.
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
from benchmarks.common.communication_setup import eval_seed
from benchmarks.common.provenance import git_commit, machine_info, write_report
from benchmarks.references.grid_meet_references import InformedGreedy, InformedMemory, own_cell, play_reference, success_rate
from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs.grid_meet_v0 import AGENTS, MOVES
from sb3_fdmarl.envs.grid_meet_v1 import parallel_env
from sb3_fdmarl.evaluation import evaluate_team
from sb3_fdmarl.probes import collect_messages, signalling_probe

DEFAULT_OUTPUT = RESULTS_DIR / "grid_meet_diagnosis.json"


class NoisyInformed(InformedGreedy):
    """The memoryless informed reference, hearing the partner's previous cell with ``sigma`` cells of Gaussian noise."""

    def __init__(self, sigma: float):
        self.sigma = sigma

    def _heard(self, partner_observation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        cell = own_cell(partner_observation, self.size) + rng.normal(0.0, self.sigma, size=2)
        return np.clip(np.rint(cell), 0, self.size - 1).astype(np.int64)


class _StepRecorder:
    """Acts as ``team`` and keeps every step's observations and actions, per episode."""

    def __init__(self, team: FDMARL):
        self.team, self.possible_agents, self.comm_dim = team, team.possible_agents, team.comm_dim
        self.episodes: list[list[tuple[dict[str, np.ndarray], dict[str, int]]]] = []

    def predict(self, observations, inbox=None, deterministic=False, episode_start=False, **kwargs):
        if episode_start:
            self.episodes.append([])
        actions, messages = self.team.predict(
            observations, inbox, deterministic=deterministic, episode_start=episode_start, **kwargs
        )
        self.episodes[-1].append(({agent: np.asarray(obs) for agent, obs in observations.items()}, dict(actions)))
        return actions, messages


def towards_partner_share(episodes: list[list[tuple[dict[str, np.ndarray], dict[str, int]]]], size: int) -> float:
    """Share of moves (from the second step on) that shorten the distance to the partner's previous cell."""
    closer, moves = 0, 0
    for steps in episodes:
        for (previous, _), (observations, actions) in zip(steps[:-1], steps[1:], strict=True):
            for agent, partner in zip(AGENTS, reversed(AGENTS), strict=True):
                target, cell = own_cell(previous[partner], size), own_cell(observations[agent], size)
                if np.abs(target - cell).sum() == 0:
                    continue
                moves += 1
                closer += int(np.abs(target - cell - MOVES[int(actions[agent])]).sum() < np.abs(target - cell).sum())
    return closer / max(moves, 1)


def classify_failures(
    recorded: list[list[tuple[dict[str, np.ndarray], dict[str, int]]]],
    episodes: list[dict[str, Any]],
    size: int,
    first_seed: int,
) -> dict[str, Any]:
    """
    The failed episodes by shortest meeting time, with how many of them the informed reference with wall memory
    meets on the same layout and how many went round a cycle of the two agents' cells.
    """
    env = parallel_env(size=size)
    by_optimal: dict[str, int] = {}
    informed_memory_meets, cycles = 0, 0
    for index, (steps, episode) in enumerate(zip(recorded, episodes, strict=True)):
        if episode["metrics"].get("success", 0.0):
            continue
        episode_seed = first_seed + index  # the reference's tie-breaks too: a property of the layout alone
        reference = play_reference(InformedMemory(), env, episode_seed, np.random.default_rng(episode_seed))
        optimal = str(int(reference["optimal_steps"]))
        by_optimal[optimal] = by_optimal.get(optimal, 0) + 1
        informed_memory_meets += int(reference["success"])
        cells = [tuple(np.concatenate([own_cell(obs[agent], size) for agent in AGENTS]).tolist()) for obs, _ in steps]
        cycles += int(len(set(cells)) < len(cells))
    return {
        "failed": sum(by_optimal.values()),
        "by_optimal_steps": dict(sorted(by_optimal.items(), key=lambda item: int(item[0]))),
        "informed_memory_meets": informed_memory_meets,
        "cycled": cycles,
    }


def quadratic_features(messages: np.ndarray) -> np.ndarray:
    rows, cols = np.triu_indices(messages.shape[1])
    return np.concatenate([messages, messages[:, rows] * messages[:, cols]], axis=1)


def probe_error_cells(messages: np.ndarray, cells: np.ndarray, episodes: np.ndarray) -> dict[str, Any]:
    """Held-out RMS error (cells, per coordinate) of the probe from messages to the sender's cell, and its R2."""
    result = signalling_probe(messages, cells, episodes, n_shuffles=3)
    train = np.isin(episodes, result["train_episodes"])
    test = np.isin(episodes, result["test_episodes"])
    spread = np.sqrt(((cells[test] - cells[train].mean(axis=0)) ** 2).mean(axis=0))
    error = np.sqrt(np.clip(1.0 - result["r2"], 0.0, None)) * spread
    return {
        "r2": result["r2"].tolist(),
        "null_r2_mean": result["null_mean"],
        "rms_error_cells": error.tolist(),
        "spread_cells": spread.tolist(),  # the error of knowing nothing (predicting the train mean)
    }


def diagnose_team(path: Path, size: int, episodes: int) -> dict[str, Any]:
    env_fn = lambda: parallel_env(size=size, distance_reward="potential")  # noqa: E731
    team = FDMARL.load(path, env_fn, n_envs=1)
    seed = eval_seed(int(json.loads((path / "manifest.json").read_text())["seed"]))
    report: dict[str, Any] = {"team": str(path), "num_timesteps": team.num_timesteps, "first_eval_seed": seed}
    for mode in ("live", "shuffle"):
        recorder = _StepRecorder(team)
        result = evaluate_team(recorder, env_fn, n_episodes=episodes, seed=seed, messages=mode)
        recorded = recorder.episodes[-episodes:]  # "shuffle" plays a live pass first
        failed_distances = [
            int(np.abs(own_cell(steps[-1][0]["alpha"], size) - own_cell(steps[-1][0]["beta"], size)).sum())
            for steps, episode in zip(recorded, result["episodes"], strict=True)
            if not episode["metrics"].get("success", 0.0)
        ]
        report[mode] = {
            "success": result["metrics"]["success"]["mean"],
            "towards_partner_share": towards_partner_share(recorded, size),
            "failed_final_distance": {
                str(distance): failed_distances.count(distance) for distance in sorted(set(failed_distances))
            },
        }
        if mode == "live":
            report[mode]["failures"] = classify_failures(recorded, result["episodes"], size, seed)
    for name, deterministic in (("probe", True), ("probe_sampled", False)):
        samples = collect_messages(
            team, env_fn, lambda agent, observation: own_cell(observation, size).astype(float), episodes, seed, deterministic
        )
        report[name] = {
            sender: {
                "linear": probe_error_cells(sample.messages, sample.targets, sample.episodes),
                "quadratic": probe_error_cells(quadratic_features(sample.messages), sample.targets, sample.episodes),
            }
            for sender, sample in samples.items()
        }
    return report


def main() -> None:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.strip().splitlines()[0])
    parser.add_argument("--size", type=int, default=16)
    parser.add_argument(
        "--sigmas", type=float, nargs="*", default=[0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0], help="none: teams only"
    )
    parser.add_argument("--noise-episodes", type=int, default=400, help="episodes per noisy reference")
    parser.add_argument("--episodes", type=int, default=200, help="episodes per team and message mode")
    parser.add_argument("--teams", type=Path, nargs="*", default=[], help="team folders (FDMARL.save)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    th.set_num_threads(1)
    start = time.perf_counter()
    report: dict[str, Any] = {
        "benchmark": "grid_meet_diagnosis",
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "commit": git_commit(),
        "machine": machine_info(torch_threads_per_worker=1),
        "settings": {
            "size": args.size,
            "slack": "grid_meet_v1 default",
            "noise_episodes": args.noise_episodes,
            "episodes": args.episodes,
        },
        "noisy_informed": {},
        "teams": [],
    }
    for sigma in args.sigmas:
        rate = success_rate(NoisyInformed(sigma), args.size, None, args.noise_episodes, first_seed=eval_seed(0))
        report["noisy_informed"][str(sigma)] = rate
        print(f"informed, partner's cell with sigma {sigma:.1f} cells of noise: success {rate['success']:.3f}", flush=True)
    for path in args.teams:
        team_report = diagnose_team(path, args.size, args.episodes)
        report["teams"].append(team_report)
        live, shuffled = team_report["live"], team_report["shuffle"]
        errors = {
            f"{sender} {kind}": probe["quadratic"]["rms_error_cells"]
            for kind in ("probe", "probe_sampled")
            for sender, probe in team_report[kind].items()
        }
        print(
            f"{path.name}: success {live['success']:.3f} (shuffled {shuffled['success']:.3f}), moves towards the "
            f"partner {live['towards_partner_share']:.3f} (shuffled {shuffled['towards_partner_share']:.3f}), "
            f"failed episodes' final distance {live['failed_final_distance']}, failures {live['failures']}, "
            "probe error (cells) " + ", ".join(f"{sender} {np.round(error, 2).tolist()}" for sender, error in errors.items()),
            flush=True,
        )
    write_report(report, args.out, start)


if __name__ == "__main__":
    main()
