"""SQLAlchemy engines for the store: one per database and process, SQLite or PostgreSQL.

The store names its database by a URL (``sqlite:///…`` or ``postgresql://…``) or, for the
default, by the path of the SQLite file. :func:`engine_for` keeps one engine per URL in each
process, so the many short-lived :class:`~service.store.Store` objects (one per job, per
task) share one connection pool. A forked child gets engines of its own: a connection must
never be used on both sides of a fork.

SQLite connections are set up as the store has always used them: ``synchronous=FULL`` (every
commit is on disk before it is acknowledged, also in WAL mode), foreign keys on, a 30 s busy
timeout between processes, and the driver in autocommit mode, so that a read is a statement of
its own and never holds a snapshot between calls; writes open their transactions with ``BEGIN
IMMEDIATE`` (see :meth:`service.store.Store._transaction`). A pooled connection whose file was
deleted or replaced is dropped at checkout: it would otherwise go on reading the unlinked file.
"""

from __future__ import annotations

import functools
import os
import sqlite3
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sqlalchemy import ClauseElement, Compiled, Engine, create_engine, event, exc
from sqlalchemy.engine import URL, make_url
from sqlalchemy.pool import ConnectionPoolEntry, PoolProxiedConnection

__all__ = ["SqliteReader", "database_url", "enable_wal", "engine_for", "is_sqlite", "sqlite_path"]

_LOCK = threading.Lock()
_ENGINES: dict[tuple[int, str], tuple[Engine, SqliteReader | None]] = {}
# Engines a forked child inherited from its parent. SQLite says never to carry a connection
# across fork(); the child never uses them and keeps them referenced instead of letting them
# be closed, since a close is also a use (it may checkpoint the WAL).
_INHERITED: list[tuple[Engine, SqliteReader | None]] = []


def database_url(target: Path | str) -> URL:
    """The SQLAlchemy URL of a store: a path is a SQLite file; ``postgresql://`` uses psycopg 3.

    Raises:
        ValueError: The URL names a backend other than SQLite or PostgreSQL.
    """
    if isinstance(target, Path) or "://" not in target:
        return URL.create("sqlite", database=str(target))
    url = make_url(target)
    if url.get_backend_name() not in ("sqlite", "postgresql"):
        msg = f"database URL must be sqlite:// or postgresql://, got {url.drivername!r}"
        raise ValueError(msg)
    if url.drivername == "postgresql":
        url = url.set(drivername="postgresql+psycopg")
    return url


def is_sqlite(url: URL) -> bool:
    """Whether ``url`` names a SQLite database."""
    return url.get_backend_name() == "sqlite"


def sqlite_path(url: URL) -> Path | None:
    """The file of a SQLite URL (None for PostgreSQL)."""
    return Path(url.database or "") if is_sqlite(url) else None


def engine_for(url: URL) -> Engine:
    """This process's engine for ``url`` (created on first use)."""
    return _per_process(url)[0]


def sqlite_reader(url: URL) -> SqliteReader | None:
    """This process's reader of the SQLite database ``url`` (None for PostgreSQL)."""
    return _per_process(url)[1]


def _per_process(url: URL) -> tuple[Engine, SqliteReader | None]:
    key = (os.getpid(), _url_key(url))
    found = _ENGINES.get(key)  # without the lock: a dict read is atomic, and hot
    if found is not None:
        return found
    with _LOCK:
        found = _ENGINES.get(key)
        if found is None:
            for (pid, name), inherited in list(_ENGINES.items()):
                if pid != key[0]:
                    _INHERITED.append(inherited)
                    del _ENGINES[(pid, name)]
            path = sqlite_path(url)
            if path is None:
                found = (_postgres_engine(url), None)
            else:
                engine = _sqlite_engine(url, path)
                found = (engine, SqliteReader(engine, path))
            _ENGINES[key] = found
        return found


@functools.lru_cache(maxsize=256)
def _url_key(url: URL) -> str:
    return url.render_as_string(hide_password=False)


_WAL_WAIT_S = 30.0
"""How long a start-up retries the switch to WAL (the busy timeout of every other lock)."""


