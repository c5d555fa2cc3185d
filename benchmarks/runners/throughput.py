"""Training throughput of the team trainer (issue 7's benchmark): stacked vs loop engine, FD-MARL vs IA2C, vs SB3.

Usage::

    python -m benchmarks.runners.throughput [--repeats R] [--timesteps N] [--warmup W] [--device cpu|cuda] [--n-envs 16]
        [--scenarios traffic_junction grid_meet speaker_listener] [--difficulties easy medium hard] [--out PATH]
    python -m benchmarks.runners.throughput --quick        # a smoke test (seconds; numbers meaningless)
    python -m benchmarks.runners.throughput --resummarize benchmarks/results/throughput.json   # recompute derived numbers

What it times: ``learn(N)`` of an already built and warmed-up model (a short ``learn`` right after
construction; construction and warm-up are not timed), in this one process with one torch thread. Every
measurement continues its model's training (``reset_num_timesteps=False``), so the rate is that of steady
training: rollouts (agents' decisions, env steps, buffer adds), influence, MOC and A2C updates.

- **Traffic Junction** easy / medium / hard (5 / 10 / 20 car slots), at the level's default arrival rate (its
  curriculum start; no curriculum callback): ``fdmarl`` (comm 8, influence 0.1) and ``ia2c`` (comm 0), each with
  ``engine="stacked"`` and ``engine="loop"``, all with the same A2C settings (``TJ_AGENT_KWARGS``,
  ``POLICY_KWARGS``, 16 env copies) so that only the number of agents differs between the levels.
- **grid_meet 8x8**: an FD-MARL team (stacked, comm 8, influence 1.0, ``benchmarks.runners.grid_meet``'s settings)
  against plain SB3 ``A2C`` on the same per-agent transitions (``grid_meet.SingleAgentGridMeet``: alpha's
  observation and a zero inbox, the same network, 16 env copies in a ``DummyVecEnv``).
- **mpe2 simple_speaker_listener_v4** (``continuous_actions=False, max_cycles=25``; the settings of
  ``hyperparams/fdmarl.yml``): ``fdmarl`` and ``ia2c``, stacked engine (speaker and listener: two groups of one).

Env steps are ``env.step`` calls summed over the env copies (``num_timesteps``); agent-steps are env steps times
the number of agent slots (``len(possible_agents)``; Traffic Junction slots without a car are computed and masked,
and count). Rates are per second of wall time and per second of this process's CPU time (the latter is what to
compare on a shared machine). Every repeat measures every case once, the cases of one scenario back to back,
in alternating order (forward on even repeats, reversed on odd), so each pair is measured side by side; ratios
are medians of the per-repeat ratios, of wall-clock rates and of CPU-time rates (on a loaded machine the two
differ; hard / easy compares cases of two scenarios, minutes apart, where the CPU-time ratio is the fairer one).
The JSON is rewritten after every repeat.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3 import A2C
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_fdmarl
from benchmarks.common import RESULTS_DIR
from benchmarks.common.provenance import git_commit
from benchmarks.common.provenance import machine_info as shared_machine_info
from benchmarks.common.throughput_setup import DIFFICULTIES, ENGINES, POLICY_KWARGS, TJ_AGENT_KWARGS, TJ_METHODS
from benchmarks.reports.throughput_report import Case, build_result, print_tables, resummarize
from benchmarks.runners import grid_meet
from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs import grid_meet_v0, traffic_junction_v0

DEFAULT_OUTPUT = RESULTS_DIR / "throughput.json"
SCENARIOS = ("traffic_junction", "grid_meet", "speaker_listener")
# hyperparams/fdmarl.yml, simple_speaker_listener_v4
SL_AGENT_KWARGS: dict[str, Any] = dict(n_steps=5, learning_rate=7e-4, ent_coef=0.01, gamma=0.95)
SL_METHODS = TJ_METHODS


def team_case(scenario: str, name: str, env_fn: Callable[[], Any], args: argparse.Namespace, **kwargs: Any) -> Case:
    def build() -> FDMARL:
        return FDMARL("MlpCommPolicy", env_fn, n_envs=args.n_envs, seed=0, device=args.device, **kwargs)

    n_agents = len(env_fn().possible_agents)
    return Case(scenario, name, build, n_agents, dict(kwargs, n_envs=args.n_envs, policy="MlpCommPolicy"))


def make_cases(args: argparse.Namespace) -> list[Case]:
    cases = []
    if "traffic_junction" in args.scenarios:
        for difficulty in args.difficulties:
            env_fn = _tj_env_fn(difficulty)
            for method, method_kwargs in TJ_METHODS.items():
                for engine in ENGINES:
                    cases.append(
                        team_case(
                            f"tj_{difficulty}",
                            f"{method}/{engine}",
                            env_fn,
                            args,
                            engine=engine,
                            policy_kwargs=POLICY_KWARGS,
                            agent_kwargs=TJ_AGENT_KWARGS,
                            **method_kwargs,
                        )
                    )
    if "grid_meet" in args.scenarios:
        cases.append(
            team_case(
                "grid_meet",
                "fdmarl/stacked",
                lambda: grid_meet_v0.parallel_env(size=8),
                args,
                engine="stacked",
                policy_kwargs=grid_meet.POLICY_KWARGS,
                agent_kwargs=grid_meet.AGENT_KWARGS,
                **grid_meet.VARIANTS["fdmarl"],
            )
        )

        def build_sb3() -> A2C:
            return A2C(
                "MultiInputPolicy",
                DummyVecEnv([grid_meet.SingleAgentGridMeet] * args.n_envs),
                seed=0,
                device=args.device,
                policy_kwargs=dict(grid_meet.POLICY_KWARGS),
                **grid_meet.AGENT_KWARGS,
            )

        settings = dict(
            grid_meet.AGENT_KWARGS, n_envs=args.n_envs, policy="MultiInputPolicy", policy_kwargs=grid_meet.POLICY_KWARGS
        )
        cases.append(Case("grid_meet", "sb3_a2c", build_sb3, 1, settings))
    if "speaker_listener" in args.scenarios:
        from mpe2 import simple_speaker_listener_v4

        def sl_env_fn() -> Any:
            return simple_speaker_listener_v4.parallel_env(continuous_actions=False, max_cycles=25)

        for method, method_kwargs in SL_METHODS.items():
            cases.append(
                team_case(
                    "speaker_listener",
                    f"{method}/stacked",
                    sl_env_fn,
                    args,
                    engine="stacked",
                    policy_kwargs=POLICY_KWARGS,
                    agent_kwargs=SL_AGENT_KWARGS,
                    **method_kwargs,
                )
            )
    return cases


def _tj_env_fn(difficulty: str) -> Callable[[], Any]:
    return lambda: traffic_junction_v0.parallel_env(difficulty=difficulty)


def engine_layout(model: Any) -> dict[str, Any] | None:
    """Which agents the team's engine stacks (one list per group) and which run on its loop."""
    engine = getattr(model, "engine", None)
    if engine is None:
        return None
    if hasattr(engine, "groups"):
        return {"stacked_groups": [list(ids) for ids, _ in engine.groups], "loop_agents": list(engine.loop.agents)}
    return {"stacked_groups": [], "loop_agents": list(engine.agents)}


