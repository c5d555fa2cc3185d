"""
Communication benchmark (issue 8): does a learned channel carry information, and does it pay?

    python benchmarks/communication.py                                   # the full benchmark (hours)
    python benchmarks/communication.py --quick                           # a smoke test (minutes; numbers meaningless)
    python benchmarks/communication.py --tasks grid_meet_v1-8x8 --methods fdmarl_paper ia2c --seeds 0 1 2 \\
        --timesteps 300000 --workers 2
    python benchmarks/communication.py --timesteps grid_meet_v1-8x8=500000 simple_reference_v3=1000000
    python benchmarks/communication.py --tasks grid_meet_v1-16x16 --methods fdmarl_paper -params comm_log_std_init:-1.0

Every (task, method, seed) trains one team for the task's budget (``TASKS``; ``--timesteps`` overrides it, for
all tasks with a number or per task with ``TASK=N``), then plays separate evaluation episodes (episode ``i`` of
seed ``s`` is reset with ``EVAL_SEED_OFFSET + 1000 * s + i``, the same episodes for every method):
:func:`sb3_fdmarl.evaluation.channel_values` with the policies' modes (deterministic) and with sampled actions
and messages, each with live, zeroed and shuffled messages on the same episodes. So every run reports success
and team return, deterministic and sampled, the **channel value** (live - zero: presence and content of the
messages) and the **content value** (live - shuffle: each present sender's message replaced by one it sent in
another episode), in success and in return, plus env steps (``team.num_timesteps``, summed over env copies) and
wall / CPU time. The scripted references of each task play the same episodes.

Methods (``METHODS``; a method is a flat dict of settings: ``FDMARL`` arguments such as ``comm_dim`` and
``influence_coef``, policy arguments listed in ``POLICY_OPTIONS`` such as ``comm_mean_gain``, and everything else
``CommA2C`` arguments; they override the task's settings):

- ``fdmarl_paper``: ``comm_dim=8``, ``influence_coef=0.1``, the paper's configuration (the library defaults);
- ``fdmarl_aids``: the same plus the decentralized learning aids of ``LEARNING_AIDS`` (placeholder values, to tune);
- ``fdmarl_noinf``: ``influence_coef=0`` (the channel is trained by the env reward only);
- ``fdmarl_wide``: the paper's configuration with a [128, 128] network (a capacity ablation);
- ``fdmarl_autoencoder``: the paper's configuration plus the message autoencoder (``message_autoencoder_coef=1``:
  each agent's messages also learn to reconstruct its own observation through its own decoder, Lin et al. 2021);
- ``ia2c``: ``comm_dim=0``, independent A2C learners without a channel.

A method whose options this version of the library rejects (e.g. aids not there yet) is skipped when ``--methods``
is not given, and is an error when it is asked for.

Tasks (``TASKS``):

- ``grid_meet_v1-8x8``, ``grid_meet_v1-16x16`` (``distance_reward="potential"``, as the zoo entries); references
  from ``benchmarks/grid_meet_references.py``: ``informed`` (greedy towards the partner's position one step late:
  what a perfect channel allows), ``centre`` (go-to-centre, no messages), ``random``;
- ``traffic_junction_v1-easy`` (vision 0), trained on the arrival curriculum 0.1 -> 0.2 over ``[0.125, 0.625]``
  of training (:class:`~sb3_fdmarl.curriculum.ArrivalCurriculumCallback`), evaluated at ``p_arrive=0.2``;
  references from ``benchmarks/traffic_junction.py``: ``always_gas``, ``random``;
- ``simple_reference_v3`` (mpe2, discrete actions, 25 steps): each agent must reach the landmark its *partner*
  was told. No success flag: the channel and content values are in team return. References (written here):
  ``no_comm`` (each agent drives to the geometric median of the three landmarks, where its expected distance to
  an unknown, uniformly drawn goal is smallest), ``oracle`` (each agent is given its own goal, read from its
  partner's observation, and drives to it from the first step), ``env_channel`` (no privileged data: each agent
  says its partner's goal with mpe2's own discrete ``say`` action and drives to the goal it hears, to the median
  before; what the env's built-in channel allows, which ``ia2c`` can also use), ``random``.

The JSON (``--out``, default ``benchmarks/results/communication.json``) is rewritten after every finished run,
so a killed benchmark keeps what finished; it holds the settings, git commit (and modified tracked files), date,
machine, every run, the summary (mean and std over seeds) and the targets of issue 8 with their check. At the end
the script prints one table per task and an estimate of the default full run's wall time at the measured speeds.
``--save-dir DIR`` keeps every trained team (``FDMARL.save``, as ``DIR/<task>_<method>_seed<seed>/``) for later
analysis, e.g. by ``benchmarks/grid_meet_diagnosis.py``.
``--workers N`` trains in N processes (one torch thread each).
"""

