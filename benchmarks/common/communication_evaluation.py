"""The communication benchmark's evaluation of a trained team: success and return with live, zeroed and shuffled
messages (the channel and content values), deterministic and sampled, then the influence probe."""

import time
from typing import Any

from benchmarks.common.communication_setup import eval_seed, job_task
from benchmarks.reports.communication_report import channel_summary
from sb3_fdmarl import FDMARL
from sb3_fdmarl.evaluation import channel_values
from sb3_fdmarl.influence_probe import probe_influence
from sb3_fdmarl.team import EnvFn


def evaluate_trained(team: FDMARL, job: dict[str, Any], eval_env: EnvFn) -> dict[str, Any]:
    """
    The entries of a training run's record that measure the trained team.

    :param team: the trained team
    :param job: the benchmark job (``task``, ``seed``, ``eval_episodes``, ``eval_envs`` env copies that play them side
        by side (default 1); ``influence_probe=False`` skips the probe)
    :param eval_env: builds the evaluation env
    :return: ``channel`` (per mode), ``success`` / ``return`` / ``channel_value`` / ``content_value``, each agent's
        mean return ``agent_returns`` and, where the env reports it, ``trajectory_difference`` (with live messages), all
        with their ``_sampled`` twins, ``eval_wall_s`` and the probe's ``influence_*`` entries
    """
    task = job_task(job)
    run: dict[str, Any] = {}
    start = time.perf_counter()
    channel: dict[str, Any] = {}
    for mode, deterministic in (("deterministic", True), ("sampled", False)):
        result = channel_values(
            team, eval_env, n_episodes=job["eval_episodes"], metric="episode_return", deterministic=deterministic,
            seed=eval_seed(job["seed"]), n_envs=job.get("eval_envs", 1),
        )  # fmt: skip
        channel[mode] = channel_summary(result)
        if result["evaluations"]["shuffle"].get("n_unshuffled"):
            channel[mode]["n_unshuffled"] = result["evaluations"]["shuffle"]["n_unshuffled"]
        live = result["evaluations"]["live"]
        suffix = "" if deterministic else "_sampled"
        run["agent_returns" + suffix] = {agent: summary["mean"] for agent, summary in live["agent_returns"].items()}
        if "trajectory_difference" in live["metrics"]:  # over the successful episodes (grid_meet)
            run["trajectory_difference" + suffix] = live["metrics"]["trajectory_difference"]["mean"]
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
    if job.get("influence_probe", True):  # after the evaluation: the probe's rollouts move the team's env state on
        start = time.perf_counter()
        for target, value in probe_influence(team, n_train_rollouts=200, n_measure_rollouts=40, seed=job["seed"]).items():
            run[f"influence_{target}"] = value
        run["influence_probe_wall_s"] = round(time.perf_counter() - start, 2)
    return run
