"""The store's semantics, on SQLite and on PostgreSQL alike (the ``database`` fixture)."""

import re
import sqlite3
import threading
from pathlib import Path

import pytest

from service.store import SCHEMA_VERSION, JobRow, ResourceRow, Store, new_id, utc_now
from tests.service.stores import database

__all__ = ["database"]


@pytest.fixture
def store(database: Path | str) -> Store:
    s = Store(database)
    s.initialize()
    return s


def _resource(kind: str, parent: str | None = None, job: str | None = None) -> ResourceRow:
    return ResourceRow(
        id=new_id(kind),
        kind=kind,  # type: ignore[arg-type]
        created_at=utc_now(),
        status="processing" if job else "ready",
        parent_id=parent,
        job_id=job,
        request={"k": kind},
    )


def _job(target: str) -> JobRow:
    return JobRow(
        id=new_id("job"), kind="solve", target_id=target, created_at=utc_now(), status="queued"
    )


def test_ids_are_random_and_carry_their_kind() -> None:
    ids = {new_id("dataset") for _ in range(100)}
    assert len(ids) == 100
    assert all(re.fullmatch(r"ds_[0-9a-f]{16}", i) for i in ids)
    assert re.fullmatch(r"jb_[0-9a-f]{16}", new_id("job"))


def test_the_schema_is_created_with_its_version_and_initialize_is_idempotent(
    store: Store,
) -> None:
    assert SCHEMA_VERSION == 3
    assert store.schema_version() == SCHEMA_VERSION
    store.initialize()
    assert store.schema_version() == SCHEMA_VERSION


def test_a_sqlite_store_is_in_wal_mode(tmp_path: Path) -> None:
    store = Store(tmp_path / "db.sqlite3")
    store.initialize()
    assert store.path is not None
    with sqlite3.connect(store.path) as conn:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_resources_round_trip_and_list_in_pages(store: Store) -> None:
    rows = [_resource("dataset") for _ in range(5)]
    for r in rows:
        store.insert(r)
    store.insert(_resource("model", parent=rows[0].id))
    assert store.get("dataset", rows[2].id) == rows[2]
    assert store.get("model", rows[2].id) is None
    page, count = store.list_resources("dataset", offset=1, limit=2)
    assert count == 5
    assert [p.id for p in page] == [rows[1].id, rows[2].id]
    assert store.list_resources("dataset", offset=5, limit=2) == ([], 5)
    assert store.list_resources("dataset", offset=10**9, limit=500) == ([], 5)


def test_resources_and_jobs_are_listed_by_status(store: Store) -> None:
    ready = [_resource("policy") for _ in range(3)]
    for r in ready:
        store.insert(r)
    waiting = [_job(new_id("policy")) for _ in range(2)]
    for j in waiting:
        store.insert(_resource("policy", job=j.id), j)
    store.start_job(waiting[1].id)
    page, count = store.list_resources("policy", offset=0, limit=10, status="ready")
    assert (count, [p.id for p in page]) == (3, [r.id for r in ready])
    assert store.list_resources("policy", offset=1, limit=1, status="processing")[1] == 2
    assert store.list_resources("policy", offset=0, limit=10, status="failed") == ([], 0)
    assert store.list_resources("policy", offset=0, limit=10)[1] == 5
    queued, n_queued = store.list_jobs(offset=0, limit=10, status="queued")
    assert (n_queued, [j.id for j in queued]) == (1, [waiting[0].id])
    assert [j.id for j in store.list_jobs(offset=0, limit=10, status="running")[0]] == [
        waiting[1].id
    ]
    assert store.list_jobs(offset=0, limit=1)[1] == 2


def test_dependents_are_found_through_every_generation(store: Store) -> None:
    ds = _resource("dataset")
    md = _resource("model", parent=ds.id)
    po1, po2 = _resource("policy", parent=md.id), _resource("policy", parent=md.id)
    unrelated = _resource("dataset")
    other = _resource("model", parent=unrelated.id)
    for r in (ds, md, po1, po2, unrelated, other):
        store.insert(r)
    assert [r.id for r in store.dependents(ds.id)] == [md.id, po1.id, po2.id]
    assert store.dependents(po1.id) == []
    assert [r.id for r in store.dependents(unrelated.id)] == [other.id]


