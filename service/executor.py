"""Job executors: where jobs run, behind one interface (``submit``, ``cancel``, ``status``).

The default runs jobs in a local :class:`~concurrent.futures.ProcessPoolExecutor` (a solve
never blocks the event loop, nor the server's GIL); ``workers`` bounds how many run at once and
the rest wait as ``queued``. A Dask cluster takes its place behind the same
:class:`JobExecutor` (``SIGMAQ_EXECUTOR=dask``, :mod:`service.dask_executor`): the job state
lives in the store, and a worker needs only the :class:`~service.job_context.WorkerContext`
(plain paths and numbers) and a job id.

Only the context and the job id cross the process boundary (multiprocessing pickles these
two plain values internally); every artifact is exchanged through the artifact store in
formats read without pickle.
"""

from __future__ import annotations

import logging
import multiprocessing
import threading
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Literal, Protocol

from service.errors import problem
from service.ingest_limits import mark_job_worker
from service.job_context import WorkerContext, cancelled
from service.leftovers import discard_failed
from service.store import JobRow, Store
from service.worker import run_job, warm_up

__all__ = ["JobExecutor", "PoolJobExecutor", "make_executor"]

logger = logging.getLogger("sigmaq.service")


class JobExecutor(Protocol):
    """What the API needs from a place that runs jobs."""

    def submit(self, job_id: str) -> None:
        """Schedule a queued job (its row must exist in the store)."""

    def cancel(self, job_id: str) -> JobRow | None:
        """Ask a job to stop; return its row (None if there is no such job)."""

    def status(self, job_id: str) -> JobRow | None:
        """The job's current row (None if there is no such job)."""

    def shutdown(self) -> None:
        """Stop accepting jobs and wait for the running ones."""


class PoolJobExecutor:
    """Runs jobs on a :class:`concurrent.futures.Executor` (process pool or thread pool).

    ``on_done`` is called with the row of every job the pool ran or dropped, once it ended.
    """

    def __init__(
        self,
        context: WorkerContext,
        kind: Literal["process", "thread"],
        workers: int,
        on_done: Callable[[JobRow], None] | None = None,
    ):
        self._context = context
        self._on_done = on_done
        self._kind = kind
        self._workers = workers
        self._store = Store(context.db_path)
        self._lock = threading.Lock()
        self._futures: dict[str, Future[None]] = {}
        self._pool = self._new_pool()

    def _new_pool(self) -> Executor:
        if self._kind == "thread":
            return ThreadPoolExecutor(max_workers=self._workers, thread_name_prefix="sigmaq-job")
        # spawn, not fork: the server process has threads (event loop, thread pool), and a
        # forked child could inherit a lock held by one of them.
        pool = ProcessPoolExecutor(
            max_workers=self._workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=mark_job_worker,
        )
        # Start every worker now (one is spawned per submit while none is idle): the first job
        # after a start, perhaps an upload to refuse within seconds, then waits for no imports.
        for _ in range(self._workers):
            pool.submit(warm_up)
        return pool

    def submit(self, job_id: str) -> None:
        """Schedule a queued job on the pool (a broken process pool is replaced first)."""
        with self._lock:
            try:
                future = self._pool.submit(run_job, self._context, job_id)
            except BrokenProcessPool:
                logger.warning("job pool was broken (a worker died); starting a new one")
                self._pool = self._new_pool()
                future = self._pool.submit(run_job, self._context, job_id)
            self._futures[job_id] = future
        future.add_done_callback(lambda f: self._done(job_id, f))

    def _done(self, job_id: str, future: Future[None]) -> None:
        with self._lock:
            self._futures.pop(job_id, None)
        self._record_end(job_id, future)
        row = self._store.get_job(job_id) if self._on_done is not None else None
        if row is not None and self._on_done is not None:
            self._on_done(row)

    def _record_end(self, job_id: str, future: Future[None]) -> None:
        if future.cancelled():
            self._store.complete_job(job_id, "cancelled", error=cancelled(job_id))
            return
        exc = future.exception()
        if exc is not None:
            # run_job records every error itself; reaching here means the worker died
            # (killed, out of memory) or could not start.
            logger.error("job %s: worker failed: %r", job_id, exc)
            error = problem(
                500,
                "worker-died",
                "Worker died",
                f"the worker running this job stopped unexpectedly ({type(exc).__name__}); "
                "resubmit the request, and check the server's memory if it happens again",
            )
            if self._store.complete_job(job_id, "failed", error=error):
                # What the worker published before it died belongs to a failed row now.
                self._discard(job_id)

    def _discard(self, job_id: str) -> None:
        job = self._store.get_job(job_id)
        if job is not None:
            keep = self._context.keep_failed_uploads
            discard_failed(self._context.artifacts, job, keep_upload=keep)

    def cancel(self, job_id: str) -> JobRow | None:
        """Flag the job; a job still waiting in the pool is dropped at once."""
        row = self._store.request_cancel(job_id)
        with self._lock:
            future = self._futures.get(job_id)
        if future is not None and future.cancel():
            self._store.complete_job(job_id, "cancelled", error=cancelled(job_id))
        return self._store.get_job(job_id) if row is not None else None

    def status(self, job_id: str) -> JobRow | None:
        """The job's row as the worker last wrote it."""
        return self._store.get_job(job_id)

    def shutdown(self) -> None:
        """Cancel every job not yet ended and wait for the workers to stop.

        Running jobs stop at their next progress report, so shutting down does not wait for
        a long solve; they end ``cancelled`` (a hard kill instead leaves them ``running``, and
        the next start-up fails them as interrupted).
        """
        with self._lock:
            pending = list(self._futures)
        for job_id in pending:
            self.cancel(job_id)
        self._pool.shutdown(wait=True, cancel_futures=True)


def make_executor(
    context: WorkerContext,
    kind: Literal["process", "thread", "dask"],
    workers: int,
    on_done: Callable[[JobRow], None] | None = None,
    scheduler: str | None = None,
) -> JobExecutor:
    """The configured executor (``process`` by default, ``thread`` for tests, ``dask``)."""
    if kind == "dask":
        # Imported only here: the default install has no Dask.
        from service.dask_executor import DaskJobExecutor

        if scheduler is None:
            msg = "the dask executor needs a scheduler address"
            raise ValueError(msg)
        return DaskJobExecutor(context, scheduler, on_done)
    return PoolJobExecutor(context, kind, workers, on_done)
