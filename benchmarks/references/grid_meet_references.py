"""
Scripted references on grid_meet_v1: success rate against the deadline slack (no learning, about a minute).

    python -m benchmarks.references.grid_meet_references [--episodes 1000] [--sizes 8 16] [--slacks 0 1 2 3 4]
        [--out benchmarks/results/grid_meet_references.json]

Every policy plays the same layouts (episode ``i`` is reset with seed ``i``; the layout does not depend on the
slack). All but the last act only on what the agents observe (the 3x3 wall window and the agent's own position)
plus, for the informed ones, what a perfect channel could carry:

- ``informed``: each agent walks greedily towards the partner's position *one step late* (what the partner
  observed at the previous step, which a message sent then can carry); at the first step, with no message yet,
  towards the centre. Beta waits once it stands next to alpha's last known cell (otherwise both may keep
  chasing each other's old cells). What a perfect channel allows a memoryless agent that cannot see the map;
- ``informed_memory``: the same, but each agent remembers the walls it has seen through its own window and walks
  a shortest path on that map (unseen cells assumed free), which takes it out of the dead ends where greedy
  steps loop. What a perfect channel allows an agent with memory of its own observations;
- ``centre``: both agents walk greedily towards the centre cell ``((size - 1) // 2, (size - 1) // 2)``, with no
  messages (a fixed convention);
- ``random``: uniform random actions;
- ``centre_map_known``: both walk shortest paths (BFS on the true map) to the free cell nearest the centre in
  their region. It sees the map, which no agent does: an upper bound on meeting-at-the-centre conventions.

Greedy walking: among the moves that bring the agent closer to its target and are free in its window, the one
along the larger gap (ties at random); when the only such move is blocked, a side step whose diagonal towards the
target is free (else any free side step); when both are blocked, a random free move. It stays on its target, and
next to a target that is a wall.

The JSON holds every success rate with its standard error and the smallest slack at which the best informed
reference reaches 95 % on every size (the default slack of grid_meet_v1 is chosen from this table, see its
module docstring).
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import RESULTS_DIR
from benchmarks.common.provenance import git_commit
from sb3_fdmarl.envs.grid_meet_v0 import AGENTS, MOVES, bfs_distances
from sb3_fdmarl.envs.grid_meet_v1 import GridMeetV1Env, parallel_env

STAY, NORTH, EAST, SOUTH, WEST = range(5)
NEAR = 1  # the informed beta waits once next to alpha's last known cell (else both may chase each other's old cells)
DEFAULT_OUTPUT = RESULTS_DIR / "grid_meet_references.json"
Observations = dict[str, np.ndarray]


def own_cell(observation: np.ndarray, size: int) -> np.ndarray:
    """The agent's (row, col), from the normalised position in its observation."""
    return np.rint(observation[9:11] * (size - 1)).astype(np.int64)


