"""A ξ sweep's solves as Dask tasks: the :class:`core.sweep.SweepMap` of a cluster.

:class:`DaskSweep` runs the solves through a client (``sigmaq solve --scheduler``);
:func:`worker_sweep` gives a job that itself runs on a Dask worker the same map through
``worker_client`` (the job's thread leaves the worker's pool while it waits, so the solves can
use that slot). The shared arguments (the estimate) are scattered once, not sent per task.
Dask itself is imported only here and only when a cluster is in use.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

__all__ = ["WAIT_SECONDS", "DaskSweep", "worker_sweep"]

WAIT_SECONDS = 0.2
"""How often a waiting sweep calls ``wait()`` (the job's cancellation check)."""

_POLL_SECONDS = 0.01

_T = TypeVar("_T")


class DaskSweep:
    """Runs a sweep's calls as tasks of a :class:`distributed.Client`."""

    def __init__(self, client: Any) -> None:
        self._client = client

    def __call__(
        self,
        fn: Callable[..., _T],
        items: Sequence[Any],
        shared: Mapping[str, Any],
        done: Callable[[int, _T], None],
        wait: Callable[[], None],
    ) -> list[_T]:
        """Submit one task per item, report each as it ends; results in item order."""
        client = self._client
        # A list, not the dict: a scattered dict's keys would be the names themselves, the
        # same for every sweep on the cluster.
        data = client.scatter(list(shared.values()), hash=False)
        scattered = dict(zip(shared, data, strict=True))
        futures = [client.submit(fn, x, pure=False, **scattered) for x in items]
        position = {f.key: i for i, f in enumerate(futures)}
        results: dict[int, _T] = {}
        pending = set(futures)
        try:
            while pending:
                finished, pending = _split_done(pending)
                if not finished:
                    wait()
                for future in finished:
                    i = position[future.key]
                    results[i] = future.result()  # re-raises the task's own error
                    done(i, results[i])
        except BaseException:
            client.cancel(futures)
            raise
        finally:
            client.cancel(list(scattered.values()))
        return [results[i] for i in range(len(futures))]


def _split_done(pending: set[Any]) -> tuple[set[Any], set[Any]]:
    """Wait up to :data:`WAIT_SECONDS` for a task to end; ``(finished, still pending)``.

    Polls ``Future.done`` (a local check): ``distributed.wait`` would need the client to be
    the process's default one, which the API node's is not.
    """
    deadline = time.monotonic() + WAIT_SECONDS
    while True:
        finished = {f for f in pending if f.done()}
        if finished or time.monotonic() >= deadline:
            return finished, pending - finished
        time.sleep(_POLL_SECONDS)


class _WorkerSweep:
    """:class:`DaskSweep` through the ``worker_client`` of the task that calls it."""

    def __call__(
        self,
        fn: Callable[..., _T],
        items: Sequence[Any],
        shared: Mapping[str, Any],
        done: Callable[[int, _T], None],
        wait: Callable[[], None],
    ) -> list[_T]:
        """As :meth:`DaskSweep.__call__`, on the cluster this worker belongs to."""
        from distributed import worker_client

        with worker_client() as client:
            return DaskSweep(client)(fn, items, shared, done, wait)


def worker_sweep() -> _WorkerSweep | None:
    """The cluster's sweep map if this code runs in a Dask worker's task, else None."""
    if "distributed" not in sys.modules:
        # Not a Dask worker (a worker imports distributed before running anything); and a
        # local job must not pay for importing it.
        return None
    from distributed import get_worker

    try:
        get_worker()
    except ValueError:
        return None
    return _WorkerSweep()
