"""zoo user errors: corrupt run files, unavailable devices, negative seeds, and the budget of ``best_<study>.yml``."""

import shutil
from pathlib import Path

import optuna
import pytest
import torch as th
import yaml
from test_zoo import ENV_ID, TINY, check_ok, run_zoo

from zoo import demo, enjoy, train
from zoo.exp_manager import ExperimentManager
from zoo.hyperparams import load_hyperparams
from zoo.utils import device_error

RESTORE = "restore it or start a new run"


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory) -> Path:
    """A tiny fdmarl run with a checkpoint and no final team, as a killed run leaves it."""
    log_folder = tmp_path_factory.mktemp("logs")
    check_ok(
        run_zoo(
            "train",
            "--algo",
            "fdmarl",
            "--env",
            ENV_ID,
            "-n",
            "256",
            "-f",
            str(log_folder),
            *TINY,
            "--eval-freq",
            "0",
            "--save-freq",
            "128",
            "--verbose",
            "0",
        )  # fmt: skip
    )
    run_folder = log_folder / "fdmarl" / f"{ENV_ID}_1"
    shutil.rmtree(run_folder / "team")
    return run_folder


@pytest.fixture
def run_copy(killed_run: Path, tmp_path: Path) -> Path:
    """A copy of :func:`killed_run` that a test may corrupt, under ``tmp_path/fdmarl/``."""
    return Path(shutil.copytree(killed_run, tmp_path / "fdmarl" / killed_run.name))


def one_error_line(capsys: pytest.CaptureFixture, exit_code: int) -> str:
    assert exit_code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    return line


def test_a_corrupt_config_is_one_line_on_the_command_line(run_copy: Path):
    config = run_copy / ENV_ID / "config.yml"
    config.write_text("n_envs: 2\n n_steps: 8\n")
    expected = f"{config} is not valid YAML (line 2, column 9: mapping values are not allowed here): {RESTORE}"
    for script, args in (
        ("train", ["--resume", str(run_copy)]),
        ("enjoy", ["--algo", "fdmarl", "--env", ENV_ID, "-f", str(run_copy.parents[1])]),
    ):
        result = run_zoo(script, *args)
        assert result.returncode == 2 and "Traceback" not in result.stderr
        assert result.stderr.strip().splitlines() == [f"python -m zoo.{script}: error: {expected}"]


@pytest.mark.parametrize(
    ("name", "edit", "expected"),
    [
        ("config.yml", lambda text: "- 1\n- 2\n", "config.yml must hold a mapping of names to values, got a list: "),
        ("config.yml", lambda text: "", "config.yml is empty: "),
        ("config.yml", lambda text: "\x00", "config.yml is not valid YAML (unacceptable character #x0000"),
        ("args.yml", lambda text: "seed: [0\n", "args.yml is not valid YAML (line 2, column 1: expected ',' or ']'"),
        ("args.yml", lambda text: "just text\n", "args.yml must hold a mapping of names to values, got a str: "),
        ("args.yml", lambda text: text.replace("seed: 0\n", ""), "args.yml has no seed: "),
        (
            "args.yml",
            lambda text: text.replace("seed: 0\n", "seed: -3\n"),
            "seed must be an integer in [0, 2147483647], got -3",
        ),
    ],
)
def test_corrupt_run_files_are_one_line_in_resume_and_enjoy(
    run_copy: Path, capsys: pytest.CaptureFixture, name: str, edit, expected: str
):
    path = run_copy / ENV_ID / name
    path.write_text(edit(path.read_text()))
    line = one_error_line(capsys, train.main(["--resume", str(run_copy)]))
    assert line.startswith(f"python -m zoo.train: error: {path}") and expected in line and line.endswith(RESTORE)
    line = one_error_line(capsys, enjoy.main(["--algo", "fdmarl", "--env", ENV_ID, "-f", str(run_copy.parents[1])]))
    assert line.startswith(f"python -m zoo.enjoy: error: {path}") and expected in line and line.endswith(RESTORE)


