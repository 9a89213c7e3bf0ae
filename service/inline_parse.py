"""Parsing small uploads for the request that sent them, outside the server process.

An upload up to ``inline_bytes`` is parsed before the request answers (201 with a ready
dataset). The parse is untrusted work: with the process executor it runs in a small pool of
its own (not the job pool, so an upload never waits behind a long solve), whose processes
carry the same memory limit (``RLIMIT_AS``) and wall-clock limit as ingest jobs. A hostile file
that exhausts its budget fails that worker's parse with a 422; one that kills the worker
(a crash in a native library) costs that request a 500 and a new pool, never the server.

With the thread executor (tests, tiny deployments) the parse runs in the request's thread pool,
at most ``workers`` at a time, as every job does there.

The pool's processes are started when the app is created, and the server answers its first
request only once they run (:meth:`InlineParser.wait_started`, in the app's lifespan): a
spawned worker takes seconds to import numpy, pandas and pyarrow (half a minute on a loaded
machine), and the first upload after a start would otherwise pay that.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import threading
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Literal

from service.documents import DatasetRequest
from service.errors import ServiceError
from service.ingest_limits import mark_job_worker
from service.job_context import WorkerContext
from service.tasks import ingest_dataset
from service.worker import warm_up

__all__ = ["InlineParser", "ParseWorkerDied"]

logger = logging.getLogger("sigmaq.service")


class ParseWorkerDied(ServiceError):
    """The process parsing an upload stopped (killed, or a crash in a native library)."""

    status = 500
    slug = "worker-died"
    title = "Worker died"


def _parse(context: WorkerContext, dataset_id: str, document_json: str) -> dict[str, Any]:
    # The request crosses as JSON, not as a pickled model: what the worker reads is what the
    # store keeps.
    document = DatasetRequest.model_validate_json(document_json)
    return ingest_dataset(context, dataset_id, document, None)


class InlineParser:
    """Where the request's own parse of a small upload runs (see the module docstring).

    Args:
        context: The workers' context (data directory, chunk size, ingest limits).
        kind: ``process`` (a pool of its own, limited) or ``thread`` (the server's threads).
        workers: Parses that run at once; the others wait for a slot.
    """

    def __init__(
        self, context: WorkerContext, kind: Literal["process", "thread"], workers: int
    ) -> None:
        self._context = context
        self._kind = kind
        self._workers = workers
        self._lock = threading.Lock()
        self._warming: list[Future[None]] = []
        self._pool = self._new_pool()

    def _new_pool(self) -> Executor:
        if self._kind == "thread":
            return ThreadPoolExecutor(max_workers=self._workers, thread_name_prefix="sigmaq-parse")
        pool = ProcessPoolExecutor(
            max_workers=self._workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=mark_job_worker,
        )
        # A process is spawned per submit while none is idle, so this starts all of them.
        self._warming = [pool.submit(warm_up) for _ in range(self._workers)]
        return pool

    def wait_started(self, timeout: float) -> None:
        """Block until the pool's processes run (or ``timeout`` seconds have passed)."""
        wait(self._warming, timeout=timeout)

    async def parse(self, dataset_id: str, document: DatasetRequest) -> dict[str, Any]:
        """Parse the dataset's uploaded ``source`` into its table; its summary.

        Raises:
            LogReadError: The log is unreadable, or over the memory or time limit (a 422).
            ParseWorkerDied: The parsing process stopped (a 500; the pool is replaced).
        """
        with self._lock:
            pool = self._pool
        try:
            future = pool.submit(_parse, self._context, dataset_id, document.model_dump_json())
            return await asyncio.wrap_future(future)
        except BrokenProcessPool:
            logger.error("dataset %s: the process parsing the upload died", dataset_id)
            with self._lock:
                if self._pool is pool:
                    self._pool = self._new_pool()
            pool.shutdown(wait=False)
            msg = (
                "the process parsing this upload stopped unexpectedly; nothing was stored. "
                "Send it again, and check the server's memory if it happens again"
            )
            raise ParseWorkerDied(msg) from None

    def shutdown(self) -> None:
        """Stop the pool's processes (a parse under way finishes first)."""
        with self._lock:
            self._pool.shutdown(wait=True, cancel_futures=True)
