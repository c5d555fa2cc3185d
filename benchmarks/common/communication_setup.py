"""
What ``benchmarks.runners.communication`` runs: the methods (flat settings dicts), the tasks (envs, training settings,
issue 8's targets) and how a method's settings become an ``FDMARL`` team for a task.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import BaseParallelWrapper

from benchmarks.common import RESULTS_DIR
from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs import make
from sb3_fdmarl.envs.traffic_junction_v0 import LAYOUTS
from zoo.hyperparams import policy_kwargs_value, to_value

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
# The names of the zoo's algos (zoo/algos.py) name the same methods here; results written before 2026-12-24 call the
# paper's method fdmarl_paper (LEGACY_METHOD_NAMES).
GROUNDED: dict[str, Any] = {
    **PAPER,
    "comm_dim": 16,
    "learn_comm_std": False,
    "comm_log_std_init": -3.0,
    "comm_coef": 0.0,
    "message_autoencoder_coef": 1.0,
    "message_sees_inbox": False,
}
METHODS: dict[str, dict[str, Any]] = {
    "fdmarl": dict(PAPER),
    "fdmarl_aids": {**PAPER, **LEARNING_AIDS},
    "fdmarl_noinf": {**PAPER, "influence_coef": 0.0},
    "fdmarl_wide": {**PAPER, "net_arch": [128, 128]},  # capacity ablation: twice the default width
    "fdmarl_autoencoder": {**PAPER, "message_autoencoder_coef": 1.0},  # Lin et al. 2021
    "fdmarl_fixed_noise": {**PAPER, "learn_comm_std": False},  # message std fixed at 1 (DIAL's fixed channel noise)
    # the traffic_junction_v1-easy zoo entry: fixed std, signalling, listening, messages from the sender's own view only
    "fdmarl_no_relay": {
        **PAPER,
        "learn_comm_std": False,
        "positive_signalling_coef": 0.1,
        "positive_listening_coef": 0.1,
        "message_sees_inbox": False,
    },
    # the zoo's fdmarl_grounded: messages grounded in the sender's own view, sent almost noise-free; the message
    # autoencoder alone trains the message head (comm_coef 0: no influence reward, nothing estimated)
    "fdmarl_grounded": dict(GROUNDED),
    # the zoo's fdmarl_grounded_influence: the grounded channel plus a message policy gradient on the action influence
    # alone (sb3_fdmarl.action_influence; r_env_weight 0: with the env reward in the comm reward, the policy gradient's
    # noise drowns the autoencoder, benchmarks.runners.gradient_split)
    "fdmarl_grounded_influence": {
        **GROUNDED,
        "comm_coef": 0.1,
        "r_env_weight": 0.0,
        "influence_target": "action",
        "influence_coef": 1.0,
    },
    "ia2c": dict(comm_dim=0, influence_coef=0.0),
}
LEGACY_METHOD_NAMES = {"fdmarl_paper": "fdmarl"}
"""Method names of result files written before the zoo's algos and these methods had one name each."""
POLICY_OPTIONS = (
    "comm_mean_gain",
    "comm_log_std_init",
    "learn_comm_std",
    "message_sees_inbox",
    "comm_net_arch",
    "moc_net_arch",
    "moc_learning_rate",
    "message_decoder_target",
    "action_factors",
    "net_arch",
)
TEAM_OPTIONS = tuple(
    name
    for name in inspect.signature(FDMARL.__init__).parameters
    if name not in ("self", "policy", "env_fn", "_init_setup_model")
)
SCHEDULES = ("learning_rate",)
"""CommA2C options that take the zoo's ``lin_<x>`` schedule strings (``-params learning_rate:lin_7e-4``)."""
ENGINE = "stacked"
DEFAULT_POLICY = "MlpCommPolicy"

# ---------------------------------------------------------------------------------------------------- tasks
GRID_AGENT_KWARGS = dict(n_steps=8, learning_rate=7e-4, gamma=0.99, ent_coef=0.01)  # hyperparams/fdmarl.yml
TJ_AGENT_KWARGS = dict(n_steps=10, learning_rate=7e-4, ent_coef=0.01, gamma=0.99, gae_lambda=1.0, vf_coef=0.5)  # as TJ bench
MPE_AGENT_KWARGS = dict(n_steps=5, learning_rate=7e-4, gamma=0.95, ent_coef=0.01)  # hyperparams/fdmarl.yml
CURRICULUM_FRACTION = (0.125, 0.625)
"""Share of training over which every Traffic Junction benchmark (and zoo entry) raises the arrival rate."""
TJ_EVAL_RATE = LAYOUTS["easy"].p_arrive[1]
TJ_MEDIUM_EVAL_RATE = LAYOUTS["medium"].p_arrive[1]
TJ_HARD_EVAL_RATE = LAYOUTS["hard"].p_arrive[1]
EVAL_SEED_OFFSET = 100_000
QUICK = dict(timesteps=2_048, eval_episodes=4, seeds=[0, 1, 2])
DEFAULT_OUTPUT = RESULTS_DIR / "communication.json"
QUICK_OUTPUT = RESULTS_DIR / "communication_quick.json"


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
    partner_observations: bool = False  # privileged: PartnerObservations on both envs (not in the default run)
    policy: str = DEFAULT_POLICY  # a method's or -params' ``policy`` replaces it


