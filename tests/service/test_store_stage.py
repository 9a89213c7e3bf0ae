"""The jobs' ``stage`` column (schema version 2) and the migration of a version-1 database."""

import sqlite3
from pathlib import Path

from service.store import SCHEMA_VERSION, Store
from tests.service.stores import insert_queued_solve

# A version-1 database, as SigmaQ created it before the stage column.
_V1 = """
CREATE TABLE schema_version (version INTEGER NOT NULL);
INSERT INTO schema_version (version) VALUES (1);
CREATE TABLE resources (
    id TEXT PRIMARY KEY, kind TEXT NOT NULL, created_at TEXT NOT NULL, status TEXT NOT NULL,
    parent_id TEXT REFERENCES resources(id), job_id TEXT, request TEXT NOT NULL, summary TEXT,
    error TEXT
);
CREATE INDEX resources_kind ON resources(kind, created_at);
CREATE INDEX resources_parent ON resources(parent_id);
CREATE TABLE jobs (
    id TEXT PRIMARY KEY, kind TEXT NOT NULL, target_id TEXT NOT NULL, created_at TEXT NOT NULL,
    status TEXT NOT NULL, progress REAL NOT NULL DEFAULT 0, iteration INTEGER, residual REAL,
    error TEXT, cancel_requested INTEGER NOT NULL DEFAULT 0, started_at TEXT, finished_at TEXT
);
INSERT INTO jobs (id, kind, target_id, created_at, status, progress)
VALUES ('jb_0000000000000001', 'solve', 'po_0000000000000001', '2026-01-01T00:00:00Z',
        'succeeded', 1.0);
"""


def _running_job(store: Store) -> str:
    job = insert_queued_solve(store)
    assert store.start_job(job.id)
    return job.id


def test_a_version_1_database_is_migrated_and_keeps_its_jobs(tmp_path: Path) -> None:
    path = tmp_path / "db.sqlite3"
    with sqlite3.connect(path) as conn:
        conn.executescript(_V1)
    store = Store(path)
    store.initialize()
    assert SCHEMA_VERSION == 3
    assert store.schema_version() == 3
    old = store.get_job("jb_0000000000000001")
    assert old is not None
    assert (old.status, old.progress, old.stage) == ("succeeded", 1.0, None)
    job_id = _running_job(store)
    store.report_progress(job_id, 0.5, None, None, stage="fit")
    job = store.get_job(job_id)
    assert job is not None
    assert job.stage == "fit"
    store.initialize()  # a second start finds version 3 and changes nothing
    assert store.schema_version() == 3


def test_a_progress_report_without_a_stage_keeps_the_current_one(tmp_path: Path) -> None:
    store = Store(tmp_path / "db.sqlite3")
    store.initialize()
    job_id = _running_job(store)
    job = store.get_job(job_id)
    assert job is not None
    assert job.stage is None
    store.report_progress(job_id, 0.1, None, None, stage="solve ξ 1 of 2")
    store.report_progress(job_id, 0.2, 3, 0.5)
    job = store.get_job(job_id)
    assert job is not None
    assert (job.progress, job.iteration, job.stage) == (0.2, 3, "solve ξ 1 of 2")
    store.report_progress(job_id, 0.6, None, None, stage="evaluate")
    job = store.get_job(job_id)
    assert job is not None
    assert job.stage == "evaluate"
