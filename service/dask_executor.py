"""Jobs on a Dask cluster: :class:`DaskJobExecutor`, the executor of ``SIGMAQ_EXECUTOR=dask``.

Each job is one Dask task, :func:`service.dask_worker.run_dask_job` with the
:class:`~service.job_context.WorkerContext` and the job id; the job's state lives in the
store, as with the local pool, so progress, cancellation (the worker polls the store's cancel
flag) and failures are recorded the same way. The workers must see the API node's data
directory (the same path: one machine, or shared storage mounted alike).

A job whose task ends in a Dask error was not finished by :func:`~service.worker.run_job`
(which records every error of the work itself): its worker died more often than the
scheduler allows (``distributed.scheduler.allowed-failures``), or the task was lost. It is
failed with that reason, never left running.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from service.dask_worker import run_dask_job, worker_died
from service.job_context import WorkerContext, cancelled
from service.store import JobRow, Store

__all__ = ["DaskJobExecutor"]

logger = logging.getLogger("sigmaq.service")

_SHUTDOWN_SECONDS = 30.0
"""How long shutdown waits for the cancelled jobs' tasks to end before closing the client."""


class DaskJobExecutor:
    """Runs jobs as tasks on the Dask cluster of scheduler ``address``.

    ``on_done`` is called with the row of every job whose task ended, once the job ended.
    """

    def __init__(
        self,
        context: WorkerContext,
        address: str,
        on_done: Callable[[JobRow], None] | None = None,
    ) -> None:
        from distributed import Client

        self._context = context
        self._on_done = on_done
        self._store = Store(context.db_path)
        self._lock = threading.Lock()
        self._futures: dict[str, Any] = {}
        self._client = Client(address, set_as_default=False)

    def submit(self, job_id: str) -> None:
        """Submit the job's task (its key names the job, for the dashboard)."""
        future = self._client.submit(
            run_dask_job, self._context, job_id, key=f"sigmaq-job-{job_id}", pure=False
        )
        with self._lock:
            self._futures[job_id] = future
        future.add_done_callback(lambda f: self._done(job_id, f))

    def _done(self, job_id: str, future: Any) -> None:
        with self._lock:
            self._futures.pop(job_id, None)
        if future.status == "cancelled":
            self._store.complete_job(job_id, "cancelled", error=cancelled(job_id))
        elif future.status == "error":
            exc = future.exception()
            logger.error("job %s: its Dask task failed: %r", job_id, exc)
            self._store.complete_job(job_id, "failed", error=worker_died(job_id, repr(exc)))
        row = self._store.get_job(job_id) if self._on_done is not None else None
        if row is not None and self._on_done is not None:
            self._on_done(row)

    def cancel(self, job_id: str) -> JobRow | None:
        """Flag the job; a job that no worker has started yet is dropped at once."""
        row = self._store.request_cancel(job_id)
        if row is None:
            return None
        with self._lock:
            future = self._futures.get(job_id)
        if future is not None and row.status == "queued":
            # A worker that starts it meanwhile finds the flag and records the same outcome.
            future.cancel()
            self._store.complete_job(job_id, "cancelled", error=cancelled(job_id))
        return self._store.get_job(job_id)

    def status(self, job_id: str) -> JobRow | None:
        """The job's row as the worker last wrote it."""
        return self._store.get_job(job_id)

    def shutdown(self) -> None:
        """Cancel every job not yet ended, wait for their tasks a while, close the client.

        Running jobs stop at their next progress report and end ``cancelled``; a task still
        running after the wait goes on without this node, and the job's row stays as its
        worker leaves it.
        """
        with self._lock:
            pending = dict(self._futures)
        for job_id in pending:
            self.cancel(job_id)
        deadline = time.monotonic() + _SHUTDOWN_SECONDS
        # Polls Future.done: distributed.wait needs a default client, and this one is not.
        while any(not f.done() for f in pending.values()) and time.monotonic() < deadline:
            time.sleep(0.05)
        running = sorted(j for j, f in pending.items() if not f.done())
        if running:
            logger.warning("Dask jobs still running at shutdown: %s", running)
        self._client.close()