GRID_TASK: dict[str, Any] = dict(  # both grid_meet_v1 tasks, as the zoo entries
    agent_kwargs=GRID_AGENT_KWARGS,
    metric="success",
    env_kwargs=dict(distance_reward="potential"),
    target="FD-MARL success >= 90 % of informed's, content value >= 30 points, >= 20 points above ia2c and centre",
)
GRID_V2_TASK: dict[str, Any] = dict(  # the paper's protocol (issue 50): the 3x3 window only, LSTMs over 4 steps
    agent_kwargs=GRID_AGENT_KWARGS,
    metric="success",
    policy="LstmCommPolicy",
    target="no target of issue 8; the paper's Table V (issue 50)",
)
TJ_TASK: dict[str, Any] = dict(  # both Traffic Junction tasks: vision 0, trained on the arrival curriculum
    agent_kwargs=TJ_AGENT_KWARGS,
    metric="success",
    env_kwargs=dict(vision=0),
    curriculum_fraction=CURRICULUM_FRACTION,
)
TASKS: dict[str, Task] = {
    "grid_meet_v1-8x8": Task(
        "grid_meet_v1-8x8",
        timesteps=1_000_000,  # the zoo entry trains 300k (where issue 8's targets were met, README); 1M for the curves
        **GRID_TASK,
    ),
    "grid_meet_v1-16x16": Task(
        "grid_meet_v1-16x16",
        timesteps=3_000_000,  # 3x the zoo entry's 1M: a 4x larger grid
        **GRID_TASK,
    ),
    # not one of issue 8's tasks: the largest layout, to choose its zoo entry's channel
    "grid_meet_v1-32x32": Task(
        "grid_meet_v1-32x32",
        timesteps=2_000_000,  # the zoo entry's budget
        **dict(GRID_TASK, target="no target of issue 8; FD-MARL success above ia2c's, content value > 0"),
    ),
    # the paper's Table V (issue 50): grid_meet_v2 without distance reward, both agents rewarded; --env-kwargs
    # distance_reward:True and rewarded_agents:alpha give the other settings
    **{
        f"grid_meet_v2-{size}x{size}": Task(f"grid_meet_v2-{size}x{size}", timesteps=timesteps, **GRID_V2_TASK)
        for size, timesteps in ((8, 1_000_000), (16, 2_000_000), (32, 3_000_000))
    },
    "traffic_junction_v1-easy": Task(
        "traffic_junction_v1-easy",
        timesteps=1_500_000,  # issue 8's measurements (FD-MARL 83-90 %, ia2c 80-87.5 % on v0); IC3Net: ~160M
        eval_env_kwargs=dict(p_arrive=(TJ_EVAL_RATE, TJ_EVAL_RATE)),
        **TJ_TASK,
        target="FD-MARL success >= 93 % (paper 92.7), >= 10 points above ia2c, content value >= 15 points",
    ),
    # not one of issue 8's tasks: 10 car slots on two crossing two-way roads (14x14), curriculum 0.02 -> 0.05
    "traffic_junction_v1-medium": Task(
        "traffic_junction_v1-medium",
        timesteps=2_000_000,
        eval_env_kwargs=dict(p_arrive=(TJ_MEDIUM_EVAL_RATE, TJ_MEDIUM_EVAL_RATE)),
        **TJ_TASK,
        target="no target of issue 8; FD-MARL success above ia2c's, content value > 0",
    ),
    # the paper's Table II (issue 49): 20 car slots on two by two crossing two-way roads (18x18), curriculum 0.03 -> 0.05
    "traffic_junction_v1-hard": Task(
        "traffic_junction_v1-hard",
        timesteps=2_000_000,
        eval_env_kwargs=dict(p_arrive=(TJ_HARD_EVAL_RATE, TJ_HARD_EVAL_RATE)),
        **TJ_TASK,
        target="no target of issue 8; FD-MARL success above ia2c's, content value > 0",
    ),
    "simple_reference_v3": Task(
        "simple_reference_v3",
        timesteps=2_000_000,  # the zoo entry's budget (at 200k and 1M both learners scored as no_comm)
        agent_kwargs=MPE_AGENT_KWARGS,
        metric="episode_return",
        target="FD-MARL return above ia2c's, content value (return) > 0",
    ),
    # the same task, each agent choosing one of the 5 moves instead of one of 50 (move, say) pairs: learners talk
    # through their own channel only (sb3_fdmarl.envs.mpe_moves); mpe2's global reward alone, as the zoo entry (the
    # team return is the same sum for any local_ratio)
    "simple_reference_v3-moves": Task(
        "simple_reference_v3-moves",
        timesteps=2_000_000,
        agent_kwargs=MPE_AGENT_KWARGS,
        metric="episode_return",
        env_kwargs=dict(local_ratio=0.0),
        target="FD-MARL return above ia2c's (with the env's say channel: simple_reference_v3), content value > 0",
    ),
    # the paper's Fig. 10 (issue 50): 5 agents, the collective reward (the team return), the zoo entries' settings
    "cleanup": Task(
        "cleanup",
        timesteps=2_000_000,  # what fits this machine (the zoo entry's 50M would take about a day per run)
        agent_kwargs=dict(n_steps=20, learning_rate=1e-4, gamma=0.99, ent_coef=0.001),
        metric="episode_return",
        policy_kwargs=dict(features_extractor_class="SmallCnnExtractor", net_arch=[]),  # by name, as in the zoo's YAML
        n_envs=8,
        target="no target of issue 8; the paper's Fig. 10: collective reward above ia2c's",
    ),
    # not one of issue 8's tasks: mpe2's classic task that needs a channel (only the speaker sees the goal)
    "simple_speaker_listener_v4": Task(
        "simple_speaker_listener_v4",
        timesteps=1_000_000,  # the zoo entry's budget
        agent_kwargs=MPE_AGENT_KWARGS,
        metric="episode_return",
        target="no target of issue 8; FD-MARL return above ia2c's, content value (return) > 0",
    ),
}