from __future__ import annotations

import argparse
import datetime
import functools
import inspect
import json
import multiprocessing
import sys
import time
import traceback
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from pettingzoo import ParallelEnv

from sb3_fdmarl import FDMARL
from sb3_fdmarl.curriculum import ArrivalCurriculumCallback
from sb3_fdmarl.envs import make
from sb3_fdmarl.evaluation import channel_values

sys.path.insert(0, str(Path(__file__).resolve().parent))
import grid_meet_references  # noqa: E402  (benchmarks/ is not a package)
import provenance  # noqa: E402
import traffic_junction as tj_benchmark  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # zoo, also in spawned workers
from zoo.utils import StoreDict  # noqa: E402

# ---------------------------------------------------------------------------------------------------- methods
PAPER: dict[str, Any] = dict(comm_dim=8, influence_coef=0.1)
# The best of six aid combinations in a one-seed pilot on grid_meet_v1-8x8 at 300k env steps (success, live messages):
# paper 69.3 %, +listening 0.1 & mean gain 1: 59.0 %, +signalling 0.01 & listening 0.1 & gain 1: 59.0 %, +signalling 0.01
# & gain 1: 56.3 %, all four aids: 48.3 %, gain 1 & log-std -1: 42.0 % (independent A2C 70.7 %). None beat the paper's
# configuration there; this benchmark measures the best of them at the full budget and over seeds.
LEARNING_AIDS: dict[str, Any] = dict(
    positive_listening_coef=0.1,  # CommA2C
    comm_mean_gain=1.0,  # policy (POLICY_OPTIONS)
)
METHODS: dict[str, dict[str, Any]] = {
    "fdmarl_paper": dict(PAPER),
    "fdmarl_aids": {**PAPER, **LEARNING_AIDS},
    "fdmarl_noinf": {**PAPER, "influence_coef": 0.0},
    "fdmarl_wide": {**PAPER, "net_arch": [128, 128]},  # capacity ablation: twice the default width
    "fdmarl_autoencoder": {**PAPER, "message_autoencoder_coef": 1.0},  # Lin et al. 2021
    "ia2c": dict(comm_dim=0, influence_coef=0.0),
}
POLICY_OPTIONS = (
    "comm_mean_gain",
    "comm_log_std_init",
    "learn_comm_std",
    "comm_net_arch",
    "moc_net_arch",
    "moc_learning_rate",
    "net_arch",
)
TEAM_OPTIONS = tuple(
    name
    for name in inspect.signature(FDMARL.__init__).parameters
    if name not in ("self", "policy", "env_fn", "_init_setup_model")
)
ENGINE = "stacked"
DEFAULT_POLICY = "MlpCommPolicy"

# ---------------------------------------------------------------------------------------------------- tasks
GRID_AGENT_KWARGS = dict(n_steps=8, learning_rate=7e-4, gamma=0.99, ent_coef=0.01)  # hyperparams/fdmarl.yml
TJ_AGENT_KWARGS = dict(n_steps=10, learning_rate=7e-4, ent_coef=0.01, gamma=0.99, gae_lambda=1.0, vf_coef=0.5)  # as TJ bench
MPE_AGENT_KWARGS = dict(n_steps=5, learning_rate=7e-4, gamma=0.95, ent_coef=0.01)  # hyperparams/fdmarl.yml
TJ_EVAL_RATE = tj_benchmark.LAYOUTS["easy"].p_arrive[1]
EVAL_SEED_OFFSET = 100_000
QUICK = dict(timesteps=2_048, eval_episodes=4, seeds=[0, 1, 2])
DEFAULT_OUTPUT = Path(__file__).parent / "results" / "communication.json"
QUICK_OUTPUT = Path(__file__).parent / "results" / "communication_quick.json"


