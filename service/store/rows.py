"""The store's rows as the service sees them (frozen dataclasses), ids, and timestamps."""

from __future__ import annotations

import json
import secrets
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any, Literal

from service.resources import JOB_PREFIX, KINDS, JobKind, JobStatus, Kind, ResourceStatus

__all__ = [
    "ACTIVE",
    "TERMINAL",
    "JobRow",
    "ResourceRow",
    "dumps",
    "job_from",
    "new_id",
    "resource_from",
    "utc_now",
]

TERMINAL: frozenset[str] = frozenset({"succeeded", "failed", "cancelled"})
ACTIVE: tuple[str, str] = ("queued", "running")
"""The statuses of a job that has not ended."""


def new_id(kind: Kind | Literal["job"]) -> str:
    """A fresh random id with the kind's prefix, e.g. ``ds_3f9a0c2e1b7d4a65``."""
    prefix = JOB_PREFIX if kind == "job" else KINDS[kind].prefix
    return f"{prefix}_{secrets.token_hex(8)}"


def utc_now(after_seconds: float = 0.0) -> str:
    """The current time (plus ``after_seconds``) as ISO 8601 UTC with microseconds.

    Every timestamp has the same width and offset, so they sort and compare as text, on
    SQLite and PostgreSQL alike.
    """
    moment = datetime.now(UTC) + timedelta(seconds=after_seconds)
    return moment.isoformat(timespec="microseconds")


@dataclass(frozen=True)
class ResourceRow:
    """One dataset, model or policy.

    Attributes:
        id: Random id with prefix ``ds_``, ``md_`` or ``po_``.
        kind: ``dataset``, ``model`` or ``policy``.
        created_at: ISO 8601 UTC.
        status: ``processing`` while its job runs, then ``ready`` or ``failed``.
        parent_id: The dataset of a model, the model of a policy; None for datasets.
        job_id: The job that produced (or produces) the artifacts, if any.
        request: The validated request (JSON object).
        summary: What the artifacts hold (JSON object), once ready.
        error: A problem object (RFC 9457 members) when failed.
    """

    id: str
    kind: Kind
    created_at: str
    status: ResourceStatus
    parent_id: str | None
    job_id: str | None
    request: dict[str, Any]
    summary: dict[str, Any] | None = None
    error: dict[str, Any] | None = None


@dataclass(frozen=True)
class JobRow:
    """One job: the work that turns a resource from ``processing`` into ``ready``.

    Attributes:
        id: Random id with prefix ``jb_``.
        kind: ``ingest``, ``fit`` or ``solve``.
        target_id: The resource the job produces.
        created_at: ISO 8601 UTC.
        status: ``queued``, ``running``, ``succeeded``, ``failed`` or ``cancelled``.
        progress: Fraction done, in [0, 1].
        iteration: Solver iteration (solves only).
        residual: Solver residual of the last iteration (solves only).
        error: A problem object (RFC 9457 members) when failed or cancelled.
        cancel_requested: Whether cancellation was asked for.
        started_at: When a worker picked it up.
        finished_at: When it reached a terminal status.
        stage: What the job is doing now (free text from the task), if it said.
        owner_node: The id of the API node that runs the job (None: no node holds it).
        heartbeat_at: When the owner last renewed its lease (ISO 8601 UTC).
        lease_expires_at: When the lease runs out unless renewed (ISO 8601 UTC).
    """

    id: str
    kind: JobKind
    target_id: str
    created_at: str
    status: JobStatus
    progress: float = 0.0
    iteration: int | None = None
    residual: float | None = None
    error: dict[str, Any] | None = None
    cancel_requested: bool = False
    started_at: str | None = None
    finished_at: str | None = None
    stage: str | None = None
    owner_node: str | None = None
    heartbeat_at: str | None = None
    lease_expires_at: str | None = None


def dumps(value: dict[str, Any] | None) -> str | None:
    """A JSON column's text (keys sorted, no NaN), None for SQL NULL."""
    return None if value is None else json.dumps(value, sort_keys=True, allow_nan=False)


def _loads(text: str | None) -> Any:
    return None if text is None else json.loads(text)


def resource_from(row: Mapping[Any, Any]) -> ResourceRow:
    """A :class:`ResourceRow` from a ``resources`` row (column name → value)."""
    return ResourceRow(
        id=row["id"],
        kind=row["kind"],
        created_at=row["created_at"],
        status=row["status"],
        parent_id=row["parent_id"],
        job_id=row["job_id"],
        request=json.loads(row["request"]),
        summary=_loads(row["summary"]),
        error=_loads(row["error"]),
    )


def job_from(row: Mapping[Any, Any]) -> JobRow:
    """A :class:`JobRow` from a ``jobs`` row (column name → value)."""
    return JobRow(
        id=row["id"],
        kind=row["kind"],
        target_id=row["target_id"],
        created_at=row["created_at"],
        status=row["status"],
        progress=float(row["progress"]),
        iteration=row["iteration"],
        residual=row["residual"],
        error=_loads(row["error"]),
        cancel_requested=bool(row["cancel_requested"]),
        started_at=row["started_at"],
        finished_at=row["finished_at"],
        stage=row["stage"],
        owner_node=row["owner_node"],
        heartbeat_at=row["heartbeat_at"],
        lease_expires_at=row["lease_expires_at"],
    )
