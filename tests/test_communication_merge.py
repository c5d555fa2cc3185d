"""``benchmarks/reports/communication_merge.py``: one report over result files, refusing runs that are not one method."""

import json

import pytest
from helpers import benchmark_module


@pytest.fixture(scope="module")
def merge():
    with benchmark_module("reports.communication_merge") as module:
        yield module


def learner(seed, method="ia2c", timesteps=1000, overrides=None, success=0.5):
    return dict(
        task="grid_meet_v1-8x8", kind="learner", method=method, seed=seed, timesteps=timesteps, eval_episodes=2,
        overrides=overrides or {}, env_overrides={}, success=success, content_value=0.0,
    )  # fmt: skip


def write(tmp_path, name, runs):
    path = tmp_path / name
    path.write_text(json.dumps({"runs": runs}))
    return path


def test_runs_of_several_files_are_summarised_together(merge, tmp_path):
    files = [write(tmp_path, "a.json", [learner(0, success=0.4)]), write(tmp_path, "b.json", [learner(1, success=0.6)])]
    runs = merge.load_runs(files)
    assert merge.check_consistent(runs) == {"grid_meet_v1-8x8": 1000}
    row = merge.summarize(runs)["grid_meet_v1-8x8"]["ia2c"]
    assert row["seeds"] == [0, 1] and row["success"]["mean"] == pytest.approx(0.5) and row["success"]["n"] == 2


@pytest.mark.parametrize("other", [dict(timesteps=2000), dict(overrides={"comm_dim": 16})])
def test_runs_with_other_settings_are_refused(merge, tmp_path, other):
    runs = merge.load_runs([write(tmp_path, "a.json", [learner(0), learner(1, **other)])])
    with pytest.raises(SystemExit, match="grid_meet_v1-8x8"):
        merge.check_consistent(runs)


def test_a_merged_report_merges_again_with_its_sources(merge, tmp_path):
    source = write(tmp_path, "a.json", [learner(0)])
    merged = write(tmp_path, "merged.json", merge.load_runs([source]))
    assert len(merge.load_runs([merged, source])) == 1


def test_runs_of_one_task_with_other_env_kwargs_are_refused(merge, tmp_path):
    other = dict(learner(1, method="fdmarl_grounded"), env_overrides={"slack": 1})
    runs = merge.load_runs([write(tmp_path, "a.json", [learner(0), other])])
    with pytest.raises(SystemExit, match="env-kwargs"):
        merge.check_consistent(runs)


def test_two_different_runs_of_one_seed_are_refused(merge, tmp_path):
    files = [write(tmp_path, "a.json", [learner(0, success=0.4)]), write(tmp_path, "b.json", [learner(0, success=0.6)])]
    with pytest.raises(SystemExit, match="two different runs"):
        merge.load_runs(files)