@pytest.mark.parametrize(
    ("name", "edit", "expected"),
    [
        ("config.yml", lambda text: text.replace("n_timesteps: 256\n", ""), "config.yml has no n_timesteps: "),
        ("config.yml", lambda text: text.replace("n_envs: 2", "n_envs: two"), "n_envs must be an integer >= 1, got 'two'"),
        ("args.yml", lambda text: text.replace("device: cpu", "device: gpu"), "device must be a torch device name"),
        ("args.yml", lambda text: text.replace("eval_episodes: 5", "eval_episodes: five"), "eval_episodes must be an integer"),
        ("args.yml", lambda text: text.replace("env: grid_meet-8x8", "env: grid_meet-16x16"), "is not the env of its folder"),
    ],
)
def test_resume_names_a_missing_or_bad_value_of_its_run_files(
    run_copy: Path, capsys: pytest.CaptureFixture, name: str, edit, expected: str
):
    path = run_copy / ENV_ID / name
    edited = edit(path.read_text())
    assert edited != path.read_text()
    path.write_text(edited)
    line = one_error_line(capsys, train.main(["--resume", str(run_copy)]))
    assert line.startswith(f"python -m zoo.train: error: {path}") and expected in line and line.endswith(RESTORE)


def test_a_run_recorded_on_cuda_resumes_on_the_cpu_with_a_warning(
    run_copy: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
):
    monkeypatch.setattr(th.cuda, "is_available", lambda: False)
    args = run_copy / ENV_ID / "args.yml"
    args.write_text(args.read_text().replace("device: cpu", "device: cuda"))
    assert train.main(["--resume", str(run_copy)]) == 0
    (warning,) = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert warning == f"warning: {args} records device 'cuda', not available here: resuming on the cpu"
    assert (run_copy / "team" / "manifest.json").is_file()


@pytest.mark.parametrize("script", ["train", "enjoy"])
@pytest.mark.parametrize("device", ["cuda", "cuda:0"])
def test_a_cuda_device_without_cuda_is_an_early_error(
    capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch, script: str, device: str
):
    monkeypatch.setattr(th.cuda, "is_available", lambda: False)
    parse_args = {"train": train.parse_args, "enjoy": enjoy.parse_args}[script]
    with pytest.raises(SystemExit) as exit_info:
        parse_args(["--algo", "fdmarl", "--env", ENV_ID, "--device", device])
    line = one_error_line(capsys, exit_info.value.code)
    assert line == (
        f"python -m zoo.{script}: error: --device {device}: CUDA is not available here "
        "(torch.cuda.is_available() is False); use --device cpu or auto"
    )


