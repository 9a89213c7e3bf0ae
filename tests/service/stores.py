"""The store fixtures of the store tests (each runs on SQLite and on PostgreSQL) and a row maker."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from service.store import JobRow, ResourceRow, Store, new_id, utc_now

__all__ = ["BACKENDS", "database", "insert_queued_solve"]

BACKENDS = ["sqlite", "postgresql"]


@pytest.fixture(params=BACKENDS)
def database(request: pytest.FixtureRequest, tmp_path: Path) -> Path | str:
    """A fresh, empty database for this test: a SQLite file, or a PostgreSQL database."""
    if request.param == "sqlite":
        return tmp_path / "db.sqlite3"
    url: str = request.getfixturevalue("postgres_url")
    return url


def insert_queued_solve(
    store: Store, *, parent_id: str | None = None, request: dict[str, Any] | None = None
) -> JobRow:
    """Insert a queued solve job and its processing policy, as a submitted request leaves them."""
    job = JobRow(
        id=new_id("job"),
        kind="solve",
        target_id=new_id("policy"),
        created_at=utc_now(),
        status="queued",
    )
    resource = ResourceRow(
        id=job.target_id,
        kind="policy",
        created_at=utc_now(),
        status="processing",
        parent_id=parent_id,
        job_id=job.id,
        request=request or {},
    )
    store.insert(resource, job)
    return job