@dataclass(frozen=True)
class Task:
    """One benchmark task: its envs, training settings and issue 8's target (its references: ``REFERENCES``)."""

    env_id: str
    timesteps: int  # default training budget (env steps summed over env copies)
    agent_kwargs: dict[str, Any]
    metric: str  # the metric of the channel / content value in the table and the targets
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_env_kwargs: dict[str, Any] = field(default_factory=dict)  # on top of env_kwargs
    policy_kwargs: dict[str, Any] = field(default_factory=lambda: dict(net_arch=[64, 64]))
    n_envs: int = 16
    curriculum_fraction: tuple[float, float] | None = None  # ArrivalCurriculumCallback's span
    target: str = ""  # issue 8's target, checked by check_targets


TASKS: dict[str, Task] = {
    "grid_meet_v1-8x8": Task(
        "grid_meet_v1-8x8",
        timesteps=1_000_000,  # 5x the zoo entry's 200k (at which v0 showed no channel use)
        agent_kwargs=GRID_AGENT_KWARGS,
        metric="success",
        env_kwargs=dict(distance_reward="potential"),
        target="FD-MARL success >= 90 % of informed's, content value >= 30 points, >= 20 points above ia2c and centre",
    ),
    "grid_meet_v1-16x16": Task(
        "grid_meet_v1-16x16",
        timesteps=3_000_000,  # 3x the zoo entry's 1M: a 4x larger grid
        agent_kwargs=GRID_AGENT_KWARGS,
        metric="success",
        env_kwargs=dict(distance_reward="potential"),
        target="FD-MARL success >= 90 % of informed's, content value >= 30 points, >= 20 points above ia2c and centre",
    ),
    "traffic_junction_v1-easy": Task(
        "traffic_junction_v1-easy",
        timesteps=1_500_000,  # issue 8's measurements (FD-MARL 83-90 %, ia2c 80-87.5 % on v0); IC3Net: ~160M
        agent_kwargs=TJ_AGENT_KWARGS,
        metric="success",
        env_kwargs=dict(vision=0),
        eval_env_kwargs=dict(p_arrive=(TJ_EVAL_RATE, TJ_EVAL_RATE)),
        curriculum_fraction=tj_benchmark.CURRICULUM_FRACTION,
        target="FD-MARL success >= 93 % (paper 92.7), >= 10 points above ia2c, content value >= 15 points",
    ),
    "simple_reference_v3": Task(
        "simple_reference_v3",
        timesteps=2_000_000,  # the zoo entry's budget (at 200k and 1M both learners scored as no_comm)
        agent_kwargs=MPE_AGENT_KWARGS,
        metric="episode_return",
        target="FD-MARL return above ia2c's, content value (return) > 0",
    ),
}


# ---------------------------------------------------------------------------------------------------- references
Observations = dict[str, np.ndarray]


class Scripted:
    """A scripted team: ``reset`` at the start of each episode, then ``act`` on every step."""

    def reset(self, env: ParallelEnv) -> None:
        pass

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        raise NotImplementedError


class GridMeetReference(Scripted):
    """One of ``benchmarks/grid_meet_references.py``'s policies."""

    def __init__(self, name: str):
        self.reference = grid_meet_references.REFERENCES[name]()

    def reset(self, env: ParallelEnv) -> None:
        self.reference.reset(env.unwrapped.size)

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        return self.reference.act(env.unwrapped, observations, previous, rng)


class TrafficJunctionReference(Scripted):
    """One of ``benchmarks/traffic_junction.py``'s policies (they ignore observations)."""

    def __init__(self, name: str):
        self.policy = tj_benchmark.REFERENCES[name]

    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        return self.policy(env, rng)