def timed_learn(model: Any, timesteps: int) -> dict[str, float]:
    """Continue training ``model`` for at least ``timesteps`` env steps; env steps, wall and CPU seconds."""
    start_steps = model.num_timesteps
    wall, cpu = time.perf_counter(), time.process_time()
    model.learn(timesteps, reset_num_timesteps=False)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {"env_steps": model.num_timesteps - start_steps, "wall_s": wall, "cpu_s": cpu}


PACKAGE_DIR = Path(sb3_fdmarl.__file__).resolve().parent  # the code that runs (git commands ask its repository)


def git_dirty() -> bool | None:
    """Whether tracked files of the imported ``sb3_fdmarl`` differ from the commit (then the code is not the commit's)."""
    try:
        out = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "."],
            capture_output=True,
            text=True,
            check=True,
            cwd=PACKAGE_DIR,
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return bool(out.stdout.strip())


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info(device: str) -> dict[str, Any]:
    info = shared_machine_info(
        cpu=cpu_model(), torch_threads=th.get_num_threads(), sb3_fdmarl_path=str(PACKAGE_DIR), device=device
    )
    if hasattr(os, "getloadavg"):
        info["load_average_at_start"] = [round(x, 2) for x in os.getloadavg()]
    if device.startswith("cuda") and th.cuda.is_available():
        info["gpu"] = th.cuda.get_device_name(0)
    return info


