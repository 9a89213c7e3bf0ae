"""The parts appended to a dataset: their rows, and the helpers the store's transactions call.

A dataset's first upload is its part 0 (the dataset row itself); every appended part has a row
in ``dataset_parts`` with the next number and the ``append`` job that parses it. A part's row
moves from ``processing`` to ``ready`` or ``failed`` in the transaction that ends its job
(:meth:`service.store.Store.complete_job`, and the lease and restart failures), so a part and
its job never disagree. Parts are never renumbered or removed, except with their dataset.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sqlalchemy import Connection, func, select, update

from service.resources import ResourceStatus
from service.store.rows import dumps
from service.store.schema import dataset_parts

__all__ = ["PartRow", "end_part", "next_number", "part_from"]


@dataclass(frozen=True)
class PartRow:
    """One part appended to a dataset.

    Attributes:
        dataset_id: The dataset it belongs to.
        number: Its number in the dataset, from 1 (part 0 is the dataset's first upload).
        job_id: The ``append`` job that parses it.
        created_at: ISO 8601 UTC.
        status: ``processing`` while its job runs, then ``ready`` or ``failed``.
        size_bytes: Size of the uploaded file, bytes.
        summary: The part's dataset summary (JSON object), once ready.
        error: A problem object when failed.
    """

    dataset_id: str
    number: int
    job_id: str
    created_at: str
    status: ResourceStatus
    size_bytes: int
    summary: dict[str, Any] | None = None
    error: dict[str, Any] | None = None


def part_from(row: Mapping[Any, Any]) -> PartRow:
    """A :class:`PartRow` from a ``dataset_parts`` row (column name → value)."""
    return PartRow(
        dataset_id=row["dataset_id"],
        number=int(row["number"]),
        job_id=row["job_id"],
        created_at=row["created_at"],
        status=row["status"],
        size_bytes=int(row["size_bytes"]),
        summary=None if row["summary"] is None else json.loads(row["summary"]),
        error=None if row["error"] is None else json.loads(row["error"]),
    )


def next_number(conn: Connection, dataset_id: str) -> int:
    """The number the next part of ``dataset_id`` gets (1 for the first appended part)."""
    found = conn.execute(
        select(func.max(dataset_parts.c.number)).where(dataset_parts.c.dataset_id == dataset_id)
    ).scalar()
    return 1 if found is None else int(found) + 1


def end_part(
    conn: Connection,
    job_id: str,
    succeeded: bool,
    summary: dict[str, Any] | None,
    error: dict[str, Any] | None,
) -> None:
    """Record the outcome of the part that job ``job_id`` parses (no-op for other jobs)."""
    conn.execute(
        update(dataset_parts)
        .where(dataset_parts.c.job_id == job_id, dataset_parts.c.status == "processing")
        .values(
            status="ready" if succeeded else "failed",
            summary=dumps(summary),
            error=dumps(error),
        )
    )
