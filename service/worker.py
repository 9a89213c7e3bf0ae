"""The worker side of a job: run it, report progress to the store, record the outcome.

:func:`run_job` is what an executor calls, in a worker process or thread. It needs only a
:class:`WorkerContext` and the job id; everything else comes from the store and the data
directory, so it works the same in a local process pool or on a remote engine.
"""

from __future__ import annotations

import logging
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from service.artifacts import resource_dir
from service.errors import problem, problem_from_exception
from service.store import Store

__all__ = [
    "JobCancelled",
    "ProgressReporter",
    "WorkerContext",
    "cancelled",
    "run_job",
]

logger = logging.getLogger("sigmaq.service")


def cancelled(job_id: str) -> dict[str, Any]:
    """The error recorded for a cancelled job."""
    return problem(
        409,
        "job-cancelled",
        "Job cancelled",
        "the job was cancelled before it finished; resubmit the request to run it again",
        instance=f"/v1/jobs/{job_id}",
    )


class JobCancelled(Exception):
    """Raised from a progress callback to stop a job whose cancellation was requested."""


@dataclass(frozen=True)
class WorkerContext:
    """What a worker needs to run any job (plain values; they cross process boundaries).

    Attributes:
        db_path: The SQLite metadata database.
        data_dir: The artifact directory.
        chunk_rows: Rows per chunk when reading and fitting logs.
        max_cells: Largest grid (number of cells) a model may have.
        progress_interval: Seconds between progress writes (and cancellation checks).
    """

    db_path: Path
    data_dir: Path
    chunk_rows: int
    max_cells: int
    progress_interval: float = 0.2


class ProgressReporter:
    """A progress callback that writes to the job row, throttled, and checks cancellation.

    Called as ``reporter(fraction, iteration, residual)``; the last two are for solves.
    Writes happen at most every ``interval`` seconds, and when the flag is found set the call
    raises :class:`JobCancelled`, which unwinds the computation.
    """

    def __init__(self, store: Store, job_id: str, interval: float) -> None:
        self._store = store
        self._job_id = job_id
        self._interval = interval
        self._last = time.monotonic()

    def __call__(
        self, fraction: float, iteration: int | None = None, residual: float | None = None
    ) -> None:
        """Record progress ``fraction`` in [0, 1] (clipped); raise if cancelled."""
        now = time.monotonic()
        if now - self._last < self._interval:
            return
        self._last = now
        value = min(max(float(fraction), 0.0), 1.0)
        res = None if residual is None else float(residual)
        it = None if iteration is None else int(iteration)
        if self._store.report_progress(self._job_id, value, it, res):
            raise JobCancelled


def run_job(context: WorkerContext, job_id: str) -> None:
    """Run one queued job to its end, recording success, failure or cancellation.

    Every exception of the task is recorded in the job row as a problem object (a
    :class:`core.errors.CoreError` with its own status and message), never re-raised: the
    executor's future fails only if the worker itself dies.
    """
    # Imported here: service.tasks imports this module (WorkerContext, ProgressReporter).
    from service.tasks import TARGET_KIND, run_task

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
    except Exception as exc:
        body = problem_from_exception(exc, instance=f"/v1/jobs/{job_id}")
        if body["status"] >= 500:
            logger.exception("job %s (%s) failed", job_id, job.kind)
        store.complete_job(job_id, "failed", error=body)
    else:
        store.complete_job(job_id, "succeeded", summary=summary)
        kind = TARGET_KIND[job.kind]
        if store.get(kind, job.target_id) is None:
            # Deleted while the job ran: the artifacts just written belong to nothing.
            shutil.rmtree(resource_dir(context.data_dir, kind, job.target_id), ignore_errors=True)