def test_a_missing_cuda_index_is_an_error(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(th.cuda, "is_available", lambda: True)
    monkeypatch.setattr(th.cuda, "device_count", lambda: 1)
    assert device_error("cuda:0") is None and device_error("cuda") is None
    assert device_error("cuda:1") == "--device cuda:1: this machine has 1 CUDA device(s), cuda:0 to cuda:0"


@pytest.mark.skipif(th.cuda.is_available(), reason="checks the error on a machine without CUDA")
def test_train_with_cuda_on_a_machine_without_it_stops_before_the_run_folder(tmp_path: Path):
    result = run_zoo("train", "--algo", "fdmarl", "--env", ENV_ID, "-n", "64", "-f", str(tmp_path), "--device", "cuda")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "--device cuda: CUDA is not available here" in result.stderr
    assert not (tmp_path / "fdmarl").exists()


@pytest.mark.parametrize(("cuda", "expected"), [(False, "cpu"), (True, "cuda")])
def test_args_yml_records_the_device_that_auto_picks(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, cuda: bool, expected: str
):
    monkeypatch.setattr(th.cuda, "is_available", lambda: cuda)
    args = train.parse_args(["--algo", "fdmarl", "--env", ENV_ID, "-n", "64", "-f", str(tmp_path), "--device", "auto"])
    manager = ExperimentManager(args, "python -m zoo.train")
    assert manager.args.device == expected
    if not cuda:  # building the team on a device that is not there would fail
        manager.setup_experiment()
        assert yaml.safe_load((Path(manager.params_path) / "args.yml").read_text())["device"] == "cpu"


@pytest.mark.parametrize("seed", ["-5", "-2"])
def test_negative_seeds_are_refused(capsys: pytest.CaptureFixture, seed: str):
    with pytest.raises(SystemExit) as exit_info:
        train.parse_args(["--algo", "fdmarl", "--env", ENV_ID, "--seed", seed])
    expected = f"python -m zoo.train: error: --seed must be -1 (draw one) or an integer in [0, 2147483647], got {seed}"
    assert one_error_line(capsys, exit_info.value.code) == expected
    with pytest.raises(SystemExit) as exit_info:  # --optimize reads the same --seed
        train.parse_args(["--algo", "fdmarl", "--env", ENV_ID, "--optimize", "--seed", seed])
    assert one_error_line(capsys, exit_info.value.code) == expected
    with pytest.raises(SystemExit) as exit_info:
        enjoy.parse_args(["--algo", "fdmarl", "--env", ENV_ID, "--seed", seed])
    not_negative = f"--seed must be an integer >= 0, got {seed}"
    assert one_error_line(capsys, exit_info.value.code) == f"python -m zoo.enjoy: error: {not_negative}"
    with pytest.raises(SystemExit) as exit_info:
        demo.main(["--seed", seed])
    assert one_error_line(capsys, exit_info.value.code) == f"python -m zoo.demo: error: {not_negative}"
    assert train.parse_args(["--algo", "fdmarl", "--env", ENV_ID, "--seed", "-1"]).seed == -1  # the default: draw one


def best_entry(tmp_path: Path, *argv: str) -> tuple[list[str], dict]:
    """The header comment and the entry of the ``best_<study>.yml`` a one-trial study writes for ``argv``."""
    args = train.parse_args(["--algo", "fdmarl", "--env", ENV_ID, "-f", str(tmp_path), "--optimize", "--verbose", "0", *argv])
    manager = ExperimentManager(args, "python -m zoo.train")
    study = optuna.create_study(direction="maximize")
    tuned = {"learning_rate": 3e-4, "n_steps": 16, "comm_dim": 4, "influence_coef": 0.05}
    study.add_trial(optuna.trial.create_trial(value=1.0, user_attrs={"hyperparams": tuned}))
    manager.write_report(study)
    text = (tmp_path / "fdmarl" / f"best_fdmarl_{ENV_ID}.yml").read_text()
    content = yaml.safe_load(text)
    assert list(content) == [ENV_ID]
    assert {key: content[ENV_ID][key] for key in tuned} == tuned
    return [line for line in text.splitlines() if line.startswith("#")], content[ENV_ID]


@pytest.mark.parametrize("argv", [["-n", "64", "-params", "n_envs:2"], ["-params", "n_timesteps:64", "n_envs:2"]])
def test_best_entry_carries_the_entrys_budget_not_the_trials(tmp_path: Path, argv: list[str]):
    header, entry = best_entry(tmp_path, *argv)
    assert entry["n_timesteps"] == load_hyperparams("fdmarl", ENV_ID)["n_timesteps"] == 200_000
    assert entry["n_envs"] == 2  # the other -params stay: the trials trained with them
    assert header[1] == (
        "# found with trials of 64 env steps each; n_timesteps below is the entry's full budget, 200000 "
        "(from hyperparams/fdmarl.yml)"
    )
    assert load_hyperparams("fdmarl", ENV_ID, conf_file=str(tmp_path / "fdmarl" / f"best_fdmarl_{ENV_ID}.yml")) == entry


def test_best_entry_of_an_entry_without_a_budget_has_none(tmp_path: Path):
    conf = tmp_path / "no_budget.yml"
    conf.write_text(f"{ENV_ID}:\n  n_envs: 2\n  comm_dim: 8\n")
    header, entry = best_entry(tmp_path, "-conf", str(conf), "-n", "64")
    assert "n_timesteps" not in entry
    assert "# found with trials of 64 env steps each; the entry of" in header[1] and "has no n_timesteps" in header[1]
