"""Several ``zoo.train --optimize`` workers on one study in a real PostgreSQL server (``.ci/run`` starts one)."""

import os
import signal
import subprocess
import sys
import time
import uuid
import warnings
from pathlib import Path

import optuna
import pytest
from optuna.storages import RetryHeartbeatStaleTrialCallback
from optuna.trial import TrialState
from test_zoo import ENV_ID, REPO_ROOT, SUBPROCESS_ENV, TINY, run_zoo

POSTGRES_URL = os.environ.get("SB3_FDMARL_TEST_POSTGRES_URL")
TRIALS_PER_WORKER = 3


@pytest.fixture
def postgres_url() -> str:
    if POSTGRES_URL is None:
        reason = "no PostgreSQL server: set SB3_FDMARL_TEST_POSTGRES_URL (.ci/run starts one with .ci/postgres.sh)"
        if os.environ.get("SB3_FDMARL_REQUIRE_POSTGRES"):
            pytest.fail(reason)
        pytest.skip(reason)
    return POSTGRES_URL


def _worker_command(url: str, study_name: str, log_folder: Path, seed: int, heartbeat_s: int) -> list[str]:
    return [
        sys.executable, "-m", "zoo.train", "--algo", "ia2c", "--env", ENV_ID, "-n", "64", "-f", str(log_folder), *TINY,
        "--optimize", "--n-trials", str(TRIALS_PER_WORKER), "--n-evaluations", "1", "--eval-episodes", "1",
        "--sampler", "random", "--pruner", "none", "--storage", url, "--study-name", study_name,
        "--heartbeat-interval", str(heartbeat_s), "--seed", str(seed),
    ]  # fmt: skip


def _start_worker(*args) -> subprocess.Popen:
    return subprocess.Popen(
        _worker_command(*args), cwd=REPO_ROOT, env=SUBPROCESS_ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def _finish(worker: subprocess.Popen) -> None:
    output, _ = worker.communicate(timeout=300)
    assert worker.returncode == 0, output


def _trials(url: str, study_name: str) -> list[optuna.trial.FrozenTrial]:
    return optuna.load_study(study_name=study_name, storage=url).get_trials(deepcopy=False)


def test_two_workers_share_one_study(tmp_path, postgres_url):
    study_name = f"parallel_{uuid.uuid4().hex[:8]}"
    workers = [_start_worker(postgres_url, study_name, tmp_path / f"worker{seed}", seed, 60) for seed in (0, 1)]
    for worker in workers:
        _finish(worker)
    trials = _trials(postgres_url, study_name)
    assert sorted(trial.number for trial in trials) == list(range(2 * TRIALS_PER_WORKER))
    assert all(trial.state == TrialState.COMPLETE for trial in trials)
    by_worker: dict[str, int] = {}
    for trial in trials:
        by_worker[trial.user_attrs["worker"]] = by_worker.get(trial.user_attrs["worker"], 0) + 1
    assert sorted(by_worker.values()) == [TRIALS_PER_WORKER, TRIALS_PER_WORKER]  # every trial ran exactly once


def test_a_killed_worker_loses_no_trial(tmp_path, postgres_url):
    study_name = f"killed_{uuid.uuid4().hex[:8]}"
    doomed = _start_worker(postgres_url, study_name, tmp_path / "doomed", 0, 1)
    deadline, running = time.monotonic() + 180, []
    while not running:
        assert time.monotonic() < deadline and doomed.poll() is None, "the first worker never started a trial"
        time.sleep(0.2)
        try:
            running = [
                t for t in _trials(postgres_url, study_name) if t.state == TrialState.RUNNING and "worker" in t.user_attrs
            ]
        except KeyError:  # the study does not exist yet
            continue
    survivor = _start_worker(postgres_url, study_name, tmp_path / "survivor", 1, 1)
    doomed.send_signal(signal.SIGKILL)
    doomed.wait(timeout=30)
    _finish(survivor)

    trials = {trial.number: trial for trial in _trials(postgres_url, study_name)}  # the study still loads
    killed = trials[running[0].number]
    assert killed.state == TrialState.FAIL  # failed by the survivor once its heartbeat went stale
    survivor_trials = [t for t in trials.values() if t.user_attrs.get("worker") != killed.user_attrs["worker"]]
    assert len(survivor_trials) == TRIALS_PER_WORKER and all(t.state == TrialState.COMPLETE for t in survivor_trials)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        retries = [t for t in survivor_trials if RetryHeartbeatStaleTrialCallback.retried_trial_number(t) == killed.number]
    assert len(retries) == 1 and retries[0].params == killed.params  # run again with the same parameters
    assert not [t for t in trials.values() if t.state in (TrialState.RUNNING, TrialState.WAITING)]


def test_unreachable_storage_is_a_one_line_error(tmp_path):
    url = f"postgresql+psycopg2://someone:hunter2@/nowhere?host={tmp_path / 'no_server'}&port=5439"
    result = run_zoo("train", *_worker_command(url, "any", tmp_path, 0, 60)[3:])
    assert result.returncode == 2, result.stderr
    assert "--storage" in result.stderr and "cannot open the study storage" in result.stderr
    assert "hunter2" not in result.stderr and "Traceback" not in result.stderr
