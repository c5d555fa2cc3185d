"""Benchmark jobs as Ray tasks (``--ray ADDRESS``): the same result file as a sequential run, on a two-node cluster."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TIMING = {"train_wall_s", "train_cpu_s", "env_steps_per_s", "eval_wall_s", "influence_probe_wall_s"}


def test_jobs_run_as_tasks_on_every_node_of_the_cluster(ray_address):
    from benchmarks.common.ray_pool import RayExecutor

    pool = RayExecutor(ray_address)
    try:
        import ray

        assert sum(node["Alive"] for node in ray.nodes()) >= 2
        assert [pool.submit(math.sqrt, x).result() for x in (4.0, 9.0)] == [2.0, 3.0]
        assert pool.submit(os.getcwd).result() == str(ROOT)  # jobs run from the repository root
        with pytest.raises(Exception, match="math domain error"):  # a failed job reaches the runner, not retried
            pool.submit(math.sqrt, -1.0).result()
    finally:
        pool.shutdown()


def _runs(path: Path) -> list[dict]:
    runs = sorted(json.loads(path.read_text())["runs"], key=lambda run: (run["seed"], run["method"]))
    return [{key: value for key, value in run.items() if key not in TIMING} for run in runs]


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[key], b[key]) for key in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def test_a_benchmark_on_ray_writes_the_sequential_runs_result(ray_address, tmp_path):
    command = [
        sys.executable, "-m", "benchmarks.runners.communication", "--tasks", "grid_meet_v1-8x8", "--methods", "ia2c",
        "fdmarl_grounded", "--seeds", "0", "1", "--timesteps", "1024", "--eval-episodes", "4", "--no-references",
    ]  # fmt: skip
    subprocess.run([*command, "--workers", "1", "--out", str(tmp_path / "sequential.json")], cwd=ROOT, check=True)
    subprocess.run([*command, "--ray", ray_address, "--out", str(tmp_path / "ray.json")], cwd=ROOT, check=True)
    sequential, on_ray = _runs(tmp_path / "sequential.json"), _runs(tmp_path / "ray.json")
    assert len(sequential) == len(on_ray) == 4
    for expected, run in zip(sequential, on_ray, strict=True):
        assert _same(run, expected), {key for key in run if not _same(run[key], expected.get(key))}
    settings = json.loads((tmp_path / "ray.json").read_text())["settings"]
    assert settings["ray"] == {"address": ray_address, "cpus_per_job": 1.0} and settings["workers"] is None


def test_a_failed_job_is_recorded_and_the_others_go_on():
    from concurrent.futures import Future

    from benchmarks.common.ray_pool import job_result

    done, broken, failed = Future(), Future(), []
    done.set_result({"success": 1.0})
    broken.set_exception(ValueError("boom"))
    job = dict(task="grid_meet_v1-8x8", method="ia2c", seed=0)
    assert job_result(done, job, failed) == {"success": 1.0} and failed == []
    assert job_result(broken, job, failed) is None
    assert failed[0]["error"] == "ValueError('boom')" and "boom" in failed[0]["traceback"] and failed[0]["seed"] == 0
