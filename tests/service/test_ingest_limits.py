"""The ingest job's limits: memory (RLIMIT_AS in a worker process), wall clock, restoring."""

from __future__ import annotations

import multiprocessing
import resource
import time
from concurrent.futures import ProcessPoolExecutor

import pytest

from core.errors import LogReadError
from service.ingest_limits import ingest_limits, mark_job_worker

_MIB = 1024 * 1024


def _allocate(budget: int, size: int) -> tuple[str, bool]:
    """In a worker: allocate ``size`` bytes under a ``budget``; the outcome, limit restored?"""
    before = resource.getrlimit(resource.RLIMIT_AS)
    try:
        with ingest_limits(budget, None, file="the uploaded log"):
            block = bytearray(size)
            block[-1] = 1
            outcome = "allocated"
    except LogReadError as err:
        outcome = err.message
    return outcome, resource.getrlimit(resource.RLIMIT_AS) == before


@pytest.fixture(scope="module")
def worker():
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=context, initializer=mark_job_worker) as pool:
        yield pool


def test_a_parse_over_its_memory_budget_is_refused_in_the_worker(worker):
    outcome, restored = worker.submit(_allocate, 64 * _MIB, 512 * _MIB).result(timeout=60)
    assert outcome == (
        "Cannot read the uploaded log: parsing it needs more memory than the ingest limit of "
        "64 MiB per worker (SIGMAQ_INGEST_MEMORY_BYTES)"
    )
    assert restored


def test_within_the_budget_it_allocates_and_the_limit_is_restored(worker):
    assert worker.submit(_allocate, 256 * _MIB, 64 * _MIB).result(timeout=60) == (
        "allocated",
        True,
    )
    # after the limit is lifted, the same worker allocates more than the old budget
    assert worker.submit(_allocate, 2048 * _MIB, 600 * _MIB).result(timeout=60)[0] == "allocated"


def test_the_server_process_is_never_limited():
    before = resource.getrlimit(resource.RLIMIT_AS)
    with ingest_limits(1 * _MIB, None, file="the uploaded log"):
        assert resource.getrlimit(resource.RLIMIT_AS) == before
        bytearray(16 * _MIB)


def test_a_parse_past_its_wall_clock_limit_is_refused():
    with ingest_limits(None, 0.01, file="the uploaded log") as check:
        check()
        time.sleep(0.05)
        with pytest.raises(LogReadError) as info:
            check()
    assert info.value.message == (
        "Cannot read the uploaded log: parsing it took longer than the ingest limit of 0.01 s "
        "(SIGMAQ_INGEST_SECONDS)"
    )
