"""zoo scripts run as subprocesses with tiny budgets (as rl-zoo's tests do), plus in-process checks of the YAML files."""

import importlib.util
import inspect
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest
import yaml
from PIL import Image
from stable_baselines3 import A2C

from sb3_fdmarl import FDMARL, CommA2C
from sb3_fdmarl.envs.registry import SHIPPED_IDS
from sb3_fdmarl.envs.traffic_junction_v0 import LAYOUTS
from zoo.algos import ALGO_CATALOGUE, ALGOS, method_of
from zoo.enjoy import evaluation_env
from zoo.envs import make_env_fn
from zoo.exp_manager import ExperimentManager
from zoo.hyperparams import INFLUENCE_KEYS, allowed_keys, hyperparams_file, load_hyperparams, team_arguments, validate
from zoo.train import parse_args
from zoo.utils import ZooError, parse_value

REPO_ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "grid_meet-8x8"
TJ_ID = "traffic_junction-easy"
TINY = ["-params", "n_envs:2", "n_steps:8", "policy_kwargs:{net_arch: [16]}", "--log-interval", "1", "--seed", "0"]
SUBPROCESS_ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def run_zoo(script: str, *args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", f"zoo.{script}", *args],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=SUBPROCESS_ENV,
    )


def check_ok(result: subprocess.CompletedProcess) -> None:
    assert result.returncode == 0, f"exit code {result.returncode}\nstdout:\n{result.stdout}\nstderr:\n{result.stderr}"


def progress_timesteps(path: Path) -> np.ndarray:
    return pd.read_csv(path)["time/total_timesteps"].to_numpy()


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> Path:
    """One tiny fdmarl run with evaluations and checkpoints, shared by the train and enjoy tests."""
    log_folder = tmp_path_factory.mktemp("logs")
    result = run_zoo(
        "train", "--algo", "fdmarl", "--env", ENV_ID, "-n", "512", "-f", str(log_folder), *TINY,
        "--eval-freq", "128", "--eval-episodes", "3", "--n-eval-envs", "2", "--save-freq", "256",
    )  # fmt: skip
    check_ok(result)
    return log_folder / "fdmarl" / f"{ENV_ID}_1"


def test_train_writes_the_zoo_layout(trained_run: Path):
    params = trained_run / ENV_ID
    config = yaml.safe_load((params / "config.yml").read_text())
    assert config["n_envs"] == 2 and config["n_steps"] == 8 and config["n_timesteps"] == 512
    assert config["policy_kwargs"] == {"net_arch": [16]} and config["env_kwargs"] == {"distance_reward": True}
    args = yaml.safe_load((params / "args.yml").read_text())
    assert args["algo"] == "fdmarl" and args["env"] == ENV_ID and args["seed"] == 0
    assert (params / "command.txt").read_text().startswith("python -m zoo.train --algo fdmarl")

    manifest = json.loads((trained_run / "team" / "manifest.json").read_text())
    assert manifest["num_timesteps"] == 512 and manifest["comm_dim"] == 8 and manifest["possible_agents"] == ["alpha", "beta"]
    assert (trained_run / "best_team" / "manifest.json").is_file()
    checkpoints = sorted(path.name for path in (trained_run / "checkpoints").iterdir())
    assert checkpoints == ["team_256_steps", "team_512_steps"]

    with np.load(trained_run / "evaluations.npz") as data:
        np.testing.assert_array_equal(data["timesteps"], [128, 256, 384, 512])
        assert data["results"].shape == data["ep_lengths"].shape == data["successes"].shape == (4, 3)
        assert data["agent_results"].shape == (4, 2, 3)
        np.testing.assert_allclose(data["agent_results"].sum(axis=1), data["results"])
        assert set(np.unique(data["successes"])) <= {0.0, 1.0}
        assert ((data["ep_lengths"] >= 1) & (data["ep_lengths"] <= 32)).all()
        eval_means = data["results"].mean(axis=1)
    team_progress = pd.read_csv(trained_run / "progress.csv")
    np.testing.assert_allclose(team_progress["eval/mean_reward"], eval_means)
    np.testing.assert_array_equal(team_progress["time/total_timesteps"], [128, 256, 384, 512])

    for agent_id in ("alpha", "beta"):
        progress = pd.read_csv(trained_run / "agents" / agent_id / "progress.csv")
        np.testing.assert_array_equal(progress["time/total_timesteps"], np.arange(16, 513, 16))
        assert (progress["comm/influence_coef"] == 1.0).all()  # hyperparams/fdmarl.yml, grid_meet-8x8
        assert (progress["comm/influence_mean"] >= 0).all()
        assert progress["train/value_loss"].notna().sum() == len(progress) - 1  # train/* of a rollout shows in the next dump