# Privileged (centralized) references: every agent also observes every other agent's current observation. On Traffic
# Junction that is what a noise-free message of the sender's observation and action, heard one step late, tells (it
# also shows a car that has just arrived, which has sent nothing yet).
# On grid_meet it tells the partner's cell and window, on simple_reference the goal the partner was told (and the
# partner's view), without delay: what a learner could reach with a perfect channel.
for _name in (
    "traffic_junction_v1-easy",
    "grid_meet_v1-8x8",
    "grid_meet_v1-16x16",
    "simple_reference_v3",
    "simple_reference_v3-moves",
):
    TASKS[f"{_name}-partners"] = replace(
        TASKS[_name],
        target="privileged reference (partners' observations in every agent's input), no target",
        partner_observations=True,
    )
DEFAULT_TASKS = [name for name, task in TASKS.items() if not task.partner_observations]


class PartnerObservations(BaseParallelWrapper):
    """
    A privileged (centralized) input, for references only: each agent observes its own observation followed by every
    other agent's observation of the same step, in ``possible_agents`` order (zeros for an agent the env does not
    report). All agents' observation spaces must be the same Box.

    :param env: the parallel env
    """

    def __init__(self, env: ParallelEnv):
        super().__init__(env)
        own = env.observation_space(env.possible_agents[0])
        n = len(env.possible_agents)
        self._zeros = np.zeros(own.shape, dtype=own.dtype)
        self.observation_spaces = {
            agent: spaces.Box(low=np.tile(own.low, n), high=np.tile(own.high, n), dtype=own.dtype)
            for agent in env.possible_agents
        }

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def _with_partners(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        rows = {agent: observations.get(agent, self._zeros) for agent in self.possible_agents}
        return {
            agent: np.concatenate([own] + [rows[other] for other in self.possible_agents if other != agent])
            for agent, own in observations.items()
        }

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        return self._with_partners(observations), infos

    def step(self, actions):
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        return self._with_partners(observations), rewards, terminations, truncations, infos


def _make(env_id: str, partner_observations: bool, **kwargs: Any) -> ParallelEnv:
    env = make(env_id, **kwargs)
    return PartnerObservations(env) if partner_observations else env


# ---------------------------------------------------------------------------------------------------- teams
def env_fns(task: Task) -> tuple[Callable[[], ParallelEnv], Callable[[], ParallelEnv]]:
    """Training env and evaluation env of a task."""
    train = functools.partial(_make, task.env_id, task.partner_observations, **task.env_kwargs)
    evaluation = functools.partial(
        _make, task.env_id, task.partner_observations, **{**task.env_kwargs, **task.eval_env_kwargs}
    )
    return train, evaluation


def job_task(job: dict[str, Any]) -> Task:
    """The job's task, with its ``--env-kwargs`` on top of the task's env kwargs (training and evaluation envs)."""
    task = TASKS[job["task"]]
    return replace(task, env_kwargs={**task.env_kwargs, **job.get("env_overrides", {})})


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
    (``policy:LstmCommPolicy`` replaces the policy, the task's ``policy`` otherwise).
    """
    settings = {**METHODS[method], **(overrides or {})}
    policy = settings.pop("policy", task.policy)
    team_kwargs, agent_kwargs, policy_kwargs = split_settings(settings)
    agent_kwargs.update(
        {name: to_value(value) for name, value in agent_kwargs.items() if name in SCHEDULES and isinstance(value, str)}
    )
    return FDMARL(
        policy,
        env_fn,
        **{
            "n_envs": task.n_envs if n_envs is None else n_envs,
            "seed": seed,
            "engine": ENGINE,
            **team_kwargs,
            "policy_kwargs": policy_kwargs_value({**task.policy_kwargs, **policy_kwargs}),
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
