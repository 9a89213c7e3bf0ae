"""Schema migrations (Alembic): from empty, from revisions 1 and 2, from the pre-Alembic file."""

from __future__ import annotations

import re
import sqlite3
import threading
from pathlib import Path

import pytest
from alembic import command
from alembic.config import Config
from sqlalchemy import create_engine, inspect, text

from service.store import SCHEMA_VERSION, Store, migrate, utc_now
from service.store.engine import database_url
from service.store.migrate import SchemaMismatch
from tests.service.stores import database

__all__ = ["database"]

# The schema SQL of SigmaQ before Alembic (schema version 1), as it created every data dir.
V1_SCHEMA = """
CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS resources (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    created_at TEXT NOT NULL,
    status TEXT NOT NULL,
    parent_id TEXT REFERENCES resources(id),
    job_id TEXT,
    request TEXT NOT NULL,
    summary TEXT,
    error TEXT
);
CREATE INDEX IF NOT EXISTS resources_kind ON resources(kind, created_at);
CREATE INDEX IF NOT EXISTS resources_parent ON resources(parent_id);
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    target_id TEXT NOT NULL,
    created_at TEXT NOT NULL,
    status TEXT NOT NULL,
    progress REAL NOT NULL DEFAULT 0,
    iteration INTEGER,
    residual REAL,
    error TEXT,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    started_at TEXT,
    finished_at TEXT
);
CREATE INDEX IF NOT EXISTS jobs_created ON jobs(created_at);
INSERT INTO schema_version (version) VALUES (1);
"""

JOB_COLUMNS_V2 = {"stage", "owner_node", "heartbeat_at", "lease_expires_at"}


def _columns_and_revision(target: Path | str) -> tuple[set[str], set[str], str]:
    engine = create_engine(database_url(target))
    try:
        with engine.connect() as conn:
            inspector = inspect(conn)
            columns = {c["name"] for c in inspector.get_columns("jobs")}
            indexes = {i["name"] for i in inspector.get_indexes("jobs")}
            revision = conn.execute(text("SELECT version_num FROM alembic_version")).scalar_one()
    finally:
        engine.dispose()
    return columns, indexes, revision


def test_an_empty_database_gets_every_revision(database: Path | str) -> None:
    store = Store(database)
    store.initialize()
    assert store.schema_version() == SCHEMA_VERSION == 3
    columns, indexes, revision = _columns_and_revision(database)
    assert columns >= JOB_COLUMNS_V2 | {"id", "status", "progress", "cancel_requested"}
    assert indexes >= {"jobs_created", "jobs_owner", "jobs_status"}
    assert revision == "0003"


def test_a_version_1_sqlite_file_is_upgraded_in_place_and_keeps_its_rows(tmp_path: Path) -> None:
    path = tmp_path / "sigmaq.sqlite3"
    created = utc_now()
    with sqlite3.connect(path) as conn:
        conn.executescript(V1_SCHEMA)
        conn.execute(
            "INSERT INTO resources (id, kind, created_at, status, parent_id, job_id, request) "
            "VALUES ('ds_00000000000000aa', 'dataset', ?, 'processing', NULL, "
            "'jb_00000000000000aa', '{\"spec\": 1}')",
            (created,),
        )
        conn.execute(
            "INSERT INTO jobs (id, kind, target_id, created_at, status, progress, iteration, "
            "residual) VALUES ('jb_00000000000000aa', 'ingest', 'ds_00000000000000aa', ?, "
            "'running', 0.25, 3, 0.5)",
            (created,),
        )
    conn.close()
    store = Store(path)
    store.initialize()
    assert store.schema_version() == 3
    columns, _, revision = _columns_and_revision(path)
    assert columns >= JOB_COLUMNS_V2
    assert revision == "0003"
    dataset = store.get("dataset", "ds_00000000000000aa")
    assert dataset is not None
    assert (dataset.status, dataset.request, dataset.created_at) == (
        "processing",
        {"spec": 1},
        created,
    )
    job = store.get_job("jb_00000000000000aa")
    assert job is not None
    assert (job.status, job.progress, job.iteration, job.residual) == ("running", 0.25, 3, 0.5)
    assert (job.stage, job.owner_node, job.lease_expires_at) == (None, None, None)
    # The restart rule still applies to what the old version left running.
    assert store.recover({"detail": "interrupted"}) == ["jb_00000000000000aa"]
    store.initialize()
    assert store.schema_version() == 3


def test_a_database_of_a_newer_schema_version_is_refused_unchanged(database: Path | str) -> None:
    store = Store(database)
    store.initialize()
    engine = create_engine(database_url(database))
    with engine.begin() as conn:
        conn.execute(text("UPDATE schema_version SET version = 99"))
    engine.dispose()
    msg = f"database {store.name!r} has schema version 99, this SigmaQ expects 3"
    with pytest.raises(SchemaMismatch, match=f"^{re.escape(msg)}$"):
        store.initialize()
    assert isinstance(SchemaMismatch(msg), RuntimeError)
    assert store.schema_version() == 99


def test_nodes_starting_at_once_migrate_once(database: Path | str) -> None:
    errors: list[BaseException] = []

    def start() -> None:
        try:
            Store(database).initialize()
        except BaseException as err:  # reported below, with the others
            errors.append(err)

    threads = [threading.Thread(target=start) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert errors == []
    assert Store(database).schema_version() == 3
    assert _columns_and_revision(database)[2] == "0003"


def test_a_postgres_password_is_not_in_messages() -> None:
    store = Store("postgresql://sigmaq:s3cret@db.example:5432/sigmaq")
    assert store.name == "postgresql+psycopg://sigmaq:***@db.example:5432/sigmaq"
    assert not store.is_sqlite
    with pytest.raises(ValueError, match="must be sqlite:// or postgresql://"):
        Store("mysql://x@y/z")


def test_a_database_at_revision_1_is_upgraded_with_its_rows(database: Path | str) -> None:
    engine = create_engine(database_url(database))
    config = Config()
    config.set_main_option("script_location", str(Path(migrate.__file__).with_name("migrations")))
    with engine.begin() as conn:
        config.attributes["connection"] = conn
        command.upgrade(config, "0001")
        conn.execute(
            text(
                "INSERT INTO jobs (id, kind, target_id, created_at, status, residual) "
                "VALUES ('jb_00000000000000bb', 'solve', 'po_00000000000000bb', :now, "
                "'queued', 0.1)"
            ),
            {"now": utc_now()},
        )
    engine.dispose()
    store = Store(database)
    store.initialize()
    assert store.schema_version() == 3
    job = store.get_job("jb_00000000000000bb")
    assert job is not None
    assert (job.status, job.residual, job.stage, job.owner_node) == ("queued", 0.1, None, None)
