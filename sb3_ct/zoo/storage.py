"""
Optuna storages as ``--storage`` names them: a ``.log`` journal file (one machine, no server) or a database
URL such as ``postgresql://user@host:5432/optuna`` (several machines; ``pip install sb3-ct[postgres]``).
"""

from __future__ import annotations

import time

import optuna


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