# simple_reference_v3: observation [self_vel (2), landmark_rel_pos (3 x 2), partner's goal colour (3), partner's
# say (10)]; discrete action = say * 5 + move, move 0: none, 1: -x, 2: +x, 3: -y, 4: +y (mpe2 simple_env). Landmark k
# has colour 0.75 on channel k and 0.25 elsewhere, so argmax(colour) is the landmark's index. Agent i's reward is the
# distance of its *partner* to the landmark told to i: agent i's own goal is in its partner's observation.
MPE_MOVES = np.array([[0.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
MPE_N_MOVES = 5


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
            actions[agent] = mpe_told_goal(obs) * MPE_N_MOVES + mpe_drive(obs, target)
        return actions


class UniformRandom(Scripted):
    def act(self, env: ParallelEnv, observations: Observations, previous: Observations | None, rng) -> dict[str, int]:
        return {agent: int(rng.integers(env.action_space(agent).n)) for agent in env.agents}


REFERENCES: dict[str, dict[str, Callable[[], Scripted]]] = {
    "grid_meet_v1-8x8": {name: functools.partial(GridMeetReference, name) for name in ("informed", "centre", "random")},
    "grid_meet_v1-16x16": {name: functools.partial(GridMeetReference, name) for name in ("informed", "centre", "random")},
    "traffic_junction_v1-easy": {name: functools.partial(TrafficJunctionReference, name) for name in ("always_gas", "random")},
    "simple_reference_v3": {"no_comm": MpeNoComm, "oracle": MpeOracle, "env_channel": MpeEnvChannel, "random": UniformRandom},
}


# ---------------------------------------------------------------------------------------------------- runs
def env_fns(task: Task) -> tuple[Callable[[], ParallelEnv], Callable[[], ParallelEnv]]:
    """Training env and evaluation env of a task."""
    train = functools.partial(make, task.env_id, **task.env_kwargs)
    evaluation = functools.partial(make, task.env_id, **{**task.env_kwargs, **task.eval_env_kwargs})
    return train, evaluation


def eval_seed(seed: int) -> int:
    return EVAL_SEED_OFFSET + 1000 * seed


def split_settings(settings: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """A method's flat settings as (FDMARL kwargs, CommA2C kwargs, policy kwargs)."""
    team, agent, policy = {}, {}, {}
    for name, value in settings.items():
        if name in ("agent_kwargs", "policy_kwargs"):
            (agent if name == "agent_kwargs" else policy).update(value)
        elif name in POLICY_OPTIONS:
            policy[name] = value
        elif name in TEAM_OPTIONS:
            team[name] = value
        else:
            agent[name] = value
    return team, agent, policy


def build_team(
    task: Task,
    method: str,
    seed: int,
    env_fn: Callable[[], ParallelEnv],
    n_envs: int | None = None,
    overrides: dict[str, Any] | None = None,
) -> FDMARL:
    """
    The method's team for ``task``; ``overrides`` (``-params``) replace the method's settings of the same name
    (``policy:LstmCommPolicy`` replaces the policy, ``DEFAULT_POLICY`` otherwise).
    """
    settings = {**METHODS[method], **(overrides or {})}
    policy = settings.pop("policy", DEFAULT_POLICY)
    team_kwargs, agent_kwargs, policy_kwargs = split_settings(settings)
    return FDMARL(
        policy,
        env_fn,
        **{
            "n_envs": task.n_envs if n_envs is None else n_envs,
            "seed": seed,
            "engine": ENGINE,
            **team_kwargs,
            "policy_kwargs": {**task.policy_kwargs, **policy_kwargs},
            "agent_kwargs": {**task.agent_kwargs, **agent_kwargs},
        },
    )


def method_problem(method: str) -> str | None:
    """Why this library version cannot build ``method`` (``None`` when it can): a tiny team is built to find out."""
    task = TASKS["grid_meet_v1-8x8"]
    try:
        build_team(task, method, 0, env_fns(task)[0], n_envs=1)
    except (TypeError, ValueError) as error:
        return f"{type(error).__name__}: {error}"
    return None


def channel_summary(result: dict[str, Any]) -> dict[str, dict[str, float] | None]:
    """Success and team return with live / zero / shuffled messages, and their channel and content values."""
    out: dict[str, dict[str, float] | None] = {}
    for name in ("success", "return"):
        values = {}
        for mode, evaluation in result["evaluations"].items():
            if name == "return":
                values[mode] = evaluation["episode_return"]["mean"]
            elif "success" in evaluation["metrics"]:
                values[mode] = evaluation["metrics"]["success"]["mean"]
        if len(values) < 3:
            out[name] = None
            continue
        out[name] = {
            **values,
            "channel_value": values["live"] - values["zero"],
            "content_value": values["live"] - values["shuffle"],
        }
    return out


def train_and_evaluate(job: dict[str, Any]) -> dict[str, Any]:
    """Train one team for the job's budget, then evaluate it on the seed's evaluation episodes."""
    th.set_num_threads(1)
    task = TASKS[job["task"]]
    train_env, eval_env = env_fns(task)
    team = build_team(task, job["method"], job["seed"], train_env, overrides=job.get("overrides"))
    callback = None
    if task.curriculum_fraction is not None:
        callback = ArrivalCurriculumCallback(curriculum_fraction=task.curriculum_fraction)
    start, start_cpu = time.perf_counter(), time.process_time()
    team.learn(job["timesteps"], callback=callback)
    train_wall, train_cpu = time.perf_counter() - start, time.process_time() - start_cpu
    run: dict[str, Any] = {
        **job,
        "kind": "learner",
        "env_steps": team.num_timesteps,
        "train_wall_s": round(train_wall, 2),
        "train_cpu_s": round(train_cpu, 2),
        "env_steps_per_s": team.num_timesteps / train_wall,
    }
    if job.get("save_dir") is not None:
        run["saved_team"] = str(Path(job["save_dir"]) / f"{job['task']}_{job['method']}_seed{job['seed']}")
        team.save(run["saved_team"])
    if task.curriculum_fraction is not None:
        run["final_training_arrival_rate"] = float(team.envs[0].unwrapped.arrival_rate)
    start = time.perf_counter()
    channel: dict[str, Any] = {}
    for mode, deterministic in (("deterministic", True), ("sampled", False)):
        result = channel_values(
            team, eval_env, n_episodes=job["eval_episodes"], metric="episode_return", deterministic=deterministic,
            seed=eval_seed(job["seed"]),
        )  # fmt: skip
        channel[mode] = channel_summary(result)
        if result["evaluations"]["shuffle"].get("n_unshuffled"):
            channel[mode]["n_unshuffled"] = result["evaluations"]["shuffle"]["n_unshuffled"]
    run["eval_wall_s"] = round(time.perf_counter() - start, 2)
    run["channel"] = channel
    metric = "return" if task.metric == "episode_return" else task.metric
    for mode, suffix in (("deterministic", ""), ("sampled", "_sampled")):
        for name in ("success", "return"):
            if channel[mode][name] is not None:
                run[name + suffix] = channel[mode][name]["live"]
        if channel[mode][metric] is not None:
            run["channel_value" + suffix] = channel[mode][metric]["channel_value"]
            run["content_value" + suffix] = channel[mode][metric]["content_value"]
    return run


def evaluate_reference(job: dict[str, Any]) -> dict[str, Any]:
    """A scripted reference on the seed's evaluation episodes: success and team return."""
    task = TASKS[job["task"]]
    env = env_fns(task)[1]()
    policy = REFERENCES[job["task"]][job["method"]]()
    rng = np.random.default_rng(eval_seed(job["seed"]))
    start = time.perf_counter()
    successes, returns = [], []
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
        returns.append(team_return)
    env.close()
    run = {**job, "kind": "reference", "return": float(np.mean(returns)), "eval_wall_s": round(time.perf_counter() - start, 2)}
    if successes:
        run["success"] = float(np.mean(successes))
    return run


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    th.set_num_threads(1)
    return evaluate_reference(job) if job["kind"] == "reference" else train_and_evaluate(job)


# ---------------------------------------------------------------------------------------------------- report
SUMMARY_KEYS = (
    "success",
    "success_sampled",
    "return",
    "return_sampled",
    "channel_value",
    "content_value",
    "channel_value_sampled",
    "content_value_sampled",
    "env_steps",
    "train_wall_s",
    "train_cpu_s",
    "env_steps_per_s",
    "eval_wall_s",
)


def summarize(runs: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """Mean and std over seeds of every number in ``SUMMARY_KEYS``, per task and method."""
    summary: dict[str, dict[str, dict[str, Any]]] = {}
    for task_id in TASKS:  # references in REFERENCES' order, then methods in METHODS' order
        names = [*REFERENCES[task_id], *METHODS]
        for name in names:
            kinds = [run["kind"] for run in runs if run["task"] == task_id and run["method"] == name]
            if kinds:
                summary.setdefault(task_id, {})[name] = {"kind": kinds[0], "seeds": []}
    for task, methods in summary.items():
        for method, row in methods.items():
            group = [run for run in runs if run["task"] == task and run["method"] == method]
            row["seeds"] = sorted(run["seed"] for run in group)
            for key in SUMMARY_KEYS:
                values = [run[key] for run in group if run.get(key) is not None]
                if values:
                    row[key] = {"mean": float(np.mean(values)), "std": float(np.std(values)), "n": len(values)}
    return summary


def _mean(row: dict[str, Any] | None, key: str) -> float | None:
    return None if row is None or key not in row else row[key]["mean"]


def check_targets(task_id: str, rows: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Issue 8's targets for every FD-MARL method of a task (deterministic evaluation): {method: {criterion: ok}}."""
    checks: dict[str, dict[str, Any]] = {}
    ia2c = _mean(rows.get("ia2c"), "success" if TASKS[task_id].metric == "success" else "return")
    for method, row in rows.items():
        if row["kind"] != "learner" or METHODS.get(method, {}).get("comm_dim", PAPER["comm_dim"]) == 0:
            continue
        success, content = _mean(row, "success"), _mean(row, "content_value")
        criteria: dict[str, tuple[float | None, float | None]] = {}  # name: (value, threshold)
        if task_id.startswith("grid_meet_v1"):
            informed, centre = _mean(rows.get("informed"), "success"), _mean(rows.get("centre"), "success")
            criteria["success >= 0.9 informed"] = (success, None if informed is None else 0.9 * informed)
            criteria["content >= 30 pts"] = (content, 0.30)
            criteria["ia2c + 20 pts"] = (success, None if ia2c is None else ia2c + 0.20)
            criteria["centre + 20 pts"] = (success, None if centre is None else centre + 0.20)
        elif task_id.startswith("traffic_junction"):
            criteria["success >= 93 %"] = (success, 0.93)
            criteria["ia2c + 10 pts"] = (success, None if ia2c is None else ia2c + 0.10)
            criteria["content >= 15 pts"] = (content, 0.15)
        else:
            criteria["return > ia2c"] = (_mean(row, "return"), None if ia2c is None else ia2c + 1e-9)
            criteria["content > 0"] = (content, 1e-9)
        checks[method] = {
            name: {
                "value": value,
                "threshold": threshold,
                "met": None if value is None or threshold is None else value >= threshold,
            }
            for name, (value, threshold) in criteria.items()
        }
    return checks


def _cell(row: dict[str, Any], key: str, scale: float, fmt: str) -> str:
    if key not in row:
        return "-"
    return f"{scale * row[key]['mean']:{fmt}} ± {scale * row[key]['std']:{fmt}}"


def print_tables(report: dict[str, Any]) -> None:
    for task_id, rows in report["summary"].items():
        task = TASKS[task_id]
        on_success = task.metric == "success"
        unit, scale = ("pts", 100.0) if on_success else ("return", 1.0)
        settings = report["settings"]["tasks"][task_id]
        print(
            f"\n{task_id}: {settings['timesteps']} env steps, {report['settings']['eval_episodes']} evaluation episodes "
            f"per seed; channel / content values in {'success points' if on_success else 'team return'}, deterministic"
        )
        print(f"target (issue 8): {task.target}")
        columns = [
            ("success", "success %", 100.0, ".1f"),
            ("success_sampled", "sampled %", 100.0, ".1f"),
            ("channel_value", f"channel {unit}", scale, ".1f" if on_success else ".2f"),
            ("content_value", f"content {unit}", scale, ".1f" if on_success else ".2f"),
            ("return", "return", 1.0, ".2f"),
            ("env_steps", "env steps", 1.0, ".0f"),
            ("train_wall_s", "train s", 1.0, ".0f"),
        ]
        header = f"{'method':<13} {'seeds':>5}" + "".join(f"{title:>17}" for _, title, _, _ in columns) + "  targets"
        print(header)
        print("-" * len(header))
        checks = report["targets"].get(task_id, {})
        for method, row in rows.items():
            met = checks.get(method)
            verdict = "" if met is None else "  " + ", ".join(f"{name}: {_verdict(c['met'])}" for name, c in met.items())
            cells = "".join(f"{_cell(row, key, s, fmt):>17}" for key, _, s, fmt in columns)
            print(f"{method:<13} {len(row['seeds']):>5}{cells}{verdict}")


def _verdict(met: bool | None) -> str:
    return "n/a" if met is None else ("yes" if met else "NO")


def estimate_full_run(runs: list[dict[str, Any]], workers: int, eval_episodes: int, n_seeds: int = 3) -> dict[str, Any]:
    """
    Wall time of the default full run (every task and method, ``n_seeds`` seeds, the default budgets) at the speeds
    measured here: per job, training at the measured env steps per second of wall time (``"wall"``: with this run's
    load on the machine) or of CPU time (``"cpu"``: on free cores), plus evaluation at the measured seconds per
    episode; the sum over jobs divided by ``workers``. Short runs measure set-up and early-training speed.
    """
    estimate: dict[str, Any] = {"n_seeds": n_seeds, "eval_episodes": eval_episodes, "workers": workers}
    for clock, seconds in (("wall", "train_wall_s"), ("cpu", "train_cpu_s")):
        per_task: dict[str, float] = {}
        for task_id, task in TASKS.items():
            total = 0.0
            for method in METHODS:
                group = [r for r in runs if r["task"] == task_id and r["method"] == method and r["kind"] == "learner"]
                if not group:
                    continue
                speed = float(np.mean([r["env_steps"] / max(r[seconds], 1e-3) for r in group]))
                eval_per_episode = float(np.mean([r["eval_wall_s"] / r["eval_episodes"] for r in group]))
                total += n_seeds * (task.timesteps / speed + eval_per_episode * eval_episodes)
            if total:
                per_task[task_id] = round(total)
        estimate[clock] = {"job_s_per_task": per_task, "wall_s": round(sum(per_task.values()) / workers)}
    return estimate


def parse_timesteps(values: list[str] | None, tasks: list[str], quick: bool) -> dict[str, int]:
    budgets = {task: (QUICK["timesteps"] if quick else TASKS[task].timesteps) for task in tasks}
    for value in values or []:
        name, _, number = value.rpartition("=")
        if not number.isdigit() or int(number) < 1:
            raise SystemExit(f"--timesteps {value!r}: expected a positive integer N or TASK=N")
        if name and name not in tasks:
            raise SystemExit(f"--timesteps {value!r}: {name!r} is not among the selected tasks {tasks}")
        for task in [name] if name else tasks:
            budgets[task] = int(number)
    return budgets


def resolve_methods(requested: list[str] | None) -> tuple[list[str], dict[str, str]]:
    """The methods to train and those skipped (with why): unbuildable methods are skipped unless asked for."""
    names = requested or list(METHODS)
    problems = {name: problem for name in names if (problem := method_problem(name))}
    if requested and problems:
        lines = "\n".join(f"  {name} {METHODS[name]}: {problem}" for name, problem in problems.items())
        raise SystemExit(f"these methods' options are rejected by this version of sb3_fdmarl (CommA2C / policy):\n{lines}")
    return [name for name in names if name not in problems], problems


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", choices=list(TASKS), default=list(TASKS))
    parser.add_argument("--methods", nargs="+", choices=list(METHODS), default=None, help="default: all buildable ones")
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="training seeds (default 0 1 2)")
    parser.add_argument("--timesteps", nargs="+", default=None, metavar="N|TASK=N", help="training budget (env steps)")
    parser.add_argument("--eval-episodes", type=int, default=None, help="evaluation episodes per run and mode (200)")
    parser.add_argument("--workers", type=int, default=2, help="training processes at once (one torch thread each)")
    parser.add_argument("--references", action=argparse.BooleanOptionalAction, default=True, help="scripted references")
    parser.add_argument("--out", type=Path, default=None, help=f"JSON file (default {DEFAULT_OUTPUT.name})")
    parser.add_argument("--quick", action="store_true", help=f"smoke test: {QUICK} unless given")
    parser.add_argument(
        "--save-dir", type=Path, default=None, help="save each trained team there, as <task>_<method>_seed<seed>/"
    )
    parser.add_argument(
        "-params",
        "--hyperparams",
        nargs="+",
        action=StoreDict,
        default={},
        help="override every learning method's settings (FDMARL, CommA2C or policy options): k:v ...",
    )
    args = parser.parse_args()
    th.set_num_threads(1)
    seeds = args.seeds if args.seeds is not None else (QUICK["seeds"] if args.quick else [0, 1, 2])
    eval_episodes = args.eval_episodes or (QUICK["eval_episodes"] if args.quick else 200)
    if eval_episodes < 2:
        raise SystemExit("--eval-episodes must be >= 2 (the shuffle draws messages from other episodes)")
    out = args.out or (QUICK_OUTPUT if args.quick else DEFAULT_OUTPUT)
    budgets = parse_timesteps(args.timesteps, args.tasks, args.quick)
    methods, skipped = resolve_methods(args.methods)
    for name, problem in skipped.items():
        print(f"skipping {name}: {problem}", flush=True)

    jobs = []
    for seed in seeds:  # seed-major: a killed benchmark keeps whole comparisons
        for task_id in args.tasks:
            common = dict(task=task_id, seed=seed, eval_episodes=eval_episodes)
            if args.references:
                jobs += [dict(common, kind="reference", method=name) for name in REFERENCES[task_id]]
            jobs += [
                dict(
                    common,
                    kind="learner",
                    method=name,
                    timesteps=budgets[task_id],
                    overrides=args.hyperparams,
                    save_dir=None if args.save_dir is None else str(args.save_dir),
                )
                for name in methods
            ]
    report: dict[str, Any] = {
        "benchmark": "communication",
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "commit": provenance.git_commit(),  # the code that runs: read before training
        "modified_tracked_files": provenance.git("status", "--porcelain", "--untracked-files=no").splitlines(),
        "machine": provenance.machine_info(torch_threads_per_worker=1),
        "command": " ".join(sys.argv),
        "settings": {
            "quick": args.quick,
            "seeds": seeds,
            "eval_episodes": eval_episodes,
            "eval_seeds": f"{EVAL_SEED_OFFSET} + 1000 * seed + episode",
            "workers": args.workers,
            "engine": f"{ENGINE} (agents it cannot stack, e.g. LstmCommPolicy, run on the loop engine)",
            "policy": args.hyperparams.get("policy", DEFAULT_POLICY),
            "methods": {name: {**METHODS[name], **args.hyperparams} for name in methods},
            "overrides": args.hyperparams,
            "skipped_methods": skipped,
            "learning_aids": LEARNING_AIDS,
            "tasks": {
                task_id: {
                    **asdict(TASKS[task_id]),
                    "timesteps": budgets[task_id],
                    "default_timesteps": TASKS[task_id].timesteps,
                    "references": list(REFERENCES[task_id]),
                }
                for task_id in args.tasks
            },
        },
        "runs": [],
        "failed": [],
    }
    out.parent.mkdir(parents=True, exist_ok=True)

    def write() -> None:
        report["summary"] = summarize(report["runs"])
        report["targets"] = {task: check_targets(task, rows) for task, rows in report["summary"].items()}
        report["total_wall_s"] = round(time.perf_counter() - start)
        out.write_text(json.dumps(report, indent=2) + "\n")

    start = time.perf_counter()
    print(f"{len(jobs)} jobs ({sum(j['kind'] == 'learner' for j in jobs)} trainings) on {args.workers} worker(s)", flush=True)
    with ProcessPoolExecutor(max_workers=args.workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        pending: dict[Future, dict[str, Any]] = {pool.submit(run_job, job): job for job in jobs}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                job = pending.pop(future)
                label = f"{job['task']} {job['method']} seed {job['seed']}"
                try:
                    run = future.result()
                except Exception as error:  # keep going: one broken run must not lose the others
                    report["failed"].append({**job, "error": repr(error), "traceback": traceback.format_exc()})
                    print(f"FAILED {label}: {error!r}", flush=True)
                    write()
                    continue
                report["runs"].append(run)
                success = f"success {run['success']:.3f}" if "success" in run else ""
                extra = (
                    f" content {run.get('content_value', float('nan')):+.3f}, {run['env_steps']} env steps in "
                    f"{run['train_wall_s']:.0f} s ({run['env_steps_per_s']:.0f}/s), eval {run['eval_wall_s']:.0f} s"
                    if run["kind"] == "learner"
                    else ""
                )
                print(f"{label}: {success} return {run['return']:.2f}{extra}", flush=True)
                write()
    report["full_run_estimate"] = estimate_full_run(report["runs"], workers=2, eval_episodes=200)
    write()
    print_tables(report)
    estimate = report["full_run_estimate"]
    print(
        f"\nestimated wall time of the default full run (3 seeds, every task and method, default budgets, 200 evaluation "
        f"episodes, 2 workers) at the speeds measured here: {estimate['wall']['wall_s'] / 3600:.1f} h at this run's "
        f"wall-clock speeds, {estimate['cpu']['wall_s'] / 3600:.1f} h at its CPU-time speeds (free cores); "
        f"job-seconds per task (wall): {estimate['wall']['job_s_per_task']}"
    )
    print(f"wrote {out}")
    if report["failed"]:
        raise SystemExit(f"{len(report['failed'])} run(s) failed; see 'failed' in {out}")


if __name__ == "__main__":
    main()
