"""
The scripted references of ``benchmarks.runners.communication``: per task, teams that play the evaluation episodes by a
fixed rule (what a perfect channel allows, what no channel allows, uniform random).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from benchmarks.common.communication_setup import env_fns, eval_seed, job_task
from benchmarks.references import grid_meet_references, traffic_junction_references
from benchmarks.references.grid_meet_references import EAST, NORTH, SOUTH, STAY, WEST
from sb3_fdmarl.envs.mpe_moves import N_MOVES

Observations = dict[str, np.ndarray]


class Scripted:
    """A scripted team: ``reset`` at the start of each episode, then ``act`` on every step."""

    def reset(self, env: ParallelEnv) -> None:
        pass

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        raise NotImplementedError


class GridMeetReference(Scripted):
    """One of ``benchmarks.references.grid_meet_references``'s policies."""

    def __init__(self, name: str):
        self.reference = grid_meet_references.REFERENCES[name]()

    def reset(self, env: ParallelEnv) -> None:
        self.reference.reset(env.unwrapped.size)

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        return self.reference.act(env.unwrapped, observations, previous, rng)


class GridMeetWindowReference(GridMeetReference):
    """
    One of ``benchmarks.references.grid_meet_references``'s policies on grid_meet_v2, whose agents observe no position:
    each agent's cell is read from the env and appended to its window as v1 observes it (privileged; ``random`` reads
    nothing), and the informed policies hear the partner's cell one step late, as a perfect channel carries it.
    """

    def reset(self, env: ParallelEnv) -> None:
        super().reset(env)
        self.previous: Observations | None = None

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        grid = env.unwrapped
        positioned = {
            agent: np.concatenate([observations[agent][:9], grid.positions[index] / (grid.size - 1)])
            for index, agent in enumerate(grid.possible_agents)
        }
        actions = self.reference.act(grid, positioned, self.previous, rng)
        self.previous = positioned
        return actions


class CornerConvention(Scripted):
    """
    A rendezvous convention on grid_meet_v2 with no channel and no position: each agent steps south while its window
    shows that cell free, else east, so both make for the south-east corner of the grid; blocked both ways (the
    corner, or an inner wall) it steps north or west at random with probability ``ESCAPE`` (out of a dead end) and
    stays otherwise. Once alpha sees beta in its window it steps towards it (a random free step when walls stand
    between them) and beta waits. It reads only the agent's
    own 3x3 window: a policy an independent learner could find.
    """

    ESCAPE = 0.3

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        return {agent: self._step(agent, observation, rng) for agent, observation in observations.items()}

    def _step(self, agent: str, observation: np.ndarray, rng: np.random.Generator) -> int:
        walls, partner = observation[:9].reshape(3, 3) > 0.5, observation[9:18].reshape(3, 3) > 0.5
        free = {NORTH: not walls[0, 1], EAST: not walls[1, 2], SOUTH: not walls[2, 1], WEST: not walls[1, 0]}
        if partner.any():
            if agent != "alpha":
                return STAY
            (row, col), *_ = np.argwhere(partner)
            wanted = {SOUTH: row == 2, NORTH: row == 0, EAST: col == 2, WEST: col == 0}
            towards = [move for move, needed in wanted.items() if needed and free[move]]
            if towards:
                return towards[0]
            # diagonal, both cells between walls: a random free step, as out of a dead end
            return int(rng.choice([move for move, open_cell in free.items() if open_cell] or [STAY]))
        for move in (SOUTH, EAST):
            if free[move]:
                return move
        escapes = [move for move in (NORTH, WEST) if free[move]]
        return int(rng.choice(escapes)) if escapes and rng.random() < self.ESCAPE else STAY


class TrafficJunctionReference(Scripted):
    """One of ``benchmarks.references.traffic_junction_references``'s policies (they ignore observations)."""

    def __init__(self, name: str):
        self.policy = traffic_junction_references.REFERENCES[name]

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        return self.policy(env, rng)