@pytest.mark.parametrize(
    ("algo", "comm_dim", "influence_coef"),
    [("fdmarl_noinf", 8, None), ("fdmarl_grounded", 16, None), ("fdmarl_grounded_influence", 16, 1.0), ("ia2c", 0, None)],
)
def test_train_every_algo(tmp_path: Path, algo: str, comm_dim: int, influence_coef: float | None):
    for run in (1, 2):  # a second run gets the next run id
        check_ok(run_zoo("train", "--algo", algo, "--env", ENV_ID, "-n", "64", "-f", str(tmp_path), *TINY, "--eval-freq", "0"))
        run_folder = tmp_path / algo / f"{ENV_ID}_{run}"
        assert json.loads((run_folder / "team" / "manifest.json").read_text())["comm_dim"] == comm_dim
    assert not (run_folder / "evaluations.npz").exists()
    progress = pd.read_csv(run_folder / "agents" / "alpha" / "progress.csv")
    if influence_coef is None:  # no loss uses an influence: none is estimated
        assert not [column for column in progress.columns if column.startswith("comm/")]
    else:
        assert (progress["comm/influence_coef"] == influence_coef).all()
        assert (progress["comm/influence_mean"] >= 0).all()


def test_enjoy_reproduces_the_training_evaluation(trained_run: Path, tmp_path: Path):
    gif, summary = tmp_path / "episode.gif", tmp_path / "summary.json"
    result = run_zoo(
        "enjoy", "--algo", "fdmarl", "--env", ENV_ID, "-f", str(trained_run.parents[1]), "--load-checkpoint", "512",
        "--n-episodes", "3", "--render-gif", str(gif), "--json", str(summary),
    )  # fmt: skip
    check_ok(result)
    evaluation = json.loads(summary.read_text())
    with np.load(trained_run / "evaluations.npz") as data:
        # the checkpoint at 512 steps was saved right after the evaluation at 512 steps, on the same episode seeds
        assert evaluation["episode_return"]["mean"] == pytest.approx(data["results"][-1].mean())
        assert evaluation["metrics"]["success"]["mean"] == pytest.approx(data["successes"][-1].mean())
        first_length = int(data["ep_lengths"][-1][0])
    assert evaluation["num_timesteps"] == 512 and evaluation["n_episodes"] == 3
    assert "team return:" in result.stdout
    with Image.open(gif) as image:
        # reset frame + one per step of the first evaluation episode; Pillow merges identical consecutive frames
        # (agents standing still) into one with their durations summed, so count frames by duration
        durations = []
        for index in range(image.n_frames):
            image.seek(index)
            durations.append(image.info["duration"])
        assert sum(durations) == (first_length + 1) * 200  # the default --fps 5: 200 ms a frame
        assert image.size == (64, 64)

    side_by_side = tmp_path / "new" / "folder" / "side_by_side.json"  # enjoy creates the folders
    result = run_zoo(
        "enjoy", "--algo", "fdmarl", "--env", ENV_ID, "-f", str(trained_run.parents[1]), "--load-checkpoint", "512",
        "--n-episodes", "3", "--n-envs", "3", "--json", str(side_by_side),
    )  # fmt: skip
    check_ok(result)
    # training evaluated on 2 copies side by side, enjoy on 1 and on 3: the same deterministic episodes
    assert json.loads(side_by_side.read_text())["episode_return"] == evaluation["episode_return"]

    missing = run_zoo("enjoy", "--algo", "fdmarl", "--env", ENV_ID, "-f", str(trained_run.parents[1]), "--exp-id", "9")
    assert missing.returncode == 2 and "does not exist" in missing.stderr and "Traceback" not in missing.stderr


def test_resume_with_a_ray_address_goes_on_on_that_cluster(trained_run: Path):
    """A cluster's address can change between sessions: ``--resume RUN --ray-address ADDRESS`` uses the new one."""
    kept = ExperimentManager.from_run_folder(str(trained_run), "resume")
    assert kept.arguments.team_kwargs["engine"] == "stacked"  # what the run trained on
    moved = ExperimentManager.from_run_folder(str(trained_run), "resume", ray_address="10.0.0.2:6379")
    assert moved.arguments.team_kwargs["engine"] == "ray"
    assert moved.arguments.team_kwargs["engine_options"] == {"address": "10.0.0.2:6379"}
    assert moved.arguments.team_kwargs["policy_kwargs"] == kept.arguments.team_kwargs["policy_kwargs"]


