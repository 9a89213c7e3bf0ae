"""The store's dataset parts (schema version 3), on SQLite and on PostgreSQL."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
from alembic import command
from alembic.config import Config
from sqlalchemy import create_engine, inspect, text
from sqlalchemy.exc import IntegrityError

from service.store import JobRow, ResourceRow, Store, migrate, new_id, utc_now
from service.store.engine import database_url
from tests.service.stores import database

__all__ = ["database"]


def _dataset(store: Store) -> str:
    dataset_id = new_id("dataset")
    store.insert(
        ResourceRow(
            id=dataset_id,
            kind="dataset",
            created_at=utc_now(),
            status="ready",
            parent_id=None,
            job_id=None,
            request={"spec": 1},
            summary={"rows": 10},
        )
    )
    return dataset_id


def _append_job(dataset_id: str) -> JobRow:
    return JobRow(
        id=new_id("job"), kind="append", target_id=dataset_id, created_at=utc_now(), status="queued"
    )


@pytest.fixture
def store(database: Path | str) -> Store:
    s = Store(database)
    s.initialize()
    return s


def test_parts_are_numbered_from_1_and_end_with_their_job(store: Store) -> None:
    dataset_id = _dataset(store)
    jobs = [_append_job(dataset_id) for _ in range(3)]
    assert [store.insert_part(job, 100 + k).number for k, job in enumerate(jobs)] == [1, 2, 3]
    assert store.complete_job(jobs[0].id, "succeeded", summary={"rows": 7})
    error = {"detail": "row 1 is bad"}
    assert store.complete_job(jobs[1].id, "failed", error=error)
    parts = store.list_parts(dataset_id)
    assert [(p.number, p.status, p.size_bytes) for p in parts] == [
        (1, "ready", 100),
        (2, "failed", 101),
        (3, "processing", 102),
    ]
    assert (parts[0].summary, parts[1].error, parts[2].job_id) == ({"rows": 7}, error, jobs[2].id)
    # The dataset's own row is not touched by its parts' jobs.
    dataset = store.get("dataset", dataset_id)
    assert dataset is not None
    assert (dataset.status, dataset.summary) == ("ready", {"rows": 10})
    # Restart recovery fails the part whose parse was interrupted, with its job.
    assert store.recover({"detail": "interrupted"}) == [jobs[2].id]
    last = store.list_parts(dataset_id)[2]
    assert (last.status, last.error) == ("failed", {"detail": "interrupted"})


def test_appends_racing_on_one_dataset_get_distinct_numbers(store: Store) -> None:
    dataset_id = _dataset(store)
    numbers: list[int] = []
    errors: list[BaseException] = []

    def append() -> None:
        try:
            numbers.append(
                Store(store.url.render_as_string(False))
                .insert_part(_append_job(dataset_id), 1)
                .number
            )
        except BaseException as err:  # reported below
            errors.append(err)

    threads = [threading.Thread(target=append) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert errors == []
    assert sorted(numbers) == [1, 2, 3, 4]


def test_a_part_of_a_missing_dataset_is_refused_and_deleting_a_dataset_drops_its_parts(
    store: Store,
) -> None:
    with pytest.raises(IntegrityError):
        store.insert_part(_append_job("ds_00000000000000aa"), 1)
    assert store.list_parts("ds_00000000000000aa") == []
    dataset_id = _dataset(store)
    store.insert_part(_append_job(dataset_id), 1)
    store.delete([dataset_id])
    assert store.list_parts(dataset_id) == []
    assert store.get("dataset", dataset_id) is None


def test_a_database_at_revision_2_gets_the_parts_table_and_keeps_its_rows(
    database: Path | str,
) -> None:
    engine = create_engine(database_url(database))
    config = Config()
    config.set_main_option("script_location", str(Path(migrate.__file__).with_name("migrations")))
    with engine.begin() as conn:
        config.attributes["connection"] = conn
        command.upgrade(config, "0002")
        conn.execute(
            text(
                "INSERT INTO resources (id, kind, created_at, status, request) "
                "VALUES ('ds_00000000000000cc', 'dataset', :now, 'ready', '{}')"
            ),
            {"now": utc_now()},
        )
        assert not inspect(conn).has_table("dataset_parts")
    engine.dispose()
    store = Store(database)
    store.initialize()
    assert store.schema_version() == 3
    engine = create_engine(database_url(database))
    with engine.connect() as conn:
        columns = {c["name"] for c in inspect(conn).get_columns("dataset_parts")}
        revision = conn.execute(text("SELECT version_num FROM alembic_version")).scalar_one()
    engine.dispose()
    assert revision == "0003"
    assert columns == {
        "dataset_id",
        "number",
        "job_id",
        "created_at",
        "status",
        "size_bytes",
        "summary",
        "error",
    }
    assert store.get("dataset", "ds_00000000000000cc") is not None
    assert store.insert_part(_append_job("ds_00000000000000cc"), 5).number == 1
