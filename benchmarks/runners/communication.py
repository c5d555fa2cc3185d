"""
Communication benchmark (issue 8): does a learned channel carry information, and does it pay?

    python -m benchmarks.runners.communication                           # the full benchmark (hours)
    python -m benchmarks.runners.communication --quick                   # a smoke test (minutes; numbers meaningless)
    python -m benchmarks.runners.communication --tasks grid_meet_v1-8x8 --methods fdmarl ia2c --seeds 0 1 2 \\
        --timesteps 300000 --workers 2
    python -m benchmarks.runners.communication --timesteps grid_meet_v1-8x8=500000 simple_reference_v3=1000000
    python -m benchmarks.runners.communication --tasks grid_meet_v1-16x16 --methods fdmarl -params comm_log_std_init:-1.0
    python -m benchmarks.runners.communication --tasks grid_meet_v1-16x16 --methods fdmarl_grounded --timesteps 1000000
                                                                 # the README's headline row
    python -m benchmarks.runners.communication --tasks grid_meet_v1-16x16-partners --methods ia2c --timesteps 1000000
        # a privileged perfect-channel reference (partners' observations in every input)

Every (task, method, seed) trains one team for the task's budget (``TASKS``; ``--timesteps`` overrides it, for
all tasks with a number or per task with ``TASK=N``), then plays separate evaluation episodes (episode ``i`` of
seed ``s`` is reset with ``EVAL_SEED_OFFSET + 1000 * s + i``, the same episodes for every method):
:func:`sb3_fdmarl.evaluation.channel_values` with the policies' modes (deterministic) and with sampled actions
and messages, each with live, zeroed and shuffled messages on the same episodes. So every run reports success
and team return, deterministic and sampled, the **channel value** (live - zero: presence and content of the
messages) and the **content value** (live - shuffle: each present sender's message replaced by one it sent in
another episode), in success and in return, plus env steps (``team.num_timesteps``, summed over env copies) and
wall / CPU time. The scripted references of each task play the same episodes. Last, ``influence_message`` and
``influence_action`` are the trained team's mean influence per counted step with either target, measured by
:func:`sb3_fdmarl.influence_probe.probe_influence` (fresh partner models trained on 200 rollouts of the frozen team,
averaged over 40 more; ``influence_message_marginal`` / ``influence_action_marginal`` with counterfactuals among the
messages each agent sent), so methods trained with or without an influence are measured alike.

The methods and tasks are defined in ``benchmarks.common.communication_setup``, the scripted references in
``benchmarks.references.communication_references``, the summaries, targets and tables in
``benchmarks.reports.communication_report``.

Methods (``METHODS``; a method is a flat dict of settings: ``FDMARL`` arguments such as ``comm_dim`` and
``influence_coef``, policy arguments listed in ``POLICY_OPTIONS`` such as ``comm_mean_gain``, and everything else
``CommA2C`` arguments; they override the task's settings):

The methods named as the zoo's algos (``python -m zoo.train --list``) are those algos; results written before
2026-12-24 call ``fdmarl`` ``fdmarl_paper`` (``benchmarks.reports.communication_merge`` reads them under today's name):

- ``fdmarl``: ``comm_dim=8``, ``influence_coef=0.1``, the paper's configuration (the library defaults);
- ``fdmarl_aids``: the same plus the decentralized learning aids of ``LEARNING_AIDS`` (placeholder values, to tune);
- ``fdmarl_noinf``: ``influence_coef=0`` (the channel is trained by the env reward only);
- ``fdmarl_wide``: the paper's configuration with a [128, 128] network (a capacity ablation);
- ``fdmarl_autoencoder``: the paper's configuration plus the message autoencoder (``message_autoencoder_coef=1``:
  each agent's messages also learn to reconstruct its own observation through its own decoder, Lin et al. 2021);
- ``fdmarl_fixed_noise``: the paper's configuration with the message std fixed at 1 (``learn_comm_std=False``; the
  trained std grows under the influence reward, see the README);
- ``fdmarl_no_relay``: fixed std 1, positive signalling 0.1, positive listening 0.1 and ``message_sees_inbox=False``
  (the message head reads the sender's observation and action, not its inbox, so messages cannot relay what their
  sender heard); the ``traffic_junction_v1-easy`` zoo entry until 2026-12-18;
- ``fdmarl_grounded``: the no-relay message head with the message autoencoder (1.0), 16 message dims (8 before
  2026-12-24: older results ran it with ``-params comm_dim:16``), the message std fixed at ``exp(-3)`` (0.05: messages
  almost noise-free) and ``comm_coef=0`` (no message policy gradient: what a message says is learned from the sender's
  own observation alone, and no influence is estimated), no signalling or listening;
- ``fdmarl_grounded_influence``: ``fdmarl_grounded`` (the same channel) plus a message policy gradient
  (``comm_coef=0.1``) on the action influence alone (``r_env_weight=0``, ``influence_target="action"``,
  ``influence_coef=1.0``: how much a message changes what each partner does, ``sb3_fdmarl.action_influence``);
- ``ia2c``: ``comm_dim=0``, independent A2C learners without a channel.

A method whose options this version of the library rejects (e.g. aids not there yet) is skipped when ``--methods``
is not given, and is an error when it is asked for.

Tasks (``TASKS``):

- ``grid_meet_v1-8x8``, ``grid_meet_v1-16x16`` (``distance_reward="potential"``, as the zoo entries); references
  from ``benchmarks.references.grid_meet_references``: ``informed`` (greedy towards the partner's position one step late:
  what a perfect channel allows), ``centre`` (go-to-centre, no messages), ``random``;
- ``grid_meet_v1-32x32`` (not one of issue 8's tasks; its check: success above ``ia2c``'s, content value > 0), the
  same references;
- ``traffic_junction_v1-easy`` (vision 0), trained on the arrival curriculum 0.1 -> 0.2 over ``[0.125, 0.625]``
  of training (:class:`~sb3_fdmarl.curriculum.ArrivalCurriculumCallback`), evaluated at ``p_arrive=0.2``;
  references from ``benchmarks.runners.traffic_junction``: ``always_gas``, ``random``;
- ``traffic_junction_v1-medium`` (vision 0; not one of issue 8's tasks): 10 car slots, curriculum 0.02 -> 0.05 over
  the same span, evaluated at ``p_arrive=0.05``; references ``informed``, ``always_gas``, ``random``;
- ``simple_reference_v3`` (mpe2, discrete actions, 25 steps): each agent must reach the landmark its *partner*
  was told. No success flag: the channel and content values are in team return. References (written here):
  ``no_comm`` (each agent drives to the geometric median of the three landmarks, where its expected distance to
  an unknown, uniformly drawn goal is smallest), ``oracle`` (each agent is given its own goal, read from its
  partner's observation, and drives to it from the first step), ``env_channel`` (no privileged data: each agent
  says its partner's goal with mpe2's own discrete ``say`` action and drives to the goal it hears, to the median
  before; what the env's built-in channel allows, which ``ia2c`` can also use), ``random``;
- ``simple_reference_v3-moves``: the same task with each agent choosing one of five moves instead of one of 50
  (move, say) pairs (:class:`~sb3_fdmarl.envs.mpe_moves.MovesOnly`; ``ia2c`` has no channel there) and
  ``local_ratio=0`` (mpe2's global reward alone, as the zoo entry; the team return is the same sum). References
  ``no_comm``, ``oracle``, ``random``;
- ``simple_speaker_listener_v4`` (mpe2, discrete actions, 25 steps; not one of issue 8's tasks): only the speaker
  sees the goal, only the listener moves, both are paid minus the listener's squared distance to it. References:
  ``no_comm`` (the listener drives to the landmarks' centroid), ``env_channel`` (the speaker names the goal with
  mpe2's ``say`` action, which ``ia2c`` can also learn; the listener drives to the landmark it hears), ``random``;
- ``<task>-partners`` for the tasks above but TJ medium and speaker-listener (whose agents observe different
  spaces): privileged (centralized) references, not in the default run: every
  agent's input also holds every partner's current observation (``PartnerObservations``), what a learner could do
  with a perfect channel; the task's targets are not checked on them.

The JSON (``--out``, default ``benchmarks/results/communication.json``) is rewritten after every finished run,
so a killed benchmark keeps what finished; it holds the settings, git commit (and modified tracked files), date,
machine, every run, the summary (mean and std over seeds) and the targets of issue 8 with their check. At the end
the script prints one table per task and an estimate of the default full run's wall time at the measured speeds.
``--save-dir DIR`` keeps every trained team (``FDMARL.save``, as ``DIR/<task>_<method>_seed<seed>/``) for later
analysis, e.g. by ``benchmarks.runners.grid_meet_diagnosis``.
``--workers N`` trains in N processes (one torch thread each); ``--ray ADDRESS`` runs the jobs as Ray tasks on a
cluster instead (``benchmarks.common.ray_pool``), writing the same file. ``--checkpoint-dir DIR`` saves every training each
``--checkpoint-every`` env steps (``benchmarks.common.resumable_training``); the same command run again keeps the
finished runs ``--out`` records (not trained nor evaluated again) and resumes each unfinished training from its last
checkpoint.
``--curve-every N`` adds a learning curve to each training run (``benchmarks.common.learning_curve``): the task's
metric (success, or team return on simple_reference) every N env steps, deterministic and sampled, on the first
``--curve-episodes`` episodes of the final evaluation (live messages only; the channel and content values are
measured at the end).
"""