def test_resume_after_kill(tmp_path: Path):
    run_folder = tmp_path / "fdmarl" / f"{ENV_ID}_1"
    agent_progress = run_folder / "agents" / "alpha" / "progress.csv"
    command = [
        sys.executable, "-m", "zoo.train", "--algo", "fdmarl", "--env", ENV_ID, "-n", "3072", "-f", str(tmp_path), *TINY,
        "--eval-freq", "256", "--eval-episodes", "2", "--save-freq", "1024", "--verbose", "0",
    ]  # fmt: skip
    process = subprocess.Popen(command, cwd=REPO_ROOT, env=SUBPROCESS_ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    # kill once the first checkpoint exists and the logs have gone past it, so the resumed run must drop those rows
    while time.time() < deadline and process.poll() is None:
        checkpointed = (run_folder / "checkpoints" / "team_1024_steps").is_dir() and agent_progress.is_file()
        if checkpointed and progress_timesteps(agent_progress).max() >= 1200:
            break
        time.sleep(0.02)
    assert process.poll() is None, f"the run ended before it could be killed: {process.stderr.read().decode()}"
    process.kill()
    process.wait()
    assert not (run_folder / "team").exists()
    checkpoints = sorted(int(path.name.split("_")[1]) for path in (run_folder / "checkpoints").iterdir())
    assert progress_timesteps(agent_progress).max() > checkpoints[-1]

    check_ok(run_zoo("train", "--resume", str(run_folder)))
    assert json.loads((run_folder / "team" / "manifest.json").read_text())["num_timesteps"] == 3072
    for progress in (agent_progress, run_folder / "progress.csv"):
        timesteps = progress_timesteps(progress)
        assert (np.diff(timesteps) > 0).all(), f"{progress} has repeated or unordered rows: {timesteps}"
    np.testing.assert_array_equal(progress_timesteps(agent_progress), np.arange(16, 3073, 16))
    with np.load(run_folder / "evaluations.npz") as data:
        np.testing.assert_array_equal(data["timesteps"], np.arange(256, 3073, 256))
    assert {path.name for path in (run_folder / "checkpoints").iterdir()} == {f"team_{n}_steps" for n in (1024, 2048, 3072)}
    commands = (run_folder / ENV_ID / "command.txt").read_text().splitlines()
    assert len(commands) == 2 and commands[1] == f"python -m zoo.train --resume {run_folder}"

    again = run_zoo("train", "--resume", str(run_folder))
    assert again.returncode == 2 and "already finished" in again.stderr


def test_resumed_evaluations_keep_the_uninterrupted_schedule(tmp_path: Path):
    from zoo.callbacks import TeamEvalCallback

    timesteps = np.array([1504, 3008])
    results = np.array([[1.0, 2.0], [3.0, 5.0]])
    np.savez(tmp_path / "evaluations.npz", timesteps=timesteps, results=results, ep_lengths=np.ones((2, 2), dtype=int))
    callback = TeamEvalCallback(lambda: None, eval_freq=1500, log_path=str(tmp_path))
    callback.restore(2016)  # a checkpoint between the two evaluations: the next one is due 1500 steps after 1504
    assert callback.last_eval_timestep == 1504 and callback.evaluations["timesteps"] == [1504]
    assert callback.best_mean_reward == callback.last_mean_reward == 1.5
    callback.restore(1008)  # before the first evaluation: due at 1500, as in the uninterrupted run
    assert callback.last_eval_timestep == 0 and callback.evaluations["timesteps"] == []
    unlogged = TeamEvalCallback(lambda: None, eval_freq=1500, log_path=None)
    unlogged.restore(2016)
    assert unlogged.last_eval_timestep == 2016


def test_optimize_continues_the_study(tmp_path: Path):
    command = [
        "--algo", "fdmarl", "--env", ENV_ID, "-n", "128", "-f", str(tmp_path), *TINY, "--optimize", "--n-trials", "2",
        "--n-evaluations", "2", "--eval-episodes", "2", "--sampler", "random", "--pruner", "none",
    ]  # fmt: skip
    for n_trials in (2, 4):
        check_ok(run_zoo("train", *command))
        report = pd.read_csv(tmp_path / "fdmarl" / f"report_fdmarl_{ENV_ID}.csv")
        assert len(report) == n_trials and (report["state"] == "COMPLETE").all()
    assert report["number"].tolist() == [0, 1, 2, 3]
    assert report["value"].notna().all() and (report["value"] > -32 * 2 * 11).all()  # above the worst possible team return
    assert set(report["params_comm_dim"]) <= {2, 4, 8, 16, 18}
    assert ((report["params_influence_coef"] >= 1e-3) & (report["params_influence_coef"] <= 1.0)).all()
    assert report["params_learning_rate"].nunique() == 4  # the continued study did not repeat the first samples

    study = optuna.load_study(study_name=f"fdmarl_{ENV_ID}", storage=f"sqlite:///{tmp_path / 'fdmarl' / 'optuna.db'}")
    assert len(study.trials) == 4
    best_file = tmp_path / "fdmarl" / f"best_fdmarl_{ENV_ID}.yml"
    best = load_hyperparams("fdmarl", ENV_ID, conf_file=str(best_file))  # ready to paste: it validates as an entry
    assert best["comm_dim"] == study.best_params["comm_dim"]
    assert best["influence_coef"] == pytest.approx(study.best_params["influence_coef"])
    assert best["n_envs"] == 2 and best["policy_kwargs"] == {"net_arch": [16]}
    assert best["n_timesteps"] == load_hyperparams("fdmarl", ENV_ID)["n_timesteps"]  # the entry's budget, not -n 128


def test_optimize_journal_storage(tmp_path: Path):
    journal = tmp_path / "studies" / "study.log"  # a folder that does not exist yet
    command = [
        "--env", ENV_ID, "-n", "64", "-f", str(tmp_path), *TINY, "--optimize", "--n-trials", "1",
        "--n-evaluations", "1", "--eval-episodes", "1", "--storage", str(journal), "--study-name", "shared",
    ]  # fmt: skip
    check_ok(run_zoo("train", "--algo", "ia2c", *command))
    check_ok(run_zoo("train", "--algo", "ia2c", *command))
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(journal)))
    study = optuna.load_study(study_name="shared", storage=storage)
    assert len(study.trials) == 2 and "comm_dim" not in study.trials[0].params
    assert study.user_attrs == {"algo": "ia2c", "env": ENV_ID}
    assert len(pd.read_csv(tmp_path / "ia2c" / "report_shared.csv")) == 2

    other_algo = run_zoo("train", "--algo", "fdmarl", *command)  # its best trial would be an ia2c entry
    assert other_algo.returncode == 2 and "Traceback" not in other_algo.stderr
    assert "study 'shared' in this storage holds ia2c trials on grid_meet-8x8, not fdmarl" in other_algo.stderr
    assert len(optuna.load_study(study_name="shared", storage=storage).trials) == 2

    not_a_journal = tmp_path / "notes.log"
    not_a_journal.write_text("not a journal\n")
    bad = run_zoo("train", "--algo", "ia2c", *command[:-4], "--storage", str(not_a_journal))
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert f"--storage '{not_a_journal}' cannot be opened as an Optuna journal file" in bad.stderr


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--env", "grid_meet_8x8"], "Did you mean 'grid_meet-8x8'"),
        (["--env", ENV_ID, "-params", "n_steps:-3"], "n_steps must be an integer >= 1, got -3"),
        (["--env", ENV_ID, "-params", "learning_rate:fast"], "learning_rate must be a number > 0.0 or a schedule"),
        (["--env", ENV_ID, "-params", "n_stepz:8"], "unknown key 'n_stepz' for fdmarl (did you mean 'n_steps'?)"),
        (["--env", ENV_ID, "-params", "n_steps"], "expects key:value pairs"),
        (["--env", ENV_ID, "--env-kwargs", "sizee:8"], "unknown env keyword argument 'sizee'; allowed: ['distance_reward'"),
        (["--env", TJ_ID, "-params", "arrival_curriculum:{fraction: [0.6, 0.4]}"], "arrival_curriculum must be null or"),
        (["--env", TJ_ID, "-params", "arrival_curriculum:{fraction: [0, 1], timesteps: [0, 9]}"], "arrival_curriculum must"),
        (["--env", TJ_ID, "-params", "arrival_curriculum:{fractoin: [0, 1]}"], "arrival_curriculum must be null or"),
        (["--env", TJ_ID, "--env-kwargs", "p_arrive:[0.1,0.3]"], "arrival_curriculum sets p_arrive [0.1, 0.2] and env_kwargs"),
        (
            ["--env", ENV_ID, "-params", "arrival_curriculum:{fraction: [0, 1]}"],
            "arrival_curriculum cannot drive 'grid_meet-8x8'",
        ),
        (["--env", ENV_ID, "--n-eval-envs", "0"], "--n-eval-envs must be >= 1"),
        (["--env", ENV_ID, "--device", "foo"], "--device 'foo' is not a torch device; e.g. auto, cpu, cuda, cuda:1"),
        (["--env", ENV_ID, "--seed", "4294967296"], "--seed must be -1 (draw one) or an integer in [0, 2147483647]"),
        (["--env", ENV_ID, "-params", "policy_kwargs:{net_arch: [-2]}"], "net_arch must be a list of layer widths"),
    ],
)
def test_user_errors_are_one_line(tmp_path: Path, args: list[str], expected: str):
    result = run_zoo("train", "--algo", "fdmarl", "-n", "64", "-f", str(tmp_path), *args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert expected in result.stderr
    assert not (tmp_path / "fdmarl").exists()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--seed", "-5"], "--seed must be an integer >= 0, got -5"),
        (["--fps", "0"], "--fps must be an integer >= 1, got 0"),
        (["--device", "foo"], "--device 'foo' is not a torch device"),
    ],
)
def test_enjoy_argument_errors_are_one_line(capsys: pytest.CaptureFixture, args: list[str], expected: str):
    from zoo.enjoy import parse_args as parse_enjoy_args

    with pytest.raises(SystemExit) as exit_info:
        parse_enjoy_args(["--algo", "fdmarl", "--env", ENV_ID, *args])
    assert exit_info.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert expected in line


