"""``benchmarks/reports/paired_comparison.py``: learner runs paired by task and seed across result files."""

import json
import math

import pytest
from helpers import benchmark_module


@pytest.fixture(scope="module")
def paired():
    with benchmark_module("reports.paired_comparison") as module:
        yield module


def write_result(path, runs):
    path.write_text(json.dumps({"runs": runs}))
    return path


def learner(method, seed, success, content=0.0, task="traffic_junction_v1-easy"):
    return dict(kind="learner", task=task, method=method, seed=seed, success=success, content_value=content)


def test_runs_pair_by_task_and_seed_and_references_are_ignored(paired, tmp_path):
    a = write_result(
        tmp_path / "a.json",
        [learner("fdmarl", 0, 0.8, 0.3), learner("fdmarl", 1, 0.6, 0.1), learner("fdmarl", 5, 0.9)]
        + [dict(kind="reference", task="traffic_junction_v1-easy", method="always_gas", seed=0, success=0.5)],
    )
    b = write_result(tmp_path / "b.json", [learner("ia2c", 1, 0.5), learner("ia2c", 0, 0.7), learner("ia2c", 7, 0.1)])
    rows = paired.paired_rows(paired.learner_runs([a], "a"), paired.learner_runs([b], "b"), "success")
    task_rows = rows["traffic_junction_v1-easy"]
    assert [row["seed"] for row in task_rows] == [0, 1]
    assert [row["difference"] for row in task_rows] == pytest.approx([0.1, 0.1])
    summary = paired.summarize_pairs(task_rows)
    assert summary["n"] == 2
    assert summary["a_mean"] == pytest.approx(0.7) and summary["b_mean"] == pytest.approx(0.6)
    assert summary["difference_std"] == pytest.approx(0.0, abs=1e-12)
    assert summary["a_content_value_mean"] == pytest.approx(0.2)


def test_standard_error_is_the_std_of_differences_over_root_n(paired):
    rows = [dict(difference=d, a=d, b=0.0, a_content_value=None) for d in (0.0, 0.1, 0.2, 0.5)]
    summary = paired.summarize_pairs(rows)
    expected_std = math.sqrt(sum((d - 0.2) ** 2 for d in (0.0, 0.1, 0.2, 0.5)) / 3)
    assert summary["difference_std"] == pytest.approx(expected_std)
    assert summary["difference_standard_error"] == pytest.approx(expected_std / 2)
    assert math.isnan(summary["a_content_value_mean"])


def test_two_runs_of_one_seed_on_a_side_is_an_error_naming_both_files(paired, tmp_path):
    first = write_result(tmp_path / "first.json", [learner("fdmarl", 3, 0.8)])
    second = write_result(tmp_path / "second.json", [learner("fdmarl", 3, 0.7)])
    with pytest.raises(SystemExit, match=r"seed 3 .*first\.json and .*second\.json"):
        paired.learner_runs([first, second], "a")