def test_a_resource_is_deleted_with_its_dependents_in_any_order(store: Store) -> None:
    ds = _resource("dataset")
    md = _resource("model", parent=ds.id)
    po = _resource("policy", parent=md.id)
    keep = _resource("dataset")
    for r in (ds, md, po, keep):
        store.insert(r)
    store.delete([ds.id, md.id, po.id])  # parent first: only a deferred check allows it
    assert store.all_ids() == {keep.id}


def test_a_job_runs_and_its_success_makes_the_resource_ready(store: Store) -> None:
    job = _job("po_0000000000000000")
    res = ResourceRow(
        id="po_0000000000000000",
        kind="policy",
        created_at=utc_now(),
        status="processing",
        parent_id=None,
        job_id=job.id,
        request={},
    )
    store.insert(res, job)
    assert store.start_job(job.id)
    assert not store.start_job(job.id)
    assert store.report_progress(job.id, 0.5, 7, 1e-3, stage="iterating") is False
    running = store.get_job(job.id)
    assert running is not None
    assert (running.status, running.progress, running.iteration, running.residual) == (
        "running",
        0.5,
        7,
        1e-3,
    )
    assert running.stage == "iterating"
    assert store.complete_job(job.id, "succeeded", summary={"ok": True})
    assert not store.complete_job(job.id, "failed", error={"detail": "late"})
    done = store.get_job(job.id)
    assert done is not None
    assert (done.status, done.progress, done.error) == ("succeeded", 1.0, None)
    after = store.get("policy", res.id)
    assert after is not None
    assert (after.status, after.summary) == ("ready", {"ok": True})


def test_of_two_concurrent_starts_exactly_one_wins(store: Store) -> None:
    jobs = [_job(new_id("policy")) for _ in range(20)]
    for j in jobs:
        store.insert(_resource("policy", job=j.id), j)
    wins: list[bool] = []
    lock = threading.Lock()

    def start_all() -> None:
        for j in jobs:
            won = store.start_job(j.id)
            with lock:
                wins.append(won)

    threads = [threading.Thread(target=start_all) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert (len(wins), sum(wins)) == (40, 20)


def test_cancellation_is_a_flag_that_progress_reports_return(store: Store) -> None:
    job = _job("po_1111111111111111")
    store.insert(_resource("dataset"), job)
    store.start_job(job.id)
    flagged = store.request_cancel(job.id)
    assert flagged is not None
    assert flagged.cancel_requested
    assert store.report_progress(job.id, 0.1, None, None) is True


def test_a_job_that_ended_meanwhile_is_told_to_stop(store: Store) -> None:
    job = _job("po_3333333333333333")
    store.insert(_resource("dataset"), job)
    store.start_job(job.id)
    store.complete_job(job.id, "failed", error={"detail": "its node stopped"})
    assert store.report_progress(job.id, 0.2, None, None) is True
    row = store.get_job(job.id)
    assert row is not None
    assert (row.status, row.progress) == ("failed", 0.0)


def test_a_queued_job_flagged_for_cancellation_never_starts(store: Store) -> None:
    job = _job("po_2222222222222222")
    store.insert(_resource("dataset"), job)
    store.request_cancel(job.id)
    assert not store.start_job(job.id)


def test_recovery_fails_interrupted_jobs_and_their_resources(store: Store) -> None:
    running, queued, finished = _job("x"), _job("y"), _job("z")
    res = [_resource("policy", job=j.id) for j in (running, queued, finished)]
    for r, j in zip(res, (running, queued, finished), strict=True):
        store.insert(r, j)
    store.start_job(running.id)
    store.start_job(finished.id)
    store.complete_job(finished.id, "succeeded", summary={})
    error = {"detail": "interrupted by a restart"}
    assert sorted(store.recover(error)) == sorted([running.id, queued.id])
    for j in (running, queued):
        row = store.get_job(j.id)
        assert row is not None
        assert (row.status, row.error) == ("failed", error)
    statuses = [store.get("policy", r.id).status for r in res]  # type: ignore[union-attr]
    assert statuses == ["failed", "failed", "ready"]
    assert store.job_counts() == {
        "queued": 0,
        "running": 0,
        "succeeded": 1,
        "failed": 2,
        "cancelled": 0,
    }