def test_bad_yaml_key_names_the_allowed_keys(tmp_path: Path):
    conf = tmp_path / "bad.yml"
    conf.write_text(f"{ENV_ID}:\n  n_timesteps: 64\n  comm_dim: 4\n  influence_coeff: 0.1\n")
    result = run_zoo("train", "--algo", "fdmarl", "--env", ENV_ID, "-conf", str(conf), "-f", str(tmp_path))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert "unknown key 'influence_coeff'" in line and "did you mean 'influence_coef'" in line
    assert "allowed: " in line and "comm_dim" in line and "n_steps" in line
    ia2c = run_zoo("train", "--algo", "ia2c", "--env", ENV_ID, "-params", "comm_dim:4", "-f", str(tmp_path))
    assert ia2c.returncode == 2 and "unknown key 'comm_dim' for ia2c" in ia2c.stderr


def test_every_comm_a2c_option_is_a_yaml_key():
    a2c = set(inspect.signature(A2C.__init__).parameters)
    own = set(inspect.signature(CommA2C.__init__).parameters) - a2c - {"_init_setup_model", "kwargs", "comm_dim"}
    assert own - set(allowed_keys("fdmarl")) == set()


def test_tensorboard_option(tmp_path: Path):
    tensorboard = tmp_path / "tb"
    result = run_zoo(
        "train", "--algo", "ia2c", "--env", ENV_ID, "-n", "32", "-f", str(tmp_path), *TINY, "-tb", str(tensorboard)
    )
    assert importlib.util.find_spec("tensorboard") is not None, "tensorboard is part of the test extras"
    check_ok(result)
    for name in ("team", "alpha", "beta"):
        assert list((tensorboard / ENV_ID / "ia2c_1" / name).glob("events.out.tfevents.*"))


