"""The Cleanup page (the paper's Fig. 10) reads its cells from the result files."""

import json

import pytest

from benchmarks.reports import cleanup_report


@pytest.fixture
def results_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(cleanup_report, "RESULTS_DIR", tmp_path)
    return tmp_path


def _write(results_dir, kind: str, method: str, seed: int, **run) -> None:
    record = dict(task="cleanup", method=method, seed=seed, kind="learner", eval_episodes=20, **run)
    (results_dir / cleanup_report.file_name(kind, seed)).write_text(json.dumps({"runs": [record]}))


def test_cells_and_curves_average_the_seeds(results_dir):
    for seed, (reward, content) in enumerate(((40.0, 6.0), (20.0, 2.0))):
        curve = dict(env_steps=[400_020, 2_000_100], return_deterministic=[reward / 4, reward])
        _write(results_dir, "grounded_c16", "fdmarl_grounded", seed, content_value=content, curve=curve,
               env_steps_per_s=400.0 + seed, **{"return": reward})  # fmt: skip
    _write(results_dir, "ia2c", "ia2c", 0, content_value=0.0, **{"return": 5.0})
    rows = {row.kind: row for row in cleanup_report.ROWS}
    assert cleanup_report.reward_cell(rows["grounded_c16"]) == "30.0 ± 14.1 (2)"
    assert cleanup_report.content_cell(rows["grounded_c16"]) == "4.0 ± 2.8 (2)"
    assert cleanup_report.speed_cell(rows["grounded_c16"]) == "400"  # the median of 400 and 401, rounded
    assert cleanup_report.content_cell(rows["ia2c"]) == "-"  # no channel
    assert cleanup_report.reward_cell(rows["paper"]) == "-"
    assert cleanup_report.curve_table()[2] == "| grounded channel (`fdmarl_grounded`) | 7.5 (2) | - | - | - | 30.0 (2) |"
    page = cleanup_report.page()
    assert "| independent A2C (`ia2c`) | 5.0 (1) | - | - |" in page and "on 20 evaluation episodes" in page
