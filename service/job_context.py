"""What a job's code gets from the worker: its context, its progress callback, cancellation.

Kept apart from :mod:`service.worker` so that the tasks (which receive these) and the worker
(which runs the tasks) import each other in one direction only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from service.artifact_store import ArtifactStore
from service.errors import problem
from service.store import Store

__all__ = ["JobCancelled", "Progress", "ProgressReporter", "WorkerContext", "cancelled"]


def cancelled(job_id: str) -> dict[str, Any]:
    """The error recorded for a cancelled job."""
    return problem(
        409,
        "job-cancelled",
        "Job cancelled",
        "the job was cancelled before it finished; resubmit the request to run it again",
        instance=f"/v1/jobs/{job_id}",
    )


class Progress(Protocol):
    """What a task reports its progress to (:class:`ProgressReporter` in a worker)."""

    def __call__(
        self, fraction: float, iteration: int | None = None, residual: float | None = None
    ) -> None:
        """Record progress ``fraction`` in [0, 1]; ``iteration`` and ``residual`` of a solve."""

    def stage(self, name: str) -> None:
        """Record that stage ``name`` (:mod:`core.stages`) begins."""


class JobCancelled(Exception):
    """Raised from a progress callback to stop a job whose cancellation was requested."""


@dataclass(frozen=True)
class WorkerContext:
    """What a worker needs to run any job (plain values; they cross process boundaries).

    Attributes:
        db_path: The metadata database: the SQLite file, or a database URL.
        data_dir: The data directory (the artifacts' when ``artifacts_url`` is unset).
        chunk_rows: Rows per chunk when reading and fitting logs.
        max_cells: Largest grid (number of cells) a model may have.
        progress_interval: Seconds between progress writes (and cancellation checks).
        ingest_memory_bytes: Address space an ingest job may add to its worker process.
        ingest_seconds: Wall-clock limit of parsing one upload.
        keep_failed_uploads: Keep the upload of a dataset whose parse failed.
        artifacts_url: ``SIGMAQ_ARTIFACTS_URL`` (``None``: the data directory).
    """

    db_path: Path | str
    data_dir: Path
    chunk_rows: int
    max_cells: int
    progress_interval: float = 0.2
    ingest_memory_bytes: int | None = None
    ingest_seconds: float | None = None
    keep_failed_uploads: bool = False
    artifacts_url: str | None = None

    @property
    def artifacts(self) -> ArtifactStore:
        """The artifact store the jobs read and write."""
        return ArtifactStore(self.artifacts_url, self.data_dir)


class ProgressReporter:
    """A progress callback that writes to the job row, throttled, and checks cancellation.

    Called as ``reporter(fraction, iteration, residual)``; the last two are for solves.
    ``reporter.stage(name)`` records the stage that begins (written unthrottled).
    Writes happen at most every ``interval`` seconds, and when the flag is found set the call
    raises :class:`JobCancelled`, which unwinds the computation.
    """

    def __init__(self, store: Store, job_id: str, interval: float) -> None:
        self._store = store
        self._job_id = job_id
        self._interval = interval
        self._last = time.monotonic()
        # The last figures written, which a stage change keeps.
        self._fraction = 0.0
        self._iteration: int | None = None
        self._residual: float | None = None

    @property
    def job_id(self) -> str:
        """The job reported on."""
        return self._job_id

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
        self._fraction, self._iteration, self._residual = value, it, res
        if self._store.report_progress(self._job_id, value, it, res):
            raise JobCancelled

    def stage(self, name: str) -> None:
        """Record that stage ``name`` begins, at once (stages are few); raise if cancelled."""
        figures = (self._fraction, self._iteration, self._residual)
        if self._store.report_progress(self._job_id, *figures, stage=name):
            raise JobCancelled
