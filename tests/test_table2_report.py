"""Table II's cells read the runs of their method and task from the files they name, and only those."""

import json

import pytest

from benchmarks.reports import result_cells, table2_report


@pytest.fixture
def results_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(result_cells, "RESULTS_DIR", tmp_path)
    monkeypatch.setattr(table2_report, "RESULTS_DIR", tmp_path)
    return tmp_path


def write(folder, name, runs):
    (folder / name).write_text(json.dumps({"runs": runs}))


def run(method, seed, success, content=None, task="traffic_junction_v1-easy", **extra):
    record = dict(task=task, method=method, seed=seed, kind="learner", success=success, env_steps_per_s=1000.0 * (seed + 1))
    return {**record, **({} if content is None else {"content_value": content}), **extra}


def test_cells_summarise_their_methods_runs_and_show_the_paper_beside(results_dir):
    curve = {"env_steps": [200_000, 400_000], "success_deterministic": [0.5, 0.7]}
    for seed, success in enumerate((0.8, 0.9)):
        write(results_dir, f"centralized_tj_easy_2M_seed{seed}.json", [
            run("ic3net", seed, success, content=0.1 * (seed + 1), curve=curve),
            run("commnet", seed, 0.5, content=0.0),
            run("ic3net", seed, 0.0, task="traffic_junction_v1-medium"),
        ])  # fmt: skip
    write(results_dir, "communication_tj_ia2c_seed0_2M.json", [run("ia2c", 0, 0.6, content=0.3)])
    rows = {row.title: row for row in table2_report.ROWS}
    assert table2_report.ours(rows["IC3"], "easy") == "85.0 ± 7.1 (2), content 15.0"
    assert table2_report.ours(rows["CommNet"], "easy") == "50.0 ± 0.0 (2), content 0.0"
    assert table2_report.ours(rows["IC3"], "medium") == "-"  # those runs are in the easy files only
    assert table2_report.ours(rows["IC"], "easy") == "60.0 (1)"  # no content for a learner without a channel
    assert table2_report.ours(rows["IC2"], "easy") == "not built"
    assert table2_report.paper(rows["IC3"], "hard") == "72.4 ± 9.6"
    page = table2_report.page()
    assert "| IC3 | 93.0 ± 3.7 | 85.0 ± 7.1 (2), content 15.0 | 89.3 ± 2.5 | - |" in page
    assert "| IC3 | 50.0 (2) | 70.0 (2) | - |" in page  # the curve's points at 0.2M and 0.4M
    assert "| IC3 | 1,500 | - | - |" in page  # median env steps/s


def test_a_curve_point_is_the_nearest_within_one_percent():
    from benchmarks.reports.result_cells import curve_point

    run = {"curve": {"env_steps": [100_002, 200_004, 396_000], "success_deterministic": [0.1, 0.2, 0.4]}}
    assert curve_point(run, 200_000) == 0.2  # 4 steps past: a rollout's multiple
    assert curve_point(run, 400_000) == 0.4  # 1 % below
    assert curve_point(run, 800_000) is None


def test_reference_cells_read_the_references_file_of_their_difficulty(results_dir):
    gas = dict(task="traffic_junction_v1-hard", method="always_gas", seed=0, kind="reference", success=0.06)
    learner = dict(gas, method="informed", kind="learner", success=0.5)  # a learner's run is not a reference
    write(results_dir, table2_report.reference_file("hard"), [gas, learner])
    assert table2_report.reference_file("easy") == "communication_tj_references_seed0_2M.json"
    assert table2_report.reference_cell("always_gas", "hard") == "6.0"
    assert table2_report.reference_cell("informed", "hard") == "-"
    assert table2_report.reference_cell("always_gas", "medium") == "-"
    assert "| always gas (no learning) | - | - | 6.0 |" in table2_report.reference_table()
