"""The mapper a partitioned fit counts its partitions with (:data:`core.partitions.Mapper`).

In a job on a Dask worker (``SIGMAQ_EXECUTOR=dask``) each partition is counted by a task of
its own, submitted through the job's ``worker_client`` as the ξ sweep's solves are
(:mod:`service.dask_sweep`): the job leaves its worker slot while it waits, the partitions
are counted on the workers in parallel, and the results come back in partition order. Any
other process counts them one after the other with the builtin ``map``. Either way progress
moves per counted partition and cancellation is checked while the job waits.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence

from core.partitions import Mapper, PartitionCounts
from core.stages import COUNT
from service.dask_sweep import worker_sweep
from service.job_context import Progress

__all__ = ["partition_map"]


def partition_map(progress: Progress | None) -> Mapper:
    """The mapper of this process (Dask's on a worker, else ``map``), reporting ``progress``.

    Progress is the counted fraction of the partitions, from 0.5 to 1 (the grid pass is the
    first half, as in a single-file fit).
    """
    sweep = worker_sweep()

    def report(done: int, total: int) -> None:
        if progress is not None:
            progress(0.5 + 0.5 * done / max(total, 1))

    def local(
        fn: Callable[[str], PartitionCounts], paths: Sequence[str]
    ) -> Iterator[PartitionCounts]:
        if progress is not None:
            progress.stage(COUNT)
        for k, path in enumerate(paths, start=1):
            yield fn(path)
            report(k, len(paths))

    if sweep is None:
        return local

    def cluster(
        fn: Callable[[str], PartitionCounts], paths: Sequence[str]
    ) -> list[PartitionCounts]:
        if progress is not None:
            progress.stage(COUNT)
        finished = [0]

        def done(_: int, __: PartitionCounts) -> None:
            finished[0] += 1
            report(finished[0], len(paths))

        # No shared arguments: the grid and spec ride in fn (a partial), a few kB per task.
        return sweep(fn, paths, {}, done, lambda: report(finished[0], len(paths)))

    return cluster
