"""``benchmarks/reports/smax_merge.py``: one report of the current ``smax-*`` entries over ``smax.py`` result files."""

import json

import pytest
from helpers import benchmark_module


@pytest.fixture(scope="module")
def merge():
    with benchmark_module("reports.smax_merge") as module:
        yield module


def run(merge, seed, win_rate, method="ia2c", env_steps=5_001_216, **changes):
    hyperparams = {**merge.current_entry(method, "3m"), "n_timesteps": "2000000.0", **changes}
    return dict(
        scenario="3m", method=method, seed=seed, env_steps=env_steps, train_wall_s=1.0, win_rate=win_rate,
        content_value=None if method == "ia2c" else 0.02, hyperparams=hyperparams, curve={"win_rate": []},
    )  # fmt: skip


def write(tmp_path, name, runs, modified=(), speed=None):
    path = tmp_path / name
    report = dict(
        benchmark="smax", commit="abc", date="2026-12-21", modified_tracked_files=list(modified),
        random_win_rate={"3m": 0.0}, focus_fire_win_rate={"3m": 0.6},
        adapter_speed_16_copies={"3m": speed or {"batched": 20000.0, "per_copy_loop": 1000.0}}, runs=runs,
    )  # fmt: skip
    path.write_text(json.dumps(report))
    return path


def test_runs_of_the_current_entry_are_summarised_by_budget(merge, tmp_path):
    files = [
        write(tmp_path, "a.json", [run(merge, 0, 0.8)]),
        write(tmp_path, "b.json", [run(merge, 1, 0.9), run(merge, 0, 0.5, env_steps=10_002_432)]),
        write(tmp_path, "c.json", [run(merge, 0, 0.7, method="fdmarl")]),
    ]
    report = merge.merge_reports(files, since=None)
    five = report["summary"]["3m"]["ia2c"]["5000000"]
    assert five["seeds"] == [0, 1] and five["mean"] == pytest.approx(0.85) and five["content_values"] is None
    assert report["summary"]["3m"]["ia2c"]["10000000"]["win_rates"] == [0.5]
    assert report["summary"]["3m"]["fdmarl"]["5000000"]["content_values"] == [0.02]
    assert report["excluded"] == [] and report["focus_fire_win_rate"] == {"3m": 0.6}
    assert "curve" not in report["runs"][0] and report["runs"][0]["source"].endswith("a.json")


def test_runs_that_do_not_measure_the_entry_are_excluded_with_the_reason(merge, tmp_path):
    files = [
        write(tmp_path, "a.json", [run(merge, 0, 0.8), run(merge, 1, 0.3, n_envs="512")]),
        write(tmp_path, "b.json", [run(merge, 2, 0.9)], modified=["M sb3_fdmarl/team/loop.py"]),
        write(tmp_path, "c.json", [run(merge, 0, 0.1)]),
        tmp_path / "diagnosis.json",
    ]
    files[-1].write_text(json.dumps({"teams": {}}))
    report = merge.merge_reports(files, since=None)
    assert [r["seed"] for r in report["runs"]] == [0] and report["runs"][0]["win_rate"] == 0.8
    reasons = {(e["source"].rsplit("/", 1)[-1], e["seed"]): e["reason"] for e in report["excluded"]}
    assert "n_envs 512 (entry 128)" in reasons[("a.json", 1)]
    assert "modified tracked files" in reasons[("b.json", 2)]
    assert "duplicate" in reasons[("c.json", 0)]
    assert report["skipped_files"] == [str(files[-1])]


def test_adapter_speeds_are_medians_of_the_files_that_measured_each_kind(merge, tmp_path):
    files = [
        write(tmp_path, "a.json", [], speed={"batched": 10.0, "per_copy_loop": 1.0}),
        write(tmp_path, "b.json", [], speed={"batched": 30.0, "per_copy_loop": 3.0, "jaxmarl_scan": 40.0}),
        write(tmp_path, "c.json", [], speed={"batched": 20.0, "per_copy_loop": 2.0, "jaxmarl_scan": 60.0}),
    ]
    speeds = merge.merge_reports(files, since=None)["adapter_speed_16_copies"]["3m"]
    assert speeds == {"batched": 20.0, "per_copy_loop": 2.0, "jaxmarl_scan": 50.0}
