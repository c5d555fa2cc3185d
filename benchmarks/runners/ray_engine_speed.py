"""
Training speed of ``engine="ray"`` (every agent in its own Ray actor) beside the stacked and loop engines, in one run.

    python -m benchmarks.runners.ray_engine_speed --ray 127.0.0.1:6391    # a cluster started as .ci/ray.sh starts one

Each case is one team of ``fdmarl`` (the zoo's Traffic Junction v1 settings: 8 message dims, influence reward 0.1)
on a task and an engine, built and warmed up once; then every repeat times ``learn`` of each case in turn
(``--timesteps`` env steps, whole rollouts), alternating the order, and the report gives the median env steps per
wall-clock second of each case and the medians of the per-repeat ratios of the Ray engine over the others.
The Ray engine's actors run on the cluster (``--ray``; ``local`` starts a single-node one), one CPU each unless
``--ray-cpus-per-agent`` says otherwise; the driver and the other engines run in this process.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import time
from pathlib import Path
from typing import Any

import torch as th

from benchmarks.common import RESULTS_DIR, provenance
from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs import traffic_junction_v1
from sb3_fdmarl.team.ray_engine import RayEngine

DEFAULT_OUTPUT = RESULTS_DIR / "ray_engine_speed.json"
ENGINES = ("stacked", "loop", "ray")
TASKS = {"traffic_junction_v1-easy": 64, "traffic_junction_v1-hard": 16}  # task: env copies
AGENT_KWARGS = dict(n_steps=10, learning_rate=7e-4, ent_coef=0.01, gamma=0.99)  # hyperparams/fdmarl.yml, TJ v1
TARGETS = {  # ray over the other engine, per task (issue 52)
    ("traffic_junction_v1-easy", "stacked"): 0.5,
    ("traffic_junction_v1-hard", "loop"): 1.0,
}


def build_team(task: str, engine: str, n_envs: int, args: argparse.Namespace) -> FDMARL:
    env_fn = functools.partial(traffic_junction_v1.parallel_env, difficulty=task.rsplit("-", 1)[1])
    options = {"num_cpus": args.ray_cpus_per_agent, "address": args.ray} if engine == "ray" else None
    return FDMARL(
        "MlpCommPolicy",
        env_fn,
        n_envs=n_envs,
        comm_dim=8,
        influence_coef=0.1,
        seed=0,
        policy_kwargs=dict(net_arch=[128, 128]),
        agent_kwargs=AGENT_KWARGS,
        engine=engine,
        engine_options=options,
    )


def timed_learn(team: FDMARL, timesteps: int, split: dict[str, float] | None = None) -> float:
    """
    Env steps per wall-clock second of ``team.learn(timesteps)``, continuing its run.

    :param split: on the Ray engine, adds the wall seconds of each kind of actor call (``step``: one per env step,
        ``end_rollout``: returns and influence, ``train``) and of the env steps (``env``) to it
    """
    if split is not None and isinstance(team.engine, RayEngine):
        call_all, step = team.engine.call_all, team.vec_env.step

        def timed_call_all(method: str, *args: Any, per_agent: dict[str, tuple] | None = None) -> list[Any]:
            start = time.perf_counter()
            out = call_all(method, *args, per_agent=per_agent)
            split[method] = split.get(method, 0.0) + time.perf_counter() - start
            return out

        def timed_step(actions: Any) -> Any:
            start = time.perf_counter()
            out = step(actions)
            split["env"] = split.get("env", 0.0) + time.perf_counter() - start
            return out

        team.engine.call_all, team.vec_env.step = timed_call_all, timed_step  # type: ignore[method-assign]
    start_steps, start = team.num_timesteps, time.perf_counter()
    team.learn(timesteps, reset_num_timesteps=False, log_interval=None)
    rate = (team.num_timesteps - start_steps) / (time.perf_counter() - start)
    if split is not None and isinstance(team.engine, RayEngine):
        team.engine.call_all, team.vec_env.step = call_all, step  # type: ignore[method-assign]
    return rate


def round_trips(teams: dict[tuple[str, str], FDMARL], calls: int = 100) -> dict[str, float]:
    """Per task, the milliseconds of one empty call to every actor of the Ray team (the floor of a lock-step)."""
    out = {}
    for (task, _), team in teams.items():
        if isinstance(team.engine, RayEngine):
            start = time.perf_counter()
            for _ in range(calls):
                team.engine.call_all("settings")
            out[task] = round(1000 * (time.perf_counter() - start) / calls, 2)
    return out


def summary(rates: dict[str, dict[str, list[float]]]) -> dict[str, Any]:
    """Median rates per case and median per-repeat ratios of the Ray engine over the others, with the targets."""
    out: dict[str, Any] = {"env_steps_per_s": {}, "ray_over": {}, "targets": {}}
    for task, engines in rates.items():
        out["env_steps_per_s"][task] = {engine: statistics.median(values) for engine, values in engines.items()}
        out["ray_over"][task] = {
            engine: statistics.median(r / o for r, o in zip(engines["ray"], values, strict=True))
            for engine, values in engines.items()
            if engine != "ray" and "ray" in engines
        }
    for (task, engine), target in TARGETS.items():
        measured = out["ray_over"].get(task, {}).get(engine)
        if measured is not None:
            out["targets"][f"{task}: ray / {engine} >= {target}"] = {"measured": measured, "met": measured >= target}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    parser.add_argument("--engines", nargs="+", default=list(ENGINES), choices=ENGINES)
    parser.add_argument("--repeats", type=int, default=3, help="timed learns per case (medians reported)")
    parser.add_argument("--timesteps", type=int, default=20_480, help="env steps per timed learn (whole rollouts)")
    parser.add_argument("--warmup", type=int, default=2_560, help="env steps of the untimed learn after construction")
    parser.add_argument("--ray", default="local", metavar="ADDRESS", help="the cluster of the Ray engine's actors")
    parser.add_argument("--ray-cpus-per-agent", type=float, default=1.0, help="CPUs each agent's actor reserves")
    parser.add_argument("--note", default="", help="free text stored in the report (e.g. what else ran)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    th.set_num_threads(1)
    start = time.perf_counter()
    report = provenance.report_header("ray_engine_speed", args, torch_threads=1)
    teams = {}
    for task in args.tasks:
        for engine in args.engines:
            teams[task, engine] = build_team(task, engine, TASKS[task], args)
            teams[task, engine].learn(args.warmup, log_interval=None)
            print(f"built and warmed up {task} on {engine}", flush=True)
    if "ray" in args.engines:
        import ray

        report["ray_nodes"] = sum(node["Alive"] for node in ray.nodes())
    rates: dict[str, dict[str, list[float]]] = {task: {engine: [] for engine in args.engines} for task in args.tasks}
    split: dict[str, dict[str, float]] = {task: {} for task in args.tasks}  # the Ray engine's wall seconds, summed
    for repeat in range(args.repeats):
        order = list(teams) if repeat % 2 == 0 else list(reversed(teams))
        for task, engine in order:
            rates[task][engine].append(timed_learn(teams[task, engine], args.timesteps, split[task]))
            print(f"repeat {repeat}: {task} {engine}: {rates[task][engine][-1]:.0f} env steps/s", flush=True)
    report.update(
        teams={"n_envs": TASKS, "agent_kwargs": AGENT_KWARGS, "net_arch": [128, 128], "comm_dim": 8},
        note=args.note,
        rates=rates,
        ray_wall_split_s={task: {key: round(value, 3) for key, value in times.items()} for task, times in split.items()},
        ray_round_trip_ms=round_trips(teams),
        **summary(rates),
    )
    provenance.write_report(report, args.out, start)
    for key, target in report["targets"].items():
        print(f"{key}: {target['measured']:.2f} ({'met' if target['met'] else 'NOT met'})")


if __name__ == "__main__":
    main()