@pytest.mark.parametrize("algo", ALGOS)
def test_every_algo_trains_its_own_method_on_every_env_id(algo: str):
    content = yaml.safe_load(Path(hyperparams_file(algo)).read_text())
    assert set(SHIPPED_IDS) | {"default"} <= set(content)
    for env_id in content:
        arguments = team_arguments(load_hyperparams(algo, env_id), algo)
        kwargs = arguments.team_kwargs
        assert method_of(kwargs["comm_dim"], kwargs["influence_coef"], kwargs["agent_kwargs"]) == algo, env_id
        assert arguments.n_timesteps >= 100_000
        assert kwargs["comm_dim"] == (0 if algo == "ia2c" else content[env_id]["comm_dim"])
        expected_influence = content[env_id]["influence_coef"] if ALGO_CATALOGUE[algo].influence else 0.0
        assert kwargs["influence_coef"] == expected_influence
        assert (expected_influence > 0) == ALGO_CATALOGUE[algo].influence
        policy_kwargs = kwargs["policy_kwargs"]
        if algo in ("fdmarl", "fdmarl_noinf"):  # the paper's architecture: messages read the inbox, a trained std
            assert policy_kwargs.get("message_sees_inbox", True) and policy_kwargs.get("learn_comm_std", True)
        if algo.startswith("fdmarl_grounded"):
            assert policy_kwargs["message_sees_inbox"] is False
        if algo == "fdmarl_grounded_influence":
            assert kwargs["agent_kwargs"]["influence_target"] == "action"
    grid = load_hyperparams(algo, ENV_ID)
    assert (grid["n_envs"], grid["n_steps"], grid["learning_rate"], grid["ent_coef"]) == (16, 8, 7e-4, 0.01)


@pytest.mark.parametrize("algo", ALGOS)
def test_every_entry_builds_its_team(algo: str):
    """Every shipped entry's settings build a team on its env (one env copy), so no entry fails at the start of a run."""
    for env_id in yaml.safe_load(Path(hyperparams_file(algo)).read_text()):
        if env_id == "default":
            continue
        arguments = team_arguments(load_hyperparams(algo, env_id), algo)
        team = FDMARL(env_fn=make_env_fn(env_id, arguments.env_kwargs), seed=0, **{**arguments.team_kwargs, "n_envs": 1})
        assert set(team.agents) == set(team.possible_agents), env_id


