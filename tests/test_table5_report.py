"""Table V's cells read their setting's files: learners by kind, scripted references from any file of the setting."""

import json

import pytest

from benchmarks.reports import table5_report


@pytest.fixture
def results_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(table5_report, "RESULTS_DIR", tmp_path)
    return tmp_path


def test_cells_average_seeds_and_rewarded_agents(results_dir):
    task = "grid_meet_v2-8x8"
    for seed, success in enumerate((0.9, 0.7)):
        learner = dict(task=task, method="ia2c", seed=seed, kind="learner", success=success, trajectory_difference=1.0 + seed,
                       agent_returns={"alpha": 10.0 * (seed + 1), "beta": 0.0})  # fmt: skip
        reference = dict(task=task, method="random", seed=seed, kind="reference", success=0.4, **{"return": 30.0})
        name = table5_report.file_name(8, "nodist", "alpha", "ia2c", seed)
        (results_dir / name).write_text(json.dumps({"runs": [learner, reference]}))
    ia2c = next(row for row in table5_report.ROWS if row.method == "ia2c")
    random = next(row for row in table5_report.ROWS if row.method == "random")
    assert table5_report.cell(ia2c, 8, "nodist", "alpha", "success") == "80.0 ± 14.1 (2)"
    assert table5_report.cell(ia2c, 8, "nodist", "alpha", "trajectory_difference") == "1.50 ± 0.71 (2)"
    assert table5_report.cell(ia2c, 8, "nodist", "alpha", "average_reward") == "15.00 ± 7.07 (2)"  # alpha's return only
    assert table5_report.cell(random, 8, "nodist", "alpha", "average_reward") == "30.00 ± 0.00 (2)"
    assert table5_report.cell(ia2c, 8, "nodist", "both", "success") == "-"  # another setting's files
    assert table5_report.cell(ia2c, 8, "dist", "alpha", "success") == "-"
    page = table5_report.page()
    assert "| 42.17 | 80.0 ± 14.1 (2) |" not in page  # the paper's numbers are its both-rewarded table only
    assert "| independent A3C (ours: `ia2c`) | 56.86 | - | 42.17 | - |" in page


def test_content_curves_and_speeds_read_the_files(results_dir):
    task = "grid_meet_v2-16x16"
    for seed, (success, content) in enumerate(((0.8, 0.3), (0.6, 0.1))):
        curve = dict(episodes=100, env_steps=[200_004, 400_008, 1_000_020], success_deterministic=[0.1, 0.3 + seed, 0.5])
        run = dict(task=task, method="fdmarl", seed=seed, kind="learner", success=success, content_value=content,
                   curve=curve, env_steps_per_s=1000.0 * (seed + 1))  # fmt: skip
        (results_dir / table5_report.file_name(16, "dist", "both", "paper", seed)).write_text(json.dumps({"runs": [run]}))
    paper = next(row for row in table5_report.ROWS if row.kind == "paper")
    assert table5_report.cell(paper, 16, "dist", "both", "success") == "70.0 ± 14.1 (2), content 20.0"
    assert table5_report.curve_table(16, "dist", "both")[2] == (
        "| comm. length 8 (`fdmarl`) | 10.0 (2) | 80.0 (2) | - | - | 50.0 (2) |"  # 600k, 800k: not recorded
    )
    assert table5_report.curve_table(16, "nodist", "both") == []
    assert "| comm. length 8 (`fdmarl`) | - | 1,500 | - |" in table5_report.training_speed_table()
    speed = dict(n_envs=16, repeats=3, steps=100, results=[
        dict(env_id="grid_meet_v2-8x8", median_loop_steps_per_s=1000.0, median_batched_steps_per_s=6000.0)])  # fmt: skip
    (results_dir / table5_report.SPEED_FILE).write_text(json.dumps(speed))
    page = table5_report.page()
    assert "| `grid_meet_v2-8x8` | 1,000 | 6,000 | 6.0x |" in page and "### 16x16 dist., both rewarded" in page
