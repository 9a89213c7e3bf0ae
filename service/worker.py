"""The worker side of a job: run it, report progress to the store, record the outcome.

:func:`run_job` is what an executor calls, in a worker process or thread. It needs only a
:class:`WorkerContext` and the job id; everything else comes from the store and the artifact
store, so it works the same in a local process pool or on a remote engine.
"""

from __future__ import annotations

import logging

from service.artifacts import resource_key
from service.errors import problem_from_exception
from service.job_context import JobCancelled, ProgressReporter, WorkerContext, cancelled
from service.leftovers import discard_failed
from service.resources import TARGET_KIND
from service.store import JobRow, Store
from service.tasks import run_task

__all__ = ["run_job", "warm_up"]

logger = logging.getLogger("sigmaq.service")


def warm_up() -> None:
    """Submitted once per new pool process so that it starts now, not with the first job.

    A spawned process takes seconds to import numpy, scipy, pandas and pyarrow; unpickling a
    reference to this function imports this module and, through it, all of a job's code.
    """


def run_job(context: WorkerContext, job_id: str) -> None:
    """Run one queued job to its end, recording success, failure or cancellation.

    Every exception of the task is recorded in the job row as a problem object (a
    :class:`core.errors.CoreError` with its own status and message), never re-raised: the
    executor's future fails only if the worker itself dies.
    """
    store = Store(context.db_path)
    job = store.get_job(job_id)
    if job is None:
        return
    if not store.start_job(job_id):
        # Cancelled while it waited for a worker.
        store.complete_job(job_id, "cancelled", error=cancelled(job_id))
        return
    reporter = ProgressReporter(store, job_id, context.progress_interval)
    try:
        summary = run_task(context, job.kind, job.target_id, reporter)
    except JobCancelled:
        store.complete_job(job_id, "cancelled", error=cancelled(job_id))
        _discard(context, job)
    except Exception as exc:
        body = problem_from_exception(exc, instance=f"/v1/jobs/{job_id}")
        if body["status"] >= 500:
            logger.exception("job %s (%s) failed", job_id, job.kind)
        store.complete_job(job_id, "failed", error=body)
        _discard(context, job)
    else:
        store.complete_job(job_id, "succeeded", summary=summary)
        kind = TARGET_KIND[job.kind]
        if store.get(kind, job.target_id) is None:
            # Deleted while the job ran: the artifacts just written belong to nothing.
            context.artifacts.delete(resource_key(kind, job.target_id))


def _discard(context: WorkerContext, job: JobRow) -> None:
    # After the row says "failed": a reader never finds a ready row without its artifacts.
    discard_failed(context.artifacts, job, keep_upload=context.keep_failed_uploads)