from __future__ import annotations

import argparse
import datetime
import json
import multiprocessing
import time
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from benchmarks.common import provenance
from benchmarks.common.communication_evaluation import evaluate_trained
from benchmarks.common.communication_setup import (
    DEFAULT_OUTPUT,
    DEFAULT_TASKS,
    ENGINE,
    EVAL_SEED_OFFSET,
    LEARNING_AIDS,
    METHODS,
    QUICK,
    QUICK_OUTPUT,
    TASKS,
    build_team,
    env_fns,
    eval_seed,
    job_task,
    method_problem,
)
from benchmarks.common.learning_curve import curve_callbacks, curve_record
from benchmarks.common.ray_pool import add_ray_arguments, job_pool, job_result, ray_settings
from benchmarks.common.resumable_training import checkpoint_callback, keep_recorded, load_latest, run_folder
from benchmarks.references.communication_references import REFERENCES, evaluate_reference
from benchmarks.reports.communication_report import (
    check_targets,
    estimate_full_run,
    print_tables,
    summarize,
)
from sb3_fdmarl.curriculum import ArrivalCurriculumCallback
from zoo.utils import StoreDict


# ---------------------------------------------------------------------------------------------------- runs
def train_and_evaluate(job: dict[str, Any]) -> dict[str, Any]:
    """Train one team for the job's budget, then evaluate it on the seed's evaluation episodes."""
    th.set_num_threads(1)
    task = job_task(job)
    train_env, eval_env = env_fns(task)
    folder = run_folder(job)
    team = load_latest(folder, train_env, ENGINE)
    resumed_from = 0 if team is None else team.num_timesteps
    if team is None:
        team = build_team(task, job["method"], job["seed"], train_env, overrides=job.get("overrides"))
    callbacks: list[BaseCallback] = [] if folder is None else [checkpoint_callback(folder, job["checkpoint_every"], team)]
    if task.curriculum_fraction is not None:
        callbacks.append(ArrivalCurriculumCallback(curriculum_fraction=task.curriculum_fraction))
    log_path = None if folder is None else str(folder)
    curve = curve_callbacks(eval_env, job["curve_every"], job["curve_episodes"], eval_seed(job["seed"]), log_path=log_path)
    for callback in curve.values() if resumed_from else ():
        callback.restore(resumed_from)
    start, start_cpu = time.perf_counter(), time.process_time()
    callback = CallbackList([*callbacks, *curve.values()])
    team.learn(max(job["timesteps"] - resumed_from, 0), callback=callback, reset_num_timesteps=not resumed_from)
    train_wall, train_cpu = time.perf_counter() - start, time.process_time() - start_cpu
    run: dict[str, Any] = {
        **job,
        "kind": "learner",
        "env_steps": team.num_timesteps,
        "resumed_at_env_steps": resumed_from,
        "train_wall_s": round(train_wall, 2),  # this process's part of the training when resumed
        "train_cpu_s": round(train_cpu, 2),
        "env_steps_per_s": (team.num_timesteps - resumed_from) / train_wall,
    }
    if curve:
        run["curve"] = curve_record(curve, "return" if task.metric == "episode_return" else task.metric)
    if job.get("save_dir") is not None:
        run["saved_team"] = str(Path(job["save_dir"]) / f"{job['task']}_{job['method']}_seed{job['seed']}")
        team.save(run["saved_team"])
    if task.curriculum_fraction is not None:
        run["final_training_arrival_rate"] = float(team.envs[0].unwrapped.arrival_rate)
    private = {
        agent_id: agent.message_mechanism.state()
        for agent_id, agent in team.agents.items()
        if agent.message_mechanism is not None
    }
    if private:  # differentially private messages (-params message_noise_multiplier:Z)
        run["message_privacy"] = private
    run.update(evaluate_trained(team, job, eval_env))
    return run


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    th.set_num_threads(1)
    return evaluate_reference(job) if job["kind"] == "reference" else train_and_evaluate(job)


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
    parser = argparse.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--tasks", nargs="+", choices=list(TASKS), default=DEFAULT_TASKS)
    parser.add_argument("--methods", nargs="+", choices=list(METHODS), default=None, help="default: all buildable ones")
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="training seeds (default 0 1 2)")
    parser.add_argument("--timesteps", nargs="+", default=None, metavar="N|TASK=N", help="training budget (env steps)")
    parser.add_argument("--eval-episodes", type=int, default=None, help="evaluation episodes per run and mode (200)")
    parser.add_argument("--workers", type=int, default=2, help="training processes at once (one torch thread each)")
    add_ray_arguments(parser)
    parser.add_argument("--eval-envs", type=int, default=1, help="env copies per evaluation (deterministic: as with 1)")
    parser.add_argument("--references", action=argparse.BooleanOptionalAction, default=True, help="scripted references")
    parser.add_argument("--learners", action=argparse.BooleanOptionalAction, default=True, help="train the methods")
    parser.add_argument("--out", type=Path, default=None, help=f"JSON file (default {DEFAULT_OUTPUT.name})")
    parser.add_argument("--quick", action="store_true", help=f"smoke test: {QUICK} unless given")
    parser.add_argument(
        "--curve-every", type=int, default=0, metavar="N", help="also evaluate every N env steps of training (0: off)"
    )
    parser.add_argument(
        "--curve-episodes",
        type=int,
        default=100,
        help="episodes per learning-curve evaluation (the first ones of the final evaluation)",
    )
    parser.add_argument(
        "--save-dir", type=Path, default=None, help="save each trained team there, as <task>_<method>_seed<seed>/"
    )
    parser.add_argument("--checkpoint-dir", type=Path, default=None, help="checkpoint each training there (rerun: resume)")
    parser.add_argument("--checkpoint-every", type=int, default=200_000, metavar="N", help="env steps between checkpoints")
    parser.add_argument(
        "-params",
        "--hyperparams",
        nargs="+",
        action=StoreDict,
        default={},
        help="override every learning method's settings (FDMARL, CommA2C or policy options): k:v ...",
    )
    parser.add_argument(
        "--env-kwargs",
        nargs="+",
        action=StoreDict,
        default={},
        help="override the tasks' env kwargs, training and evaluation (e.g. vision:1 on Traffic Junction): k:v ...",
    )
    args = parser.parse_args()
    th.set_num_threads(1)
    seeds = args.seeds if args.seeds is not None else (QUICK["seeds"] if args.quick else [0, 1, 2])
    eval_episodes = args.eval_episodes or (QUICK["eval_episodes"] if args.quick else 200)
    if eval_episodes < 2:
        raise SystemExit("--eval-episodes must be >= 2 (the shuffle draws messages from other episodes)")
    if args.eval_envs < 1:
        raise SystemExit(f"--eval-envs must be >= 1, got {args.eval_envs}")
    if args.checkpoint_every < 1:
        raise SystemExit(f"--checkpoint-every must be >= 1 env step, got {args.checkpoint_every}")
    if args.curve_every > 0 and args.curve_episodes < 1:
        raise SystemExit(f"--curve-episodes must be >= 1 with --curve-every, got {args.curve_episodes}")
    out = args.out or (QUICK_OUTPUT if args.quick else DEFAULT_OUTPUT)
    budgets = parse_timesteps(args.timesteps, args.tasks, args.quick)
    methods, skipped = resolve_methods(args.methods)
    for name, problem in skipped.items():
        print(f"skipping {name}: {problem}", flush=True)

    learners = methods if args.learners else []
    jobs = []
    for seed in seeds:  # seed-major: a killed benchmark keeps whole comparisons
        for task_id in args.tasks:
            common = dict(
                task=task_id, seed=seed, eval_episodes=eval_episodes, eval_envs=args.eval_envs, env_overrides=args.env_kwargs
            )
            if args.references:
                jobs += [dict(common, kind="reference", method=name) for name in REFERENCES[task_id]]
            jobs += [
                dict(
                    common,
                    kind="learner",
                    method=name,
                    timesteps=budgets[task_id],
                    overrides=args.hyperparams,
                    save_dir=None if args.save_dir is None else str(args.save_dir.resolve()),
                    curve_every=args.curve_every,
                    curve_episodes=args.curve_episodes,
                    checkpoint_dir=None if args.checkpoint_dir is None else str(args.checkpoint_dir.resolve()),
                    checkpoint_every=args.checkpoint_every,
                )
                for name in learners
            ]
    kept, jobs = keep_recorded(out, jobs) if args.checkpoint_dir is not None else ([], jobs)
    report: dict[str, Any] = {
        "benchmark": "communication",
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "commit": provenance.git_commit(),  # the code that runs: read before training
        "modified_tracked_files": provenance.git("status", "--porcelain", "--untracked-files=no").splitlines(),
        "machine": provenance.machine_info(torch_threads_per_worker=1),
        "command": provenance.command_line(),
        "settings": {
            "quick": args.quick,
            "seeds": seeds,
            "eval_episodes": eval_episodes,
            "eval_seeds": f"{EVAL_SEED_OFFSET} + 1000 * seed + episode",
            "workers": args.workers if args.ray is None else None,
            "ray": ray_settings(args),
            "engine": f"{ENGINE} (agents it cannot stack, e.g. LstmCommPolicy, run on the loop engine)",
            "policy": args.hyperparams.get("policy", "each task's (tasks.<id>.policy)"),
            "methods": {name: {**METHODS[name], **args.hyperparams} for name in learners},
            "overrides": args.hyperparams,
            "env_overrides": args.env_kwargs,
            "skipped_methods": skipped,
            "learning_aids": LEARNING_AIDS,
            "tasks": {
                task_id: {
                    **asdict(job_task(dict(task=task_id, env_overrides=args.env_kwargs))),
                    "timesteps": budgets[task_id],
                    "default_timesteps": TASKS[task_id].timesteps,
                    "references": list(REFERENCES[task_id]),
                }
                for task_id in args.tasks
            },
        },
        "runs": kept,
        "failed": [],
    }
    out.parent.mkdir(parents=True, exist_ok=True)

    def write() -> None:
        report["summary"] = summarize(report["runs"])
        report["targets"] = {task: check_targets(task, rows) for task, rows in report["summary"].items()}
        report["total_wall_s"] = round(time.perf_counter() - start)
        out.write_text(json.dumps(report, indent=2) + "\n")

    start = time.perf_counter()
    where = f"{args.workers} worker(s)" if args.ray is None else f"the Ray cluster at {args.ray}"
    print(f"{len(jobs)} jobs ({sum(j['kind'] == 'learner' for j in jobs)} trainings) on {where}", flush=True)
    with job_pool(args.ray, args.workers, args.ray_cpus_per_job, mp_context=multiprocessing.get_context("spawn")) as pool:
        pending: dict[Future, dict[str, Any]] = {pool.submit(run_job, job): job for job in jobs}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                job = pending.pop(future)
                label = f"{job['task']} {job['method']} seed {job['seed']}"
                run = job_result(future, job, report["failed"])
                if run is None:
                    write()
                    continue
                report["runs"].append(run)
                success = f"success {run['success']:.3f}" if "success" in run else ""
                extra = (
                    f" content {run.get('content_value', float('nan')):+.3f}, {run['env_steps']} env steps in "
                    f"{run['train_wall_s']:.0f} s ({run['env_steps_per_s']:.0f}/s), eval {run['eval_wall_s']:.0f} s, "
                    f"influence message {run.get('influence_message', float('nan')):.4f} "
                    f"action {run.get('influence_action', float('nan')):.4f}"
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