# simple_reference_v3: observation [self_vel (2), landmark_rel_pos (3 x 2), partner's goal colour (3), partner's
# say (10)]; discrete action = say * 5 + move, move 0: none, 1: -x, 2: +x, 3: -y, 4: +y (mpe2 simple_env). Landmark k
# has colour 0.75 on channel k and 0.25 elsewhere, so argmax(colour) is the landmark's index. Agent i's reward is the
# distance of its *partner* to the landmark told to i: agent i's own goal is in its partner's observation.
MPE_MOVES = np.array([[0.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])


def mpe_landmarks(observation: np.ndarray) -> np.ndarray:
    return observation[2:8].reshape(3, 2)


def mpe_told_goal(observation: np.ndarray) -> int:
    """The landmark this agent's partner must reach (the colour shown to this agent)."""
    return int(np.argmax(observation[8:11]))


def mpe_drive(observation: np.ndarray, target: np.ndarray) -> int:
    """
    The move whose resting point lands nearest ``target`` (relative position). mpe2's physics (dt 0.1, damping
    0.25, force 5): the position moves by ``0.1 v`` at the next step and the new velocity is ``0.75 v + 0.5 move``,
    after which coasting adds ``0.4 v'``; so the resting point is ``0.1 v + 0.4 (0.75 v + 0.5 move)``.
    """
    velocity = observation[:2]
    resting = 0.1 * velocity + 0.4 * (0.75 * velocity + 0.5 * MPE_MOVES)
    return int(np.argmin(np.linalg.norm(target - resting, axis=1)))


def geometric_median(points: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Weiszfeld's iterations from the centroid: the point with the smallest summed distance to ``points``."""
    median = points.mean(axis=0)
    for _ in range(iterations):
        distances = np.maximum(np.linalg.norm(points - median, axis=1), 1e-9)
        median = (points / distances[:, None]).sum(axis=0) / (1.0 / distances).sum()
    return median


def mpe_partner(agent: str, agents: list[str]) -> str:
    return next(other for other in agents if other != agent)


class MpeNoComm(Scripted):
    """Drive to the geometric median of the landmarks (the goal is unknown, uniform over them); say nothing."""

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        return {agent: mpe_drive(obs, geometric_median(mpe_landmarks(obs))) for agent, obs in observations.items()}


class MpeOracle(Scripted):
    """Privileged: each agent gets its own goal (from its partner's observation) and drives to it; says nothing."""

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        actions = {}
        for agent, obs in observations.items():
            goal = mpe_told_goal(observations[mpe_partner(agent, list(observations))])
            actions[agent] = mpe_drive(obs, mpe_landmarks(obs)[goal])
        return actions


class MpeEnvChannel(Scripted):
    """Says the partner's goal with mpe2's ``say`` action; drives to the goal heard (the median before hearing)."""

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        actions = {}
        for agent, obs in observations.items():
            heard = obs[11:21]
            target = mpe_landmarks(obs)[int(np.argmax(heard))] if heard.any() else geometric_median(mpe_landmarks(obs))
            actions[agent] = mpe_told_goal(obs) * N_MOVES + mpe_drive(obs, target)
        return actions


# simple_speaker_listener_v4: the speaker observes the goal landmark's colour (3; landmark k's colour plus 0.45, so
# argmax is k) and says one of 3 words (Discrete(3)); the listener observes [self_vel (2), landmark_rel_pos (3 x 2),
# the speaker's word (3, one-hot after the first step)] and moves (Discrete(5), as above). Both are paid minus the
# listener's squared distance to the goal.
def listener_target(listener_obs: np.ndarray) -> np.ndarray:
    """The landmark the speaker's word names, or the landmarks' centroid (least expected squared distance) before."""
    heard = listener_obs[8:11]
    landmarks = mpe_landmarks(listener_obs)
    return landmarks[int(np.argmax(heard))] if heard.any() else landmarks.mean(axis=0)


class SpeakerListenerNoComm(Scripted):
    """The speaker says word 0 whatever the goal; the listener drives to the landmarks' centroid."""

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        actions = {}
        for agent, obs in observations.items():
            actions[agent] = 0 if agent.startswith("speaker") else mpe_drive(obs, mpe_landmarks(obs).mean(axis=0))
        return actions


class SpeakerListenerEnvChannel(Scripted):
    """The speaker names the goal with mpe2's ``say`` action; the listener drives to the landmark it hears."""

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        actions = {}
        for agent, obs in observations.items():
            actions[agent] = int(np.argmax(obs)) if agent.startswith("speaker") else mpe_drive(obs, listener_target(obs))
        return actions


class UniformRandom(Scripted):
    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        return {agent: int(rng.integers(env.action_space(agent).n)) for agent in env.agents}


TJ_REFERENCES: dict[str, Callable[[], Scripted]] = {
    name: functools.partial(TrafficJunctionReference, name) for name in ("informed", "always_gas", "random")
}
GRID_V2_REFERENCES: dict[str, Callable[[], Scripted]] = {
    **{name: functools.partial(GridMeetWindowReference, name) for name in ("informed_memory", "random")},
    "corner": CornerConvention,
}
REFERENCES: dict[str, dict[str, Callable[[], Scripted]]] = {
    "grid_meet_v1-8x8": {name: functools.partial(GridMeetReference, name) for name in ("informed", "centre", "random")},
    "grid_meet_v1-16x16": {name: functools.partial(GridMeetReference, name) for name in ("informed", "centre", "random")},
    "grid_meet_v1-32x32": {name: functools.partial(GridMeetReference, name) for name in ("informed", "centre", "random")},
    **{f"grid_meet_v2-{size}": GRID_V2_REFERENCES for size in ("8x8", "16x16", "32x32")},
    "traffic_junction_v1-easy": TJ_REFERENCES,
    "traffic_junction_v1-medium": TJ_REFERENCES,
    "traffic_junction_v1-hard": TJ_REFERENCES,
    # privileged learners' tasks: the references are those of the tasks they extend
    "traffic_junction_v1-easy-partners": {},
    "grid_meet_v1-8x8-partners": {},
    "grid_meet_v1-16x16-partners": {},
    "simple_reference_v3-partners": {},
    "simple_reference_v3-moves-partners": {},
    "simple_reference_v3-moves": {"no_comm": MpeNoComm, "oracle": MpeOracle, "random": UniformRandom},
    "cleanup": {"random": UniformRandom},
    "simple_reference_v3": {"no_comm": MpeNoComm, "oracle": MpeOracle, "env_channel": MpeEnvChannel, "random": UniformRandom},
    "simple_speaker_listener_v4": {
        "no_comm": SpeakerListenerNoComm,
        "env_channel": SpeakerListenerEnvChannel,
        "random": UniformRandom,
    },
}


def evaluate_reference(job: dict[str, Any]) -> dict[str, Any]:
    """A scripted reference on the seed's evaluation episodes: success and team return."""
    task = job_task(job)
    env = env_fns(task)[1]()
    policy = REFERENCES[job["task"]][job["method"]]()
    rng = np.random.default_rng(eval_seed(job["seed"]))
    start = time.perf_counter()
    successes, returns, differences = [], [], []
    for episode in range(job["eval_episodes"]):
        observations, _ = env.reset(seed=eval_seed(job["seed"]) + episode)
        policy.reset(env)
        previous, last_infos, team_return = None, {}, 0.0
        while env.agents:
            actions = policy.act(env, observations, previous, rng)
            previous = observations
            observations, rewards, _, _, infos = env.step(actions)
            team_return += float(sum(rewards.values()))
            last_infos.update({agent: info for agent, info in infos.items() if info})
        reported = [info.get("success", info.get("is_success")) for info in last_infos.values()]
        reported = [value for value in reported if value is not None]
        if reported:
            successes.append(float(reported[0]))
        differences += [
            info["trajectory_difference"] for info in list(last_infos.values())[:1] if "trajectory_difference" in info
        ]
        returns.append(team_return)
    env.close()
    run = {**job, "kind": "reference", "return": float(np.mean(returns)), "eval_wall_s": round(time.perf_counter() - start, 2)}
    if successes:
        run["success"] = float(np.mean(successes))
    if differences:  # grid_meet: over the successful episodes
        run["trajectory_difference"] = float(np.mean(differences))
    return run