def test_files_of_one_family_differ_only_in_what_names_their_method():
    files = {algo: yaml.safe_load(Path(hyperparams_file(algo)).read_text()) for algo in ALGOS}
    for env_id, paper in files["fdmarl"].items():
        without_influence = {key: value for key, value in paper.items() if key != "influence_coef"}
        assert files["fdmarl_noinf"][env_id] == without_influence, env_id
        grounded, combined = files["fdmarl_grounded"][env_id], files["fdmarl_grounded_influence"][env_id]
        assert {key: value for key, value in combined.items() if key not in INFLUENCE_KEYS} == {
            **grounded,
            "comm_coef": combined["comm_coef"],
            "r_env_weight": 0.0,
        }, env_id
        learner_keys = ("n_timesteps", "n_envs", "n_steps", "learning_rate", "gamma", "ent_coef", "arrival_curriculum")
        for algo in ("fdmarl_noinf", "fdmarl_grounded", "fdmarl_grounded_influence"):  # ia2c has its own best rates
            assert all(files[algo][env_id].get(key) == paper.get(key) for key in learner_keys), (algo, env_id)


def test_an_override_that_changes_the_method_names_the_algo_it_would_be(tmp_path: Path):
    result = run_zoo("train", "--algo", "fdmarl_grounded", "--env", ENV_ID, "-params", "comm_coef:1.0", "-f", str(tmp_path))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert "message_autoencoder_coef 1.0" in line and "not fdmarl_grounded" in line
    paper = run_zoo(
        "train", "--algo", "fdmarl", "--env", ENV_ID, "-params", "message_autoencoder_coef:1.0", "-f", str(tmp_path)
    )
    assert paper.returncode == 2 and "not fdmarl" in paper.stderr and "Traceback" not in paper.stderr
    assert not (tmp_path / "fdmarl_grounded").exists() and not (tmp_path / "fdmarl").exists()


def test_a_run_folders_config_resumes_as_written_even_if_another_algo_names_its_method_now():
    # before 2026-12-24, logs/fdmarl/grid_meet_v1-8x8_N held grounded-channel runs: their config.yml still resumes
    grounded = load_hyperparams("fdmarl_grounded", "grid_meet_v1-8x8")
    with pytest.raises(ZooError, match="is the fdmarl_grounded method"):
        team_arguments(grounded, "fdmarl")
    assert team_arguments(grounded, "fdmarl", check=False).team_kwargs["agent_kwargs"]["comm_coef"] == 0.0


def test_list_names_every_algo_and_env_id():
    result = run_zoo("train", "--list")
    check_ok(result)
    names = {line.split()[0] for line in result.stdout.splitlines() if line.startswith("  ")}
    assert set(ALGOS) | set(SHIPPED_IDS) <= names


def test_values_and_schedules(tmp_path: Path):
    assert parse_value("1e-3") == 0.001 and parse_value("[64, 64]") == [64, 64] and parse_value("true") is True
    hyperparams = load_hyperparams("fdmarl", "traffic_junction-easy", overrides={"influence_coef": "lin_0.5"})
    kwargs = team_arguments(hyperparams, "fdmarl").team_kwargs
    assert kwargs["agent_kwargs"]["learning_rate"](1.0) == pytest.approx(7e-4)
    assert kwargs["agent_kwargs"]["learning_rate"](0.5) == pytest.approx(3.5e-4)
    assert kwargs["influence_coef"](0.25) == pytest.approx(0.125)
    with pytest.raises(ZooError, match="influence_coef must be a number > 0.0"):
        load_hyperparams("fdmarl", ENV_ID, overrides={"influence_coef": 0})
    conf = tmp_path / "no_default.yml"
    conf.write_text(f"{ENV_ID}:\n  n_timesteps: 64\n")
    with pytest.raises(ZooError, match="no entry for 'x' and no 'default' entry"):
        load_hyperparams("fdmarl", "x", conf_file=str(conf))


