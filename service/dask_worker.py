"""The worker side of a job on a Dask cluster: :func:`run_dask_job` (around :func:`run_job`).

What crosses the wire is what crosses the local pool's process boundary: the
:class:`~service.job_context.WorkerContext` and the job id (the worker reads everything else
from the store and the data directory, which it must share with the API node).

A worker that dies mid-job (killed, out of memory) makes the scheduler hand the task to
another worker. That second run finds the job ``running``, not ``queued``, and fails it with
the reason instead of running it again (docs/decisions.md, "Jobs on a Dask cluster").
"""

from __future__ import annotations

import logging
from typing import Any

from service.errors import problem
from service.ingest_limits import mark_job_worker
from service.job_context import WorkerContext
from service.leftovers import discard_failed
from service.store import Store
from service.worker import run_job

__all__ = ["WORKER_CONFIG", "limit_ingest_here", "run_dask_job", "worker_died"]

logger = logging.getLogger("sigmaq.service")

WORKER_CONFIG: dict[str, Any] = {
    # Dask sets MALLOC_TRIM_THRESHOLD_=65536 in its workers, and an explicit trim threshold
    # also freezes glibc's mmap threshold, so every large numpy temporary is mapped and
    # unmapped again: a partition count took 1.5x the CPU in a worker (bench/README.md,
    # "Partitioned counting"). None keeps the variable out of the workers' environment.
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    # The statistical profiler samples each task thread's stack every 10 ms.
    "distributed.worker.profile.enabled": False,
}
"""Dask configuration for the workers of a SigmaQ cluster (``dask.config.set(WORKER_CONFIG)``
before starting a LocalCluster; the README gives the same as a configuration file for
``dask worker``)."""


def worker_died(job_id: str, cause: str) -> dict[str, Any]:
    """The error recorded for a job whose Dask worker stopped while it ran."""
    return problem(
        500,
        "worker-died",
        "Worker died",
        f"the Dask worker running this job stopped unexpectedly ({cause}); resubmit the "
        "request, and check the workers' memory if it happens again",
        instance=f"/v1/jobs/{job_id}",
    )


def run_dask_job(context: WorkerContext, job_id: str) -> None:
    """Run one job on this Dask worker, or fail it if an earlier worker died running it."""
    limit_ingest_here()
    store = Store(context.db_path)
    job = store.get_job(job_id)
    if job is not None and job.status == "running":
        logger.error("job %s: its previous Dask worker died; failing it", job_id)
        error = worker_died(job_id, "the scheduler re-ran the job on another worker")
        if store.complete_job(job_id, "failed", error=error):
            discard_failed(context.artifacts, job, keep_upload=context.keep_failed_uploads)
        return
    run_job(context, job_id)


def limit_ingest_here() -> None:
    """Let the ingest memory limit apply in this worker process, if it runs one task at a time.

    The limit is on the process's address space (RLIMIT_AS): in a worker with several threads
    it would also bound the other tasks running beside the parse, so there only the parse's
    wall-clock limit applies (run workers with ``--nthreads 1`` for both).
    """
    from distributed import get_worker

    if get_worker().state.nthreads == 1:
        mark_job_worker()
    else:
        logger.warning(
            "Dask worker has %d threads: the ingest memory limit is off in it (use --nthreads 1)",
            get_worker().state.nthreads,
        )
