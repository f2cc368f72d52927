"""
Optuna storages as ``--storage`` names them: a ``.log`` journal file (one machine, no server) or a database
URL such as ``postgresql://user@host:5432/optuna`` (several machines; ``pip install sb3-ct[postgres]``).
"""

from __future__ import annotations

import os
import socket
import time
import warnings

import optuna
from optuna.trial import TrialState

# how a trial names the worker that runs it (user attribute "worker"), so that dead workers can be found
WORKER = f"{socket.gethostname()}:{os.getpid()}"


def open_storage(
    storage: str, heartbeat_interval: int | None = None, grace_period: int | None = None, attempts: int = 10
) -> optuna.storages.BaseStorage:
    """
    The Optuna storage named by ``storage``.

    Workers started together on a fresh database all create Optuna's tables, and all but one of them can
    fail on PostgreSQL (``duplicate key value violates unique constraint "pg_type_typname_nsp_index"``): a
    failed attempt is retried, by when the tables exist.

    :param storage: a ``.log`` file or a database URL
    :param heartbeat_interval: seconds between the heartbeats of a running trial (database storages only)
    :param grace_period: seconds without a heartbeat after which a running trial is failed (database storages)
    :param attempts: how often to try to open a database storage
    """
    if storage.endswith(".log"):
        backend = optuna.storages.journal.JournalFileBackend(storage)  # type: ignore[attr-defined]
        return optuna.storages.JournalStorage(backend)
    import sqlalchemy.exc

    for attempt in range(attempts):
        try:
            return optuna.storages.RDBStorage(storage, heartbeat_interval=heartbeat_interval, grace_period=grace_period)
        except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError):
            if attempt == attempts - 1:
                raise
            time.sleep(0.2 * (attempt + 1))
    raise AssertionError("unreachable")


def process_is_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def fail_dead_trials(study: optuna.Study) -> int:
    """
    Fail the running trials whose worker is gone, so that they count once, as failed (a sweep hands the cell
    out again): by heartbeat where the storage has one (a database opened with ``heartbeat_interval``), and,
    on any storage, the trials whose ``worker`` attribute names a dead process of this machine.

    :return: how many trials of dead processes of this machine were failed
    """
    with warnings.catch_warnings():  # Optuna marks it experimental; the sweep relies on it as it is
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
    host = socket.gethostname()
    failed = 0
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker_host, _, pid = str(trial.user_attrs.get("worker", "")).rpartition(":")
        if worker_host == host and pid.isdigit() and not process_is_alive(int(pid)):
            try:
                study.tell(trial.number, state=TrialState.FAIL)
                failed += 1
            except (RuntimeError, ValueError):  # another worker failed it first
                pass
    return failed


def load_study(storage: str, study_name: str) -> optuna.Study:
    """The study ``study_name`` of ``storage``; a clear error, listing the studies there, when it does not exist."""
    optuna_storage = open_storage(storage)
    names = optuna.get_all_study_names(storage=optuna_storage)
    if study_name not in names:
        raise ValueError(
            f"No study {study_name!r} in {storage}: its studies are {', '.join(map(repr, names)) or 'none'}. "
            "Pass one of them to --study-name."
        )
    return optuna.load_study(study_name=study_name, storage=optuna_storage)


def best_trial_hint(study: optuna.Study) -> str:
    """How to retrain the study's best trial (or that none has finished)."""
    try:
        best = study.best_trial
    except ValueError:
        return f"Study {study.study_name!r} has no finished trial yet."
    return f"Its best trial is {best.number} (score {best.value:.6g}): retrain it with --trial-id {best.number}."


def find_trial(storage: str, study_name: str, trial_id: int) -> tuple[optuna.trial.FrozenTrial, str]:
    """Trial ``trial_id`` of the study and the hint naming the best trial; clear errors for a bad id."""
    study = load_study(storage, study_name)
    trials = study.trials
    if not 0 <= trial_id < len(trials):
        raise ValueError(
            f"Study {study_name!r} has no trial {trial_id}: its trials are numbered 0 to {len(trials) - 1}. "
            + best_trial_hint(study)
        )
    return trials[trial_id], best_trial_hint(study)
