"""The notebooks run top to bottom with nbclient on tiny log folders made here; committed copies hold no outputs."""

import json
import os
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

REPO_ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO_ROOT / "notebooks"
ENV_ID = "grid_meet-8x8"
TINY = ["--env", ENV_ID, "-params", "n_envs:2", "n_steps:8", "policy_kwargs:{net_arch: [16]}", "--log-interval", "1"]
NOTEBOOK_NAMES = ["learning_curves", "results_tables", "optuna_study", "influence_analysis"]


def run_train(*args: str) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "zoo.train", *args]
    result = subprocess.run(command, cwd=REPO_ROOT, capture_output=True, text=True, env=env, timeout=180)
    assert result.returncode == 0, result.stderr


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, str]:
    """Two seeds of a tiny fdmarl run, a 2-trial study and one benchmark result file."""
    root = tmp_path_factory.mktemp("notebook_inputs")
    logs = root / "logs"
    for seed in ("0", "1"):
        run_train("--algo", "fdmarl", "-n", "512", "-f", str(logs), "--seed", seed, *TINY, "--eval-freq", "128")
    run_train(
        "--algo", "fdmarl", "-n", "128", "-f", str(root / "study"), "--seed", "0", *TINY, "--optimize", "--n-trials", "2",
        "--n-evaluations", "2", "--eval-episodes", "1", "--sampler", "random", "--pruner", "none",
    )  # fmt: skip
    results = root / "results"
    results.mkdir()
    # Files in the format benchmarks/runners/grid_meet.py and benchmarks/runners/traffic_junction.py write (the keys read).
    grid_row = {
        "variant": "fdmarl", "distance_reward": False, "n_seeds": 3, "success_rate": {"mean": 0.9, "std": 0.02},
        "trajectory_difference": {"mean": 1.25, "std": 0.5}, "mean_episode_reward": {"mean": 40.0, "std": 2.5},
    }  # fmt: skip
    grid = {"settings": {"size": 8}, "summary": {"deterministic": [grid_row], "stochastic": []}}
    (results / "grid_meet.json").write_text(json.dumps(grid))
    traffic = {
        "settings": {"env_id": "traffic_junction-easy", "seeds": [0, 1, 2]},
        "summary": {"fdmarl": {"success": {"mean": 0.75, "std": 0.1}}, "always_gas": {"success": {"mean": 0.52, "std": 0.01}}},
    }  # fmt: skip
    (results / "traffic_junction.json").write_text(json.dumps(traffic))
    ablation = {
        "settings": {"env_id": "traffic_junction-easy", "seeds": [0, 1]},
        "summary": {"fdmarl_noinf": {"success": {"mean": 0.6, "std": 0.05}}},
    }
    (results / "traffic_junction_noinf.json").write_text(json.dumps(ablation))
    return {
        "ZOO_LOG_FOLDERS": str(logs),
        "ZOO_RUN_FOLDER": str(logs / "fdmarl" / f"{ENV_ID}_1"),
        "ZOO_N_EPISODES": "3",
        "ZOO_RESULTS_DIR": str(results),
        "ZOO_OPTUNA_STORAGE": f"sqlite:///{root / 'study' / 'fdmarl' / 'optuna.db'}",
        "ZOO_STUDY_NAME": f"fdmarl_{ENV_ID}",
        "ZOO_REPO_ROOT": str(REPO_ROOT),
        "MPLBACKEND": "Agg",
    }


# Appended to the executed copy: checks of the notebook's own variables, so a notebook that runs but computes
# nothing useful fails.
CHECKS = {
    "learning_curves": """
assert sorted(len(group) for group in groups.values()) == [2]
curve = team_curves[("grid_meet-8x8", "fdmarl", "team_return")]
assert (curve["n"] == 2).all() and (curve["std"] >= 0).all() and curve["timesteps"].min() == 128
assert ("grid_meet-8x8", "fdmarl", "success") in team_curves
assert {key[2] for key in agent_curves} == {"alpha", "beta"}
""",
    "results_tables": """
assert table_2.loc["FD-MARL", "easy (ours)"] == "75.0 ± 10.0 (3 seeds)" and table_2.loc["FD-MARL", "hard (paper)"] == "73.70"
assert table_2.loc["always gas (scripted)", "easy (ours)"] == "52.0 ± 1.0 (3 seeds)"
assert table_2.loc["FD-MARL, no influence", "easy (ours)"] == "60.0 ± 5.0 (2 seeds)"
assert table_2.loc["independent A2C", "easy (ours)"] == "missing" and table_2.loc["FD-MARL", "medium (ours)"] == "missing"
row = table_5.loc[("8x8", False, "FD-MARL")]
assert row["success % (ours)"] == "90.0 ± 2.0 (3 seeds)" and row["success % (paper)"] == "92.31"
assert row["trajectory difference (ours)"] == "1.2 ± 0.5 (3 seeds)"
assert row["reward per agent (ours)"] == "40.0 ± 2.5 (3 seeds)"
assert table_5.loc[("32x32", True, "independent A2C"), "success % (paper)"] == "42.16"
assert table_5.loc[("16x16", True, "FD-MARL"), "success % (ours)"] == "missing"
""",
    "optuna_study": """
assert len(trials) == 2 and len(completed) == 2
assert set(importances) >= {"comm_dim", "influence_coef", "learning_rate"}
""",
    "influence_analysis": """
assert list(influence.index) == ["alpha", "beta"] and (influence.to_numpy() >= 0).all()
assert influence.loc["alpha", "alpha"] == 0 and influence.to_numpy().sum() > 0
assert message_stats.shape == (2 * team.comm_dim, 3) and (message_stats["mean |c|"] <= 1).all()
assert moc_prediction.shape == oracle.shape == (N_COUNTERFACTUALS, team.comm_dim)
assert list(probe.index) == [(a, m) for m in ("mean", "sampled") for a in agents] and probe["R² null"].abs().max() < 0.5
""",
}


@pytest.mark.parametrize("name", NOTEBOOK_NAMES)
def test_notebook_runs(name: str, inputs: dict[str, str], monkeypatch: pytest.MonkeyPatch):
    for key, value in inputs.items():
        monkeypatch.setenv(key, value)
    notebook = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    assert "parameters" in notebook.cells[1].metadata.get("tags", [])
    notebook.cells.append(nbformat.v4.new_code_cell(CHECKS[name]))
    NotebookClient(notebook, timeout=180, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
    errors = [output for cell in notebook.cells for output in cell.get("outputs", []) if output.output_type == "error"]
    assert not errors


@pytest.mark.parametrize("name", NOTEBOOK_NAMES)
def test_committed_notebook_has_no_outputs(name: str):
    notebook = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    nbformat.validate(notebook)
    for cell in notebook.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, f"{name}.ipynb keeps outputs: clear them"
