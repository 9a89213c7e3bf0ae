"""Memory and wall-clock limits on parsing an uploaded log in a worker process.

Every upload is parsed in a worker process: a large one as an ``ingest`` job in the job pool,
a small one in the request's own parse pool (:mod:`service.inline_parse`). There the parse
runs under a lowered soft ``RLIMIT_AS`` (the worker's current address space plus a budget), so
a log that needs more memory than the budget fails with ``MemoryError`` in that worker instead
of swapping the machine, and under a wall-clock bound checked after every chunk (a job can
also be cancelled at any chunk, through its progress reports). The soft limit is restored
afterwards (an unprivileged process may raise it again up to the hard limit), so fits and
solves in the same worker keep the whole machine. The server process itself is never limited
(a limit would apply to every request); with the ``thread`` executor (tests, tiny deployments)
parses run in it, bounded only by the record cap and the wall-clock limit.
"""

from __future__ import annotations

import os
import resource
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from core.errors import LogReadError

__all__ = ["ingest_limits", "mark_job_worker"]

_MIB = 1024 * 1024
# Set in the job pool's worker processes only: the server process (whatever runs it, e.g. a
# multi-worker uvicorn) is never limited.
_in_job_worker = False


def mark_job_worker() -> None:
    """Initializer of the job and parse pools' processes: the memory limit applies here."""
    global _in_job_worker
    _in_job_worker = True


def _address_space() -> int | None:
    """This process's virtual memory size in bytes (Linux), else ``None``."""
    try:
        with open("/proc/self/statm") as statm:
            pages = int(statm.read().split()[0])
    except (OSError, ValueError, IndexError):
        return None
    return pages * os.sysconf("SC_PAGE_SIZE")


@contextmanager
def ingest_limits(
    memory_bytes: int | None, seconds: float | None, *, file: str
) -> Iterator[Callable[[], None]]:
    """Limit the parse inside the block; yields a check to call after every chunk.

    Args:
        memory_bytes: Extra address space the parse may use, or ``None`` for no memory limit.
            Applied only in a job pool process (:func:`mark_job_worker`), never in the server.
        seconds: Wall-clock bound of the parse, or ``None`` for none.
        file: How the log is named in messages ("the uploaded log").

    Raises:
        LogReadError: The parse ran out of its memory budget or its time.
    """
    start = time.monotonic()

    def check() -> None:
        if seconds is not None and time.monotonic() - start > seconds:
            msg = (
                f"Cannot read {file}: parsing it took longer than the ingest limit of "
                f"{seconds:g} s (SIGMAQ_INGEST_SECONDS)"
            )
            raise LogReadError(msg, file=file, limit_seconds=seconds)

    previous = _lower_address_space(memory_bytes)
    try:
        yield check
    except MemoryError:
        if previous is None:
            raise
        mib = (memory_bytes or 0) // _MIB
        msg = (
            f"Cannot read {file}: parsing it needs more memory than the ingest limit of "
            f"{mib} MiB per worker (SIGMAQ_INGEST_MEMORY_BYTES)"
        )
        raise LogReadError(msg, file=file, limit_bytes=memory_bytes) from None
    finally:
        if previous is not None:
            resource.setrlimit(resource.RLIMIT_AS, previous)


def _lower_address_space(memory_bytes: int | None) -> tuple[int, int] | None:
    """Lower the soft RLIMIT_AS to now + ``memory_bytes``; the previous limits, if lowered."""
    if memory_bytes is None or not _in_job_worker:
        return None
    current = _address_space()
    if current is None:
        return None
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    target = current + memory_bytes
    if hard != resource.RLIM_INFINITY:
        target = min(target, hard)
    if soft != resource.RLIM_INFINITY and soft <= target:
        return None
    resource.setrlimit(resource.RLIMIT_AS, (target, hard))
    return soft, hard
