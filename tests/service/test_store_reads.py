"""The store's pooled connections: fresh data, no open transaction, threads, fork, a new file."""

from __future__ import annotations

import multiprocessing
import os
import shutil
import sqlite3
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from service.store import ResourceRow, Store, new_id, utc_now
from service.store.engine import sqlite_reader
from tests.service.stores import database

__all__ = ["database"]


@pytest.fixture
def store(tmp_path: Path) -> Store:
    """A SQLite store (what these tests check is how SQLite files are read)."""
    s = Store(tmp_path / "db" / "db.sqlite3")
    assert s.path is not None
    s.path.parent.mkdir()
    s.initialize()
    return s


@pytest.fixture
def any_store(database: Path | str) -> Store:
    """A store on SQLite or PostgreSQL."""
    s = Store(database)
    s.initialize()
    return s


def _row(resource_id: str) -> ResourceRow:
    return ResourceRow(
        id=resource_id,
        kind="dataset",
        created_at=utc_now(),
        status="ready",
        parent_id=None,
        job_id=None,
        request={"k": "v"},
    )


def _reader_connection(store: Store) -> sqlite3.Connection:
    reader = sqlite_reader(store.url)
    assert reader is not None
    return reader.connection()


def _insert_in_other_process(target: Path | str, resource_id: str) -> None:
    Store(target).insert(_row(resource_id))


def _delete_in_other_process(target: Path | str, resource_id: str) -> None:
    Store(target).delete([resource_id])


def _in_spawned_process(target: object, *args: object) -> None:
    process = multiprocessing.get_context("spawn").Process(target=target, args=args)
    process.start()
    process.join(timeout=60)
    assert process.exitcode == 0


def test_a_read_sees_rows_another_process_wrote_and_deleted_after_the_last_read(
    any_store: Store, database: Path | str
) -> None:
    store = any_store
    resource_id = new_id("dataset")
    assert store.get("dataset", resource_id) is None  # opens a pooled connection
    _in_spawned_process(_insert_in_other_process, database, resource_id)
    row = store.get("dataset", resource_id)
    assert row is not None
    assert row.request == {"k": "v"}
    assert store.all_ids() == {resource_id}
    _in_spawned_process(_delete_in_other_process, database, resource_id)
    assert store.get("dataset", resource_id) is None
    assert store.list_resources("dataset", offset=0, limit=10) == ([], 0)


def test_a_read_sees_a_write_of_another_connection_in_the_same_thread(store: Store) -> None:
    first, second = new_id("dataset"), new_id("dataset")
    store.insert(_row(first))
    assert store.all_ids() == {first}
    store.insert(_row(second))
    assert store.all_ids() == {first, second}
    assert store.path is not None
    with sqlite3.connect(store.path) as conn:
        conn.execute("DELETE FROM resources WHERE id = ?", (first,))
    assert store.all_ids() == {second}


def test_reads_leave_no_snapshot_open_so_a_checkpoint_can_empty_the_wal(store: Store) -> None:
    ids = [new_id("dataset") for _ in range(5)]
    for resource_id in ids:
        store.insert(_row(resource_id))
    assert store.get("dataset", ids[0]) is not None
    assert store.list_resources("dataset", offset=0, limit=2)[1] == 5
    assert store.job_counts()["queued"] == 0
    assert store.path is not None
    with sqlite3.connect(store.path) as conn:
        busy, wal_frames, checkpointed = conn.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()
    # A reader holding a snapshot would make TRUNCATE report busy = 1.
    assert (busy, wal_frames, checkpointed) == (0, 0, 0)


def test_a_database_deleted_and_created_again_at_the_same_path_is_read_afresh(
    store: Store,
) -> None:
    old, new = new_id("dataset"), new_id("dataset")
    store.insert(_row(old))
    assert store.all_ids() == {old}
    assert store.path is not None
    shutil.rmtree(store.path.parent)
    store.path.parent.mkdir()
    replacement = Store(store.path)
    replacement.initialize()
    replacement.insert(_row(new))
    assert store.all_ids() == {new}
    assert store.get("dataset", old) is None


def test_each_thread_reads_on_its_own_connection(any_store: Store) -> None:
    store = any_store
    resource_id = new_id("dataset")
    store.insert(_row(resource_id))

    def read(_: int) -> str | None:
        row = store.get("dataset", resource_id)
        return None if row is None else row.id

    # sqlite3 raises ProgrammingError when a connection is used by a thread other than the
    # one that opened it, so one shared connection would fail here.
    with ThreadPoolExecutor(max_workers=4) as pool:
        assert list(pool.map(read, range(200))) == [resource_id] * 200


def test_a_forked_child_reads_on_a_new_connection_and_the_parent_keeps_reading(
    store: Store,
) -> None:
    before, after = new_id("dataset"), new_id("dataset")
    store.insert(_row(before))
    parent_connection = id(_reader_connection(store))
    assert store.all_ids() == {before}
    go_r, go_w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: report through the exit code, never return into pytest
        code = 1
        try:
            os.read(go_r, 1)
            fresh = id(_reader_connection(store)) != parent_connection
            code = 0 if fresh and store.all_ids() == {before, after} else 2
        finally:
            os._exit(code)
    store.insert(_row(after))
    os.write(go_w, b"x")
    _, status = os.waitpid(pid, 0)
    os.close(go_r)
    os.close(go_w)
    assert os.waitstatus_to_exitcode(status) == 0
    assert id(_reader_connection(store)) == parent_connection
    assert store.all_ids() == {before, after}
