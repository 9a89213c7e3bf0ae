"""The switch of a SQLite store to WAL waits for other connections' locks."""

from __future__ import annotations

import sqlite3
import threading
import time
from pathlib import Path

import pytest
from sqlalchemy import exc

from service.store.engine import database_url, enable_wal, engine_for


def _holding_a_write_lock(path: Path) -> sqlite3.Connection:
    conn = sqlite3.connect(path, isolation_level=None)
    conn.execute("CREATE TABLE IF NOT EXISTS t (x)")
    conn.execute("BEGIN IMMEDIATE")
    conn.execute("INSERT INTO t VALUES (1)")
    return conn


def _journal_mode(path: Path) -> str:
    with sqlite3.connect(path) as conn:
        return str(conn.execute("PRAGMA journal_mode").fetchone()[0])


def test_sqlite_refuses_the_switch_at_once_while_another_connection_writes(tmp_path: Path):
    # The behaviour enable_wal works around: no busy handler for this pragma.
    path = tmp_path / "db.sqlite3"
    holder = _holding_a_write_lock(path)
    conn = sqlite3.connect(path, timeout=30.0, isolation_level=None)
    started = time.monotonic()
    with pytest.raises(sqlite3.OperationalError, match="locked"):
        conn.execute("PRAGMA journal_mode = WAL")
    assert time.monotonic() - started < 5.0
    holder.rollback()


def test_the_switch_waits_until_the_other_writer_commits(tmp_path: Path):
    path = tmp_path / "db.sqlite3"
    holder = _holding_a_write_lock(path)
    errors: list[BaseException] = []

    def switch() -> None:
        try:
            enable_wal(engine_for(database_url(path)))
        except BaseException as err:  # reported below
            errors.append(err)

    thread = threading.Thread(target=switch)
    thread.start()
    time.sleep(0.3)
    assert thread.is_alive()  # still waiting for the lock
    holder.execute("COMMIT")
    thread.join(timeout=30)
    assert errors == []
    assert _journal_mode(path) == "wal"


def test_the_switch_gives_up_after_its_deadline(tmp_path: Path, monkeypatch):
    monkeypatch.setattr("service.store.engine._WAL_WAIT_S", 0.2)
    path = tmp_path / "db.sqlite3"
    holder = _holding_a_write_lock(path)
    with pytest.raises(exc.OperationalError, match="locked"):
        enable_wal(engine_for(database_url(path)))
    holder.rollback()
    assert _journal_mode(path) == "delete"
