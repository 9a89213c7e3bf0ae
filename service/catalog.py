"""Creating, looking up and deleting resources, shared by the routers (404/409 live here)."""

from __future__ import annotations

from typing import Any

from service.artifact_store import ArtifactStore
from service.artifacts import resource_key
from service.errors import Conflict, NotFound, problem_from_exception
from service.executor import JobExecutor
from service.resources import KINDS
from service.store import TERMINAL, JobKind, JobRow, Kind, ResourceRow, Store, new_id, utc_now

__all__ = [
    "RETRY_AFTER",
    "create_ready",
    "create_with_job",
    "delete_resource",
    "require",
    "require_ready",
]

# Jobs report progress every 0.2 s; a client that waits a second sees a change.
RETRY_AFTER = {"Retry-After": "1"}


def create_ready(
    store: Store,
    kind: Kind,
    resource_id: str,
    *,
    parent_id: str | None,
    request: dict[str, Any],
    summary: dict[str, Any],
) -> ResourceRow:
    """Insert a resource whose artifacts are already in place, as ``ready``."""
    row = ResourceRow(
        id=resource_id,
        kind=kind,
        created_at=utc_now(),
        status="ready",
        parent_id=parent_id,
        job_id=None,
        request=request,
        summary=summary,
    )
    store.insert(row)
    return row


def create_with_job(
    store: Store,
    executor: JobExecutor,
    kind: Kind,
    resource_id: str,
    *,
    job_kind: JobKind,
    parent_id: str | None,
    request: dict[str, Any],
) -> ResourceRow:
    """Insert a ``processing`` resource with its queued job (one transaction) and submit it.

    If the executor refuses the job, the job and the resource are failed with the reason
    before the error propagates, so no row waits for a job that will never run.
    """
    job = queued_job(job_kind, resource_id)
    row = ResourceRow(
        id=resource_id,
        kind=kind,
        created_at=utc_now(),
        status="processing",
        parent_id=parent_id,
        job_id=job.id,
        request=request,
    )
    store.insert(row, job)
    submit(store, executor, job.id)
    return row


def queued_job(kind: JobKind, target_id: str) -> JobRow:
    """A new ``queued`` job of ``kind`` for ``target_id`` (not yet inserted)."""
    return JobRow(
        id=new_id("job"), kind=kind, target_id=target_id, created_at=utc_now(), status="queued"
    )


def submit(store: Store, executor: JobExecutor, job_id: str) -> None:
    """Hand an inserted job to the executor; if it refuses, fail the job before re-raising.

    Failing it first means no row waits for a job that will never run.
    """
    try:
        executor.submit(job_id)
    except Exception as exc:
        store.complete_job(job_id, "failed", error=problem_from_exception(exc))
        raise


def require(store: Store, kind: Kind, resource_id: str) -> ResourceRow:
    """The resource, or :class:`NotFound` naming the list endpoint to find valid ids."""
    row = store.get(kind, resource_id)
    if row is None:
        msg = f"no {kind} with id {resource_id!r}; GET /v1/{KINDS[kind].plural} lists them"
        raise NotFound(msg, resource_id=resource_id)
    return row


def require_ready(store: Store, kind: Kind, resource_id: str, *, purpose: str) -> ResourceRow:
    """The resource if its artifacts are ready, else :class:`NotFound` or :class:`Conflict`.

    Args:
        store: The metadata store.
        kind: What the id names.
        resource_id: The id.
        purpose: What the caller wants to do, for the message ("to fit a model on it").
    """
    row = require(store, kind, resource_id)
    if row.status == "processing":
        msg = (
            f"{kind} {resource_id!r} is still being processed (job {row.job_id!r}); poll "
            f"GET /v1/jobs/{row.job_id} and retry {purpose} when it has succeeded"
        )
        raise Conflict(msg, resource_id=resource_id, job_id=row.job_id, headers=RETRY_AFTER)
    if row.status == "failed":
        reason = (row.error or {}).get("detail", "unknown reason")
        msg = f"{kind} {resource_id!r} failed ({reason}); create a new one {purpose}"
        raise Conflict(msg, resource_id=resource_id, job_id=row.job_id)
    return row


def delete_resource(
    store: Store,
    executor: JobExecutor,
    artifacts: ArtifactStore,
    kind: Kind,
    resource_id: str,
    *,
    cascade: bool,
) -> list[str]:
    """Delete a resource (and, with ``cascade``, everything made from it); return the ids.

    Without ``cascade`` a resource that others were made from is not deleted: the
    :class:`Conflict` lists the dependents. Jobs still producing a deleted resource are
    cancelled, and so are the parses of parts still being appended to a deleted dataset. The rows
    go first (one transaction), then the artifact directories; a crash in
    between leaves directories without rows, which start-up removes.
    """
    row = require(store, kind, resource_id)
    dependents = store.dependents(resource_id)
    if dependents and not cascade:
        names = ", ".join(f"{d.kind} {d.id}" for d in dependents)
        msg = (
            f"{kind} {resource_id!r} is used by {names}; delete those first or repeat with "
            "?cascade=true to delete them too"
        )
        raise Conflict(msg, dependents=[d.id for d in dependents])
    doomed = [*reversed(dependents), row]
    part_jobs = [p.job_id for p in store.list_parts(row.id)] if kind == "dataset" else []
    for job_id in [*(item.job_id for item in doomed), *part_jobs]:
        if job_id is not None:
            job = store.get_job(job_id)
            if job is not None and job.status not in TERMINAL:
                executor.cancel(job_id)
    store.delete([item.id for item in doomed])
    for item in doomed:
        artifacts.delete(resource_key(item.kind, item.id))
    return [item.id for item in doomed]
