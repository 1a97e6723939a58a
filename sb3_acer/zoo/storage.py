"""
Tuning storages that many zoo workers can start on at once: :func:`prepare_study` creates the storage and the study.

``--storage`` values are those of rl-zoo3: a SQLAlchemy URL (sqlite, PostgreSQL, MySQL) or a journal file (a path
ending in ``.log``). One worker at a time creates the storage (a file lock for sqlite, an advisory lock of the server
for PostgreSQL), and creations that fail with a database error are tried again (see ``docs/reliability.md``).
Optuna, SQLAlchemy and filelock are imported inside the functions only.
"""

from __future__ import annotations

import contextlib
import random
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

#: Attempts at creating or opening a study storage (the last error is raised after them)
STORAGE_ATTEMPTS = 10

#: Seconds a worker waits for the lock on a sqlite storage that another worker is creating
STORAGE_LOCK_TIMEOUT = 600.0

# Key of the PostgreSQL advisory lock held while a worker creates the storage (any fixed 64-bit number)
_POSTGRESQL_LOCK_KEY = 0x5B3ACE4


def _sqlite_database(storage: str) -> Path | None:
    """The database file of a sqlite URL (None for other URLs, in-memory databases and journal files)."""
    if storage.endswith(".log") or not storage.startswith("sqlite"):
        return None
    from sqlalchemy.engine import make_url

    database = make_url(storage).database
    if not database or database == ":memory:" or database.startswith("file:"):
        return None
    return Path(database)


def _is_postgresql(storage: str) -> bool:
    return storage.startswith(("postgresql", "postgres:"))


@contextlib.contextmanager
def _storage_creation_lock(storage: str, timeout: float) -> Iterator[None]:
    """
    Hold the lock under which one worker at a time creates the storage.

    sqlite: a file lock next to the database (``study.db.lock``); PostgreSQL: an advisory lock of
    the server (released by the server if the worker dies); journal files: none (Optuna's journal
    appends under its own lock, which also works on network filesystems, and has no schema).
    """
    database = _sqlite_database(storage)
    if database is not None:
        from filelock import FileLock

        database.parent.mkdir(parents=True, exist_ok=True)
        with FileLock(f"{database}.lock", timeout=timeout):
            yield
    elif _is_postgresql(storage):
        import sqlalchemy

        engine = sqlalchemy.create_engine(storage, poolclass=sqlalchemy.pool.NullPool)
        try:
            with engine.connect() as connection:
                connection.execute(sqlalchemy.text(f"SELECT pg_advisory_lock({_POSTGRESQL_LOCK_KEY})"))
                try:
                    yield
                finally:
                    connection.execute(sqlalchemy.text(f"SELECT pg_advisory_unlock({_POSTGRESQL_LOCK_KEY})"))
        finally:
            engine.dispose()
    else:
        yield


def _open_storage(storage: str) -> Any:
    """The Optuna storage of a zoo ``--storage`` value, as rl-zoo3 opens it (``*.log``: a journal file)."""
    import optuna

    if storage.endswith(".log"):
        from optuna.storages.journal import JournalFileBackend

        Path(storage).parent.mkdir(parents=True, exist_ok=True)
        return optuna.storages.JournalStorage(JournalFileBackend(storage))
    return optuna.storages.RDBStorage(storage)


def _transient_storage_errors() -> tuple[type[BaseException], ...]:
    """Errors of a storage that another worker is creating at the same time (worth another attempt)."""
    import optuna

    errors: tuple[type[BaseException], ...] = (optuna.exceptions.StorageInternalError,)
    try:
        from sqlalchemy.exc import DBAPIError
    except ImportError:  # pragma: no cover (optuna needs sqlalchemy)
        return errors
    return (*errors, DBAPIError)


def prepare_study(
    storage: str,
    study_name: str | None,
    direction: Literal["minimize", "maximize"] = "maximize",
    attempts: int = STORAGE_ATTEMPTS,
    lock_timeout: float = STORAGE_LOCK_TIMEOUT,
) -> None:
    """
    Create (or open) a tuning storage and its study, safely when many workers start at once.

    Workers started together on a fresh storage race to create its schema; Optuna then fails in
    some of them (sqlite: ``table alembic_version already exists``, ``UNIQUE constraint failed:
    alembic_version.version_num``; PostgreSQL: ``duplicate key value violates unique constraint
    "pg_type_typname_nsp_index"``). Here one worker at a time creates the storage and the study
    (see :func:`_storage_creation_lock`), and a creation that fails with a database error is tried
    again (up to ``attempts`` times, after random waits that grow to about 5 s), so that the zoo
    then only opens them. ``--storage`` values are those of rl-zoo3: a SQLAlchemy URL (sqlite,
    PostgreSQL, MySQL: retries only) or a journal file (a path ending in ``.log``).

    :param storage: the zoo's ``--storage``
    :param study_name: the zoo's ``--study-name`` (None: only the storage is created, the zoo
        then creates a study of its own)
    :param direction: direction of the study (the zoo maximises the evaluation reward)
    :param attempts: number of attempts before the last error is raised
    :param lock_timeout: seconds to wait for the file lock of a sqlite storage (PostgreSQL's advisory lock waits
        as long as the worker that holds it)
    """
    import optuna

    transient = _transient_storage_errors()
    for attempt in range(attempts):
        try:
            with _storage_creation_lock(storage, lock_timeout):
                opened = _open_storage(storage)
                if study_name is not None:
                    optuna.create_study(storage=opened, study_name=study_name, direction=direction, load_if_exists=True)
            return
        except transient as error:
            if attempt == attempts - 1:
                raise
            wait = min(0.2 * 2**attempt, 5.0) * random.uniform(0.5, 1.5)
            first_line = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            print(f"Creating the study storage failed ({first_line}); trying again in {wait:.1f} s", file=sys.stderr)
            time.sleep(wait)