def main() -> None:
    parser = argparse.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repeats per case (medians reported)")
    parser.add_argument(
        "--timesteps",
        type=int,
        default=20_480,
        help="env steps per timed learn, rounded up to whole rollouts (default: a 25-min full run, shared 2 cores)",
    )
    parser.add_argument("--warmup", type=int, default=2048, help="env steps of the untimed learn after construction")
    parser.add_argument("--quick", action="store_true", help="smoke test: 2 repeats of tiny runs")
    parser.add_argument("--device", default="cpu", help="torch device of every model (cpu default)")
    parser.add_argument("--n-envs", type=int, default=16, help="env copies of every model")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    parser.add_argument("--difficulties", nargs="+", default=list(DIFFICULTIES), choices=DIFFICULTIES)
    parser.add_argument("--note", default="", help="free text stored in the JSON (e.g. what else ran on the machine)")
    parser.add_argument("--out", type=Path, default=None, help=f"JSON file (default {DEFAULT_OUTPUT})")
    parser.add_argument(
        "--resummarize",
        type=Path,
        default=None,
        help="recompute the derived numbers of this JSON (no runs; --out defaults to it)",
    )
    args = parser.parse_args()
    if args.resummarize is not None:
        result = resummarize(args.resummarize, args.out or args.resummarize)
        print_tables(result["cases"], result["ratios"], result["targets"])
        return
    if args.quick:
        args.repeats, args.timesteps, args.warmup = 2, 256, 128
    if args.out is None:
        args.out = DEFAULT_OUTPUT.with_name("throughput_quick.json") if args.quick else DEFAULT_OUTPUT
    th.set_num_threads(1)

    commit, dirty = git_commit(), git_dirty()  # the code that runs: read before training, not after
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    machine = machine_info(args.device)
    script_start = time.perf_counter()
    cases = make_cases(args)
    setup_start = time.perf_counter()
    for case in cases:
        case.model = case.build()
        case.model.learn(args.warmup)
        case.layout = engine_layout(case.model)
        print(f"built and warmed up {case.key}", flush=True)
    setup_s = time.perf_counter() - setup_start
    scenarios = list(dict.fromkeys(case.scenario for case in cases))

    def report() -> dict[str, Any]:
        meta = {
            "benchmark": "throughput",
            "date": started,
            "commit": commit,
            "sb3_fdmarl_modified_since_commit": dirty,
            "machine": machine,
            "settings": {
                "repeats": args.repeats,
                "repeats_done": min(len(case.runs) for case in cases),
                "timesteps_per_measurement": args.timesteps,
                "warmup_timesteps": args.warmup,
                "quick": args.quick,
                "device": args.device,
                "n_envs": args.n_envs,
                "torch_threads": th.get_num_threads(),
                "tj_env": "traffic_junction_v0.parallel_env(difficulty=...), default arrival rate, no curriculum callback",
                "speaker_listener_env": "mpe2 simple_speaker_listener_v4, continuous_actions=False, max_cycles=25",
                "grid_meet_reference": "grid_meet.py's SingleAgentGridMeet, DummyVecEnv, SB3 A2C MultiInputPolicy",
                "timing": "learn(N, reset_num_timesteps=False) after construction and a warm-up learn (both untimed)",
                "order": "per repeat every case once, the cases of a scenario back to back; forward on even repeats, "
                "reversed on odd",
                "agent_steps": "env steps x len(possible_agents) (absent Traffic Junction slots count)",
                "ratios": "median of per-repeat ratios of the two cases measured side by side (wall and CPU-time rates)",
            },
            "note": args.note,
            "load_average_now": [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None,
            "setup_s": round(setup_s, 1),
            "total_wall_s": round(time.perf_counter() - script_start, 1),
        }
        result = build_result(cases, meta)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")
        return result

    for repeat in range(args.repeats):
        for scenario in scenarios:
            group = [case for case in cases if case.scenario == scenario]
            for case in group if repeat % 2 == 0 else reversed(group):
                run = timed_learn(case.model, args.timesteps)
                case.runs.append(run)
                print(
                    f"repeat {repeat} {case.key:<34} {run['env_steps'] / run['wall_s']:>8.0f} env steps/s "
                    f"({run['env_steps']} steps, {run['wall_s']:.1f} s wall, {run['cpu_s']:.1f} s CPU)",
                    flush=True,
                )
        result = report()
    print_tables(result["cases"], result["ratios"], result["targets"])
    print(f"\ntotal {result['total_wall_s']:.0f} s (set-up {setup_s:.0f} s); wrote {args.out}")


if __name__ == "__main__":
    main()