def centre(size: int) -> np.ndarray:
    return np.full(2, (size - 1) // 2, dtype=np.int64)


def _blocked(walls: np.ndarray, move: int) -> bool:
    row, col = 1 + MOVES[move]
    return bool(walls[row, col])


def greedy_step(observation: np.ndarray, target: np.ndarray, size: int, rng: np.random.Generator) -> int:
    """One greedy move towards ``target`` that sees walls only through the 3x3 window of ``observation``."""
    walls = observation[:9].reshape(3, 3) > 0.5
    gap = target - own_cell(observation, size)
    if not gap.any():
        return STAY
    towards = []  # (gap along the axis, random tie-break, move)
    if gap[0]:
        towards.append((abs(gap[0]), rng.random(), SOUTH if gap[0] > 0 else NORTH))
    if gap[1]:
        towards.append((abs(gap[1]), rng.random(), EAST if gap[1] > 0 else WEST))
    towards.sort(reverse=True)
    free = [move for _, _, move in towards if not _blocked(walls, move)]
    if free:
        return free[0]
    if np.abs(gap).sum() == 1:
        return STAY  # the target is a wall next to us
    if len(towards) == 2:  # a corner towards the target: a random step away from it (a fixed one can loop)
        options = [move for move in range(1, 5) if not _blocked(walls, move)]
        return int(rng.choice(options)) if options else STAY
    forward = towards[0][2]
    sides = [EAST, WEST] if forward in (NORTH, SOUTH) else [NORTH, SOUTH]
    rng.shuffle(sides)
    open_sides = [move for move in sides if not _blocked(walls, move)]
    clear = [move for move in open_sides if not walls[tuple(1 + MOVES[forward] + MOVES[move])]]
    options = clear or open_sides or [move for move in range(1, 5) if not _blocked(walls, move)]
    return options[0] if options else STAY


class Reference:
    """A scripted team: ``reset`` at the start of each episode, then ``act`` on every step."""

    def reset(self, size: int) -> None:
        self.size = size

    def act(self, env: GridMeetV1Env, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        raise NotImplementedError


class InformedGreedy(Reference):
    """Greedy towards the partner's previous position (the centre at the first step); beta waits once it is near."""

    def _move(self, agent: str, observation: np.ndarray, target: np.ndarray, rng: np.random.Generator) -> int:
        return greedy_step(observation, target, self.size, rng)

    def _heard(self, partner_observation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The partner's cell as the channel delivers it (exact here)."""
        return own_cell(partner_observation, self.size)

    def act(self, env: GridMeetV1Env, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        actions = {}
        for agent, partner in zip(AGENTS, reversed(AGENTS), strict=True):
            target = centre(self.size) if previous is None else self._heard(previous[partner], rng)
            near = np.abs(target - own_cell(observations[agent], self.size)).sum() <= NEAR
            waits = agent == "beta" and previous is not None and near
            actions[agent] = STAY if waits else self._move(agent, observations[agent], target, rng)
        return actions


class InformedMemory(InformedGreedy):
    """
    :class:`InformedGreedy`, but each agent remembers the walls it has seen through its own window and walks a
    shortest path on that map (unseen cells assumed free), which gets it out of the dead ends that trap greedy steps.
    """

    def reset(self, size: int) -> None:
        super().reset(size)
        self.walls = {agent: np.zeros((size, size), dtype=bool) for agent in AGENTS}

    def _move(self, agent: str, observation: np.ndarray, target: np.ndarray, rng: np.random.Generator) -> int:
        cell, walls = own_cell(observation, self.size), self.walls[agent]
        window = observation[:9].reshape(3, 3) > 0.5
        for (d_row, d_col), wall in np.ndenumerate(window):
            row, col = cell[0] + d_row - 1, cell[1] + d_col - 1
            if 0 <= row < self.size and 0 <= col < self.size:
                walls[row, col] = wall
        if not (target - cell).any() or (walls[tuple(target)] and np.abs(target - cell).sum() == 1):
            return STAY
        passable = ~walls
        passable[tuple(target)] = True
        to_target = bfs_distances(passable, tuple(target))
        steps = []
        for move in range(1, len(MOVES)):
            row, col = cell + MOVES[move]
            inside = 0 <= row < self.size and 0 <= col < self.size
            if inside and to_target[row, col] >= 0 and to_target[row, col] == to_target[tuple(cell)] - 1:
                steps.append((abs((target - cell)[0 if move in (NORTH, SOUTH) else 1]), rng.random(), move))
        return max(steps)[2] if steps else greedy_step(observation, target, self.size, rng)


class GoToCentre(Reference):
    """Both agents greedy towards the centre cell, no messages."""

    def act(self, env: GridMeetV1Env, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        return {agent: greedy_step(observations[agent], centre(self.size), self.size, rng) for agent in AGENTS}


class UniformRandom(Reference):
    def act(self, env: GridMeetV1Env, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        return {agent: int(rng.integers(len(MOVES))) for agent in AGENTS}


class CentreMapKnown(Reference):
    """Shortest paths on the true map to the free cell nearest the centre (privileged: an upper bound)."""

    def act(self, env: GridMeetV1Env, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        region = bfs_distances(env.free, tuple(env.positions[0])) >= 0
        cells = np.argwhere(region)
        target = tuple(cells[np.argmin(np.abs(cells - centre(self.size)).sum(axis=1))])
        to_target = bfs_distances(env.free, target)
        actions = {}
        for index, agent in enumerate(AGENTS):
            position = env.positions[index]
            actions[agent] = STAY
            for move in range(1, len(MOVES)):
                row, col = position + MOVES[move]
                if 0 <= row < self.size and 0 <= col < self.size and to_target[row, col] == to_target[tuple(position)] - 1:
                    actions[agent] = move
                    break
        return actions


REFERENCES: dict[str, type[Reference]] = {
    "informed": InformedGreedy,
    "informed_memory": InformedMemory,
    "centre": GoToCentre,
    "centre_map_known": CentreMapKnown,
    "random": UniformRandom,
}


def play_reference(policy: Reference, env: GridMeetV1Env, seed: int, rng: np.random.Generator) -> dict[str, Any]:
    """One episode of ``policy`` on the layout of ``seed``; the last infos of alpha (``success``, ``optimal_steps``)."""
    observations, _ = env.reset(seed=seed)
    policy.reset(env.size)
    previous, infos = None, {}
    while env.agents:
        actions = policy.act(env, observations, previous, rng)
        previous = observations
        observations, _, _, _, infos = env.step(actions)
    return infos["alpha"]


def success_rate(policy: Reference, size: int, slack: int | None, episodes: int, first_seed: int = 0) -> dict[str, float]:
    """
    Success rate of ``policy`` over the layouts of seeds ``first_seed .. first_seed + episodes - 1``, with its
    standard error (``slack=None``: grid_meet_v1's default).
    """
    env = parallel_env(size=size) if slack is None else parallel_env(size=size, slack=slack)
    rng = np.random.default_rng(12345)
    last_infos = [play_reference(policy, env.unwrapped, first_seed + episode, rng) for episode in range(episodes)]
    rate = float(np.mean([info["success"] for info in last_infos]))
    optimal = float(np.mean([info["optimal_steps"] for info in last_infos]))
    return {"success": rate, "stderr": float(np.sqrt(rate * (1 - rate) / episodes)), "optimal_steps": optimal}


def smallest_slack(
    table: dict[str, dict[str, list[dict[str, float]]]], slacks: list[int], reference: str, target: float = 0.95
) -> int | None:
    """The smallest slack at which ``reference`` reaches ``target`` on every size (``None`` if none does)."""
    for index, slack in enumerate(slacks):
        if all(rows[reference][index]["success"] >= target for rows in table.values()):
            return slack
    return None


def main() -> None:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.strip().splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000, help="episodes (layouts) per size, slack and policy")
    parser.add_argument("--sizes", type=int, nargs="+", default=[8, 16])
    parser.add_argument("--slacks", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    start = time.perf_counter()
    table: dict[str, dict[str, list[dict[str, float]]]] = {}
    for size in args.sizes:
        rows = table[f"{size}x{size}"] = {}
        for name, reference in REFERENCES.items():
            rows[name] = [success_rate(reference(), size, slack, args.episodes) for slack in args.slacks]
            cells = "  ".join(f"{row['success']:6.3f}" for row in rows[name])
            print(f"{size}x{size} {name:<17} {cells}", flush=True)
    reaching = {name: smallest_slack(table, args.slacks, name) for name in ("informed", "informed_memory")}
    report: dict[str, Any] = {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "git_commit": git_commit(),
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "numpy": np.__version__},
        "settings": {
            "episodes": args.episodes,
            "sizes": args.sizes,
            "slacks": args.slacks,
            "layout_seeds": "0 .. episodes - 1",
        },
        "success": {
            size: {name: [row["success"] for row in rows] for name, rows in by_name.items()} for size, by_name in table.items()
        },
        "details": table,
        "smallest_slack_reaching_0.95": reaching,
        "wall_s": time.perf_counter() - start,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"smallest slack with success >= 0.95 on every size: {reaching}; wrote {args.out} in {report['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
