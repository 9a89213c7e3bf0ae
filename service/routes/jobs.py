"""``/v1/jobs``: status, progress and cancellation of background work."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Response, status

from service.catalog import RETRY_AFTER
from service.convert import job_public
from service.deps import ExecutorDep, PageDep, StoreDep
from service.errors import Conflict, NotFound
from service.filters import JobStatusDep
from service.locations import ACCEPTED_HEADERS, RETRY_AFTER_HEADER, job_location
from service.schemas import JobPublic, JobsPublic, problem_response
from service.store import TERMINAL

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])

_NOT_FOUND: dict[int | str, dict[str, Any]] = {404: problem_response("No job with this id.")}


@router.get("", response_model=JobsPublic)
def list_jobs(store: StoreDep, page: PageDep, status: JobStatusDep = None) -> JobsPublic:
    """List jobs, oldest first."""
    rows, count = store.list_jobs(offset=page.offset, limit=page.limit, status=status)
    return JobsPublic(data=[job_public(r) for r in rows], count=count)


@router.get(
    "/{job_id}",
    response_model=JobPublic,
    responses={**_NOT_FOUND, 200: {"headers": {"Retry-After": RETRY_AFTER_HEADER}}},
)
def get_job(job_id: str, response: Response, executor: ExecutorDep) -> JobPublic:
    """Get a job's status, progress, solver iteration and residual, or its error.

    While the job has not ended, the answer carries `Retry-After` (seconds until the next poll).
    """
    row = executor.status(job_id)
    if row is None:
        raise NotFound(f"no job with id {job_id!r}")
    if row.status not in TERMINAL:
        response.headers.update(RETRY_AFTER)
    return job_public(row)


@router.delete(
    "/{job_id}",
    response_model=JobPublic,
    status_code=status.HTTP_202_ACCEPTED,
    responses={
        **_NOT_FOUND,
        202: {"headers": ACCEPTED_HEADERS},
        409: problem_response("The job has already ended."),
    },
)
def cancel_job(job_id: str, response: Response, executor: ExecutorDep) -> JobPublic:
    """Cancel a job; a running job stops at its next progress report."""
    row = executor.status(job_id)
    if row is None:
        raise NotFound(f"no job with id {job_id!r}")
    if row.status in TERMINAL:
        msg = f"job {job_id!r} has already ended ({row.status}); there is nothing to cancel"
        raise Conflict(msg, job_status=row.status)
    cancelled = executor.cancel(job_id) or row
    job_location(response, job_id, cancelled.status)
    return job_public(cancelled)
