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

import os
import threading
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event, exc
from sqlalchemy.engine import URL, make_url
from sqlalchemy.pool import ConnectionPoolEntry, PoolProxiedConnection

__all__ = ["database_url", "engine_for", "is_sqlite", "sqlite_path"]

_LOCK = threading.Lock()
_ENGINES: dict[tuple[int, str], Engine] = {}
# Engines a forked child inherited from its parent. SQLite says never to carry a connection
# across fork(); the child never uses them and keeps them referenced instead of letting them
# be closed, since a close is also a use (it may checkpoint the WAL).
_INHERITED: list[Engine] = []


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
    key = (os.getpid(), url.render_as_string(hide_password=False))
    with _LOCK:
        engine = _ENGINES.get(key)
        if engine is None:
            for (pid, _), inherited in list(_ENGINES.items()):
                if pid != key[0]:
                    _INHERITED.append(inherited)
                    del _ENGINES[(pid, _)]
            path = sqlite_path(url)
            engine = _postgres_engine(url) if path is None else _sqlite_engine(url, path)
            _ENGINES[key] = engine
        return engine


def _postgres_engine(url: URL) -> Engine:
    # Overflow connections beyond the pool are closed when returned: the API's thread pool
    # may read from many threads at once, and none should wait for a connection.
    return create_engine(url, pool_size=5, max_overflow=20, pool_timeout=30)


def _file_id(path: Path) -> tuple[int, int] | None:
    """(device, inode) of the file at ``path``, None if there is none."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return st.st_dev, st.st_ino


def _sqlite_engine(url: URL, path: Path) -> Engine:
    engine = create_engine(
        url, connect_args={"timeout": 30.0}, pool_size=5, max_overflow=-1, pool_timeout=30
    )

    @event.listens_for(engine, "connect")
    def _setup(dbapi_connection: Any, record: ConnectionPoolEntry) -> None:
        # isolation_level=None: the driver never opens a transaction by itself.
        dbapi_connection.isolation_level = None
        for pragma in ("foreign_keys = ON", "busy_timeout = 30000", "synchronous = FULL"):
            dbapi_connection.execute(f"PRAGMA {pragma}")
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