def enable_wal(engine: Engine) -> None:
    """Switch a SQLite file to WAL (persistent in the file), waiting out other start-ups.

    SQLite answers ``PRAGMA journal_mode = WAL`` with "database is locked" at once, without
    its busy handler, while another connection holds a lock on the file: three nodes starting
    on a new file at once under load hit it (measured: 2 start-ups in 40). So the switch is
    retried, with a short back-off, for as long as any other lock would be waited for.
    """
    deadline = time.monotonic() + _WAL_WAIT_S
    pause = 0.01
    while True:
        try:
            with engine.connect() as conn:
                conn.exec_driver_sql("PRAGMA journal_mode = WAL")
            return
        except exc.OperationalError as err:
            if "locked" not in str(err.orig) or time.monotonic() + pause > deadline:
                raise
        time.sleep(pause)
        pause = min(2 * pause, 0.5)


def _postgres_engine(url: URL) -> Engine:
    # Overflow connections beyond the pool are closed when returned: the API's thread pool
    # may read from many threads at once, and none should wait for a connection.
    return create_engine(url, pool_size=5, max_overflow=20, pool_timeout=30)


def _open_sqlite(path: Path, *, pooled: bool = True) -> sqlite3.Connection:
    # isolation_level=None: the driver never opens a transaction by itself. A pooled
    # connection moves between threads (one at a time); a reader's never does.
    conn = sqlite3.connect(path, timeout=30.0, isolation_level=None, check_same_thread=not pooled)
    for pragma in ("foreign_keys = ON", "busy_timeout = 30000", "synchronous = FULL"):
        conn.execute(f"PRAGMA {pragma}")
    return conn


@functools.lru_cache(maxsize=64)
def _compiled(statement: ClauseElement, engine: Engine) -> tuple[str, list[str], dict[str, Any]]:
    """SQL text, parameter names in order, and default values of ``statement``.

    Statements hash by identity, so the module-level ones are compiled once per engine.
    """
    compiled: Compiled = statement.compile(dialect=engine.dialect)
    names = list(compiled.positiontup or [])  # type: ignore[attr-defined]
    return str(compiled), names, dict(compiled.params)


class SqliteReader:
    """Reads of a SQLite database on one plain ``sqlite3`` connection per thread.

    The hot reads (act and healthz read one row each) cost several times more through
    SQLAlchemy's connection and result layers than the query itself (bench/README.md,
    "Store reads"), so reads take this shorter path: the statement is compiled by
    SQLAlchemy once, and run on the thread's own connection. The connection is in autocommit
    mode and every read fetches all its rows, so it never holds a snapshot between calls (in
    WAL mode each read sees every commit before it, by any process); ``query_only`` makes a
    write through it fail. It is reopened when the file at the path is no longer the one it
    opened (deleted, or replaced by a new database).
    """

    def __init__(self, engine: Engine, path: Path) -> None:
        self._engine = engine
        self._path = path
        self._local = threading.local()

    def connection(self) -> sqlite3.Connection:
        """This thread's read connection, opened on first use."""
        local = self._local
        conn: sqlite3.Connection | None = getattr(local, "conn", None)
        file_id = _file_id(self._path)
        if conn is not None:
            if local.file_id == file_id and file_id is not None:
                return conn
            conn.close()
        conn = _open_sqlite(self._path, pooled=False)
        conn.execute("PRAGMA query_only = ON")
        local.conn, local.file_id = conn, _file_id(self._path)
        return conn

    def read(self, statement: ClauseElement, params: Mapping[str, Any]) -> list[dict[str, Any]]:
        """Every row of ``statement`` with ``params`` (column name → value)."""
        sql, names, defaults = _compiled(statement, self._engine)
        values = {**defaults, **params} if defaults else params
        cursor = self.connection().execute(sql, [values[n] for n in names])
        columns = [d[0] for d in cursor.description]
        return [dict(zip(columns, row, strict=True)) for row in cursor.fetchall()]


def _file_id(path: Path) -> tuple[int, int] | None:
    """(device, inode) of the file at ``path``, None if there is none."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return st.st_dev, st.st_ino


def _sqlite_engine(url: URL, path: Path) -> Engine:
    engine = create_engine(
        url, creator=lambda: _open_sqlite(path), pool_size=5, max_overflow=-1, pool_timeout=30
    )

    @event.listens_for(engine, "connect")
    def _setup(dbapi_connection: Any, record: ConnectionPoolEntry) -> None:
        record.info["file_id"] = _file_id(path)

    @event.listens_for(engine, "checkout")
    def _same_file(
        dbapi_connection: Any, record: ConnectionPoolEntry, proxy: PoolProxiedConnection
    ) -> None:
        current = _file_id(path)
        if current is None or record.info.get("file_id") != current:
            # The pool closes this connection and opens a new one on the current file.
            msg = f"SQLite file {str(path)!r} was deleted or replaced"
            raise exc.DisconnectionError(msg)

    return engine