def test_traffic_junction_trains_on_its_arrival_curriculum_and_evaluates_at_the_final_rate(tmp_path: Path):
    common = ["-f", str(tmp_path), "-params", "n_envs:2", "n_steps:5", "policy_kwargs:{net_arch: [16]}", "--seed", "0"]
    train = ["--algo", "fdmarl", "--env", TJ_ID, "-n", "400", *common, "--eval-freq", "200", "--eval-episodes", "1"]
    manager = ExperimentManager(parse_args(train), "python -m zoo.train")
    assert manager.arguments.curriculum_timesteps == (50, 250)  # fraction [0.125, 0.625] of 400 steps
    assert manager.env_fn().unwrapped.arrival_rate == 0.1 and manager.eval_env_fn().unwrapped.arrival_rate == 0.2

    check_ok(run_zoo("train", *train, "--log-interval", "1"))
    run = tmp_path / "fdmarl" / f"{TJ_ID}_1"
    config = yaml.safe_load((run / TJ_ID / "config.yml").read_text())
    assert config["arrival_curriculum"] == {"p_arrive": [0.1, 0.2], "fraction": [0.125, 0.625]}
    progress = pd.read_csv(run / "progress.csv")
    curriculum = progress.set_index("time/total_timesteps")["curriculum/progress"].dropna()
    assert curriculum.loc[200] == pytest.approx(150 / 200) and curriculum.loc[400] == 1.0

    summary = tmp_path / "enjoy.json"
    result = run_zoo(
        "enjoy", "--algo", "fdmarl", "--env", TJ_ID, "-f", str(tmp_path), "--n-episodes", "1", "--json", str(summary)
    )
    check_ok(result)
    assert "at the end of its arrival curriculum" in result.stdout
    evaluation = json.loads(summary.read_text())
    assert evaluation["at_curriculum_end"] and evaluation["env_kwargs"] == {"p_arrive": [0.1, 0.2]}
    env_fn, _, at_end = evaluation_env(TJ_ID, config, {})
    assert at_end and env_fn().unwrapped.arrival_rate == 0.2
    env_fn, _, at_end = evaluation_env(TJ_ID, {**config, "arrival_curriculum": None}, {})
    assert not at_end and env_fn().unwrapped.arrival_rate == 0.1


def test_traffic_junction_entries_follow_the_benchmark_curriculum():
    benchmark = importlib.import_module("benchmarks.runners.traffic_junction")
    for algo in ALGOS:
        for env_id, layout in [
            (f"traffic_junction{v}-{level}", layout) for v in ("", "_v1") for level, layout in LAYOUTS.items()
        ]:
            hyperparams = load_hyperparams(algo, env_id)
            assert hyperparams["arrival_curriculum"] == {
                "p_arrive": list(layout.p_arrive),
                "fraction": list(benchmark.CURRICULUM_FRACTION),
            }
            arguments = team_arguments(hyperparams, algo)
            f0, f1 = benchmark.CURRICULUM_FRACTION
            assert arguments.curriculum_timesteps == (round(f0 * arguments.n_timesteps), round(f1 * arguments.n_timesteps))
            assert arguments.env_kwargs["p_arrive"] == list(layout.p_arrive)
            assert "arrival_curriculum" not in arguments.team_kwargs
    assert team_arguments(load_hyperparams("fdmarl", ENV_ID), "fdmarl").curriculum_timesteps is None
    resumed = {**load_hyperparams("ia2c", TJ_ID), "n_timesteps": 1000, "arrival_curriculum": {"timesteps": [10, 20]}}
    assert team_arguments(resumed, "ia2c").curriculum_timesteps == (10, 20)


def test_engine_and_learning_aid_keys():
    entry = dict(
        n_timesteps=64,
        comm_dim=4,
        engine="loop",
        positive_listening_coef=0.1,
        message_dropout=0.2,
        influence_warmup=0.3,
        comm_std_final=0.3,
        policy_kwargs=dict(learn_comm_std=False),
    )
    validate(entry, "fdmarl", "test")
    arguments = team_arguments(entry, "fdmarl")
    assert arguments.team_kwargs["engine"] == "loop"
    assert arguments.team_kwargs["agent_kwargs"]["positive_listening_coef"] == 0.1
    assert arguments.team_kwargs["agent_kwargs"]["comm_std_final"] == 0.3
    for key, value, expected in (
        ("engine", "fast", "one of stacked, loop"),
        ("message_dropout", 1.5, "message_dropout"),
        ("comm_std_final", 0.0, "comm_std_final"),
    ):
        with pytest.raises(ZooError, match=expected):
            validate(dict(entry, **{key: value}), "fdmarl", "test")
    with pytest.raises(ZooError, match="unknown key 'positive_listening_coef' for ia2c"):
        validate(dict(n_timesteps=64, positive_listening_coef=0.1), "ia2c", "test")


def test_demo_trains_and_evaluates_its_three_teams_with_its_slack(tmp_path: Path):
    result = run_zoo("demo", "-n", "1024", "--eval-episodes", "4", "-f", str(tmp_path), "--slack", "3")
    check_ok(result)
    assert "grid_meet_v1-8x8, slack 3, 4 evaluation episodes" in result.stdout
    for algo in ("fdmarl_grounded", "fdmarl", "ia2c"):
        assert any(line.startswith(algo) for line in result.stdout.splitlines()), algo
        (run,) = (tmp_path / algo).glob("grid_meet_v1-8x8_*")
        config = yaml.safe_load((run / "grid_meet_v1-8x8" / "config.yml").read_text())
        assert config["env_kwargs"] == {"distance_reward": "potential", "slack": 3}


