"""Optuna storages from ``--storage``: a journal file or an RDB URL (SQLite, PostgreSQL), with heartbeats."""

import json
import os
import random
import time
import warnings

import optuna
import sqlalchemy
from optuna.storages import BaseStorage, JournalStorage, RDBStorage, RetryHeartbeatStaleTrialCallback
from optuna.storages.journal import JournalFileBackend

from zoo.utils import ZooError

JOURNAL_SUFFIXES = (".log", ".journal")
DEFAULT_HEARTBEAT_S, MAX_TRIAL_RETRIES, STORAGE_ATTEMPTS = 60, 1, 5


def make_storage(storage: str, heartbeat_interval: int = DEFAULT_HEARTBEAT_S) -> BaseStorage:
    """
    An Optuna storage from ``--storage``: a journal file (``*.log`` / ``*.journal``, ``JournalFileBackend``) or
    an RDB URL (``sqlite:///path.db``, ``postgresql://user:password@host/db``, ``postgresql+psycopg2://...``).

    An RDB storage gets Optuna's heartbeat (``heartbeat_interval`` seconds, 0: off): a trial whose worker died
    (killed, machine lost) is marked FAIL once its heartbeat is ``2 * heartbeat_interval`` old, when another worker
    starts a trial, and ``RetryFailedTrialCallback`` queues it again with the same parameters, so no trial is lost.

    :raises ZooError: a URL Optuna cannot open (unknown dialect, missing driver, server unreachable), password hidden
    """
    if storage.endswith(JOURNAL_SUFFIXES):
        try:
            os.makedirs(os.path.dirname(os.path.abspath(storage)), exist_ok=True)
            _check_journal(storage)
            return JournalStorage(JournalFileBackend(storage))
        except (OSError, ValueError) as error:  # JSONDecodeError is a ValueError
            raise ZooError(f"--storage {storage!r} cannot be opened as an Optuna journal file: {error}") from None
    for attempt in range(STORAGE_ATTEMPTS):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                heartbeat = (
                    dict(
                        heartbeat_interval=heartbeat_interval,
                        grace_period=2 * heartbeat_interval,
                        heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=MAX_TRIAL_RETRIES),
                    )
                    if heartbeat_interval > 0
                    else {}
                )
                return RDBStorage(storage, engine_kwargs={"pool_pre_ping": True}, **heartbeat)  # type: ignore[arg-type]
        except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError):
            # Workers that start together on an empty database race to create Optuna's tables; the loser retries.
            if attempt == STORAGE_ATTEMPTS - 1:
                raise
            time.sleep(0.5 + random.random())
        except (ImportError, ValueError, sqlalchemy.exc.SQLAlchemyError) as error:
            raise ZooError(_storage_error(storage, error)) from None
    raise AssertionError("unreachable")


def _check_journal(path: str) -> None:
    """
    A ``ValueError`` unless every complete line of the journal file at ``path`` (if any) is JSON. Optuna reads a bad
    line as a torn write while it is the last one, and fails once a trial is appended after it.
    """
    if not os.path.isfile(path):
        return
    with open(path, "rb") as file:
        for number, line in enumerate(file, start=1):
            if line.endswith(b"\n"):
                try:
                    json.loads(line)
                except ValueError as error:
                    raise ValueError(f"line {number} is not a journal entry ({error})") from None


def _storage_error(storage: str, error: Exception) -> str:
    try:
        shown = sqlalchemy.engine.make_url(storage).render_as_string(hide_password=True)
    except sqlalchemy.exc.ArgumentError:
        shown = storage.split("@")[-1]
    reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    return (
        f"--storage {shown!r}: cannot open the study storage ({type(error).__name__}: {reason}); expected a journal "
        "file (*.log, *.journal) or a reachable RDB URL such as postgresql+psycopg2://user:password@host/db "
        "(pip install psycopg2-binary)"
    )