@pytest.mark.parametrize(
    "entry",
    [
        "traffic_junction_v1-easy",
        "grid_meet_v1-8x8",
        "grid_meet_v1-16x16",
        "simple_speaker_listener_v4",
        "simple_reference_v3-moves",
        "default",
    ],
)
def test_grounded_entries_ship_their_measured_channel_and_fdmarl_is_the_papers_method(entry: str):
    comm_dim, paper_comm_dim = 16, 8
    # `default` is the entry of every id without its own (a user's env); a registered env builds its team here
    env_id = "grid_meet_v1-8x8" if entry == "default" else entry
    lookup_id = "a_user_env_v0" if entry == "default" else entry
    shipped = team_arguments(load_hyperparams("fdmarl_grounded", lookup_id), "fdmarl_grounded").team_kwargs
    assert shipped["policy_kwargs"]["learn_comm_std"] is False and shipped["policy_kwargs"]["message_sees_inbox"] is False
    assert shipped["policy_kwargs"]["comm_log_std_init"] == -3.0
    assert shipped["agent_kwargs"]["comm_coef"] == 0.0 and shipped["agent_kwargs"]["message_autoencoder_coef"] == 1.0
    assert shipped["policy_kwargs"]["net_arch"] == [64, 64]
    assert shipped["agent_kwargs"]["learning_rate"] == 7e-4
    assert shipped["comm_dim"] == comm_dim
    # grid_meet_v1-8x8 measured best with the sent action reconstructed too; the others ship the observation only
    decoder_target = "observation_and_action" if entry == "grid_meet_v1-8x8" else "observation"
    assert shipped["policy_kwargs"].get("message_decoder_target", "observation") == decoder_target
    paper = team_arguments(load_hyperparams("fdmarl", lookup_id), "fdmarl")
    assert paper.team_kwargs["policy_kwargs"] == {"net_arch": [64, 64]}  # the policy's defaults: the paper's architecture
    assert paper.team_kwargs["agent_kwargs"]["learning_rate"] == 7e-4
    assert "comm_coef" not in paper.team_kwargs["agent_kwargs"]  # CommA2C's default, 1.0
    assert "message_autoencoder_coef" not in paper.team_kwargs["agent_kwargs"]
    assert paper.team_kwargs["comm_dim"] == paper_comm_dim
    assert paper.team_kwargs["influence_coef"] == 0.1
    env_fn = make_env_fn(env_id, paper.env_kwargs)
    team = FDMARL(env_fn=env_fn, seed=0, **{**paper.team_kwargs, "n_envs": 1})
    for agent in team.agents.values():
        assert agent.policy.learn_comm_std and agent.policy.message_sees_inbox and agent.policy.message_decoder is None
        assert agent.policy.comm_log_std_init == 0.0 and agent.comm_coef == 1.0 and agent.comm_dim == paper_comm_dim
        assert agent.positive_signalling_coef == agent.positive_listening_coef == agent.message_autoencoder_coef == 0.0


def test_traffic_junction_v1_easy_baseline_ships_its_best_measured_learning_rate():
    baseline = team_arguments(load_hyperparams("ia2c", "traffic_junction_v1-easy"), "ia2c").team_kwargs
    assert baseline["agent_kwargs"]["learning_rate"](0.5) == pytest.approx(3.5e-4)  # lin_7e-4, its best measured


def test_fdmarl_noinf_entries_are_fdmarl_without_the_influence_reward():
    fdmarl = yaml.safe_load(Path(hyperparams_file("fdmarl")).read_text())
    noinf = yaml.safe_load(Path(hyperparams_file("fdmarl_noinf")).read_text())
    assert set(noinf) == set(fdmarl)
    for env_id, entry in fdmarl.items():
        assert noinf[env_id] == {key: value for key, value in entry.items() if key != "influence_coef"}, env_id


@pytest.mark.parametrize("algo", ALGOS)
def test_every_sampled_trial_trains_its_algos_method(algo: str):
    import optuna

    from zoo.hyperparams_opt import HYPERPARAMS_SAMPLER

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for env_id in ("grid_meet_v1-8x8", "traffic_junction_v1-easy"):
        for _ in range(5):
            sampled = HYPERPARAMS_SAMPLER[algo](study.ask())
            hyperparams = {**load_hyperparams(algo, env_id), **sampled}
            validate(hyperparams, algo, "trial")
            kwargs = team_arguments(hyperparams, algo).team_kwargs
            assert method_of(kwargs["comm_dim"], kwargs["influence_coef"], kwargs["agent_kwargs"]) == algo
    if ALGO_CATALOGUE[algo].influence:
        assert {"influence_coef", "comm_dim"} <= set(sampled)
