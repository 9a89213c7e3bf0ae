"""Cost of the store's hot reads: one-row ``get`` and ``job_counts``, in µs per call.

Runs against the store importable as ``service.store`` (this checkout, or another one put
first on ``PYTHONPATH`` to compare commits), on a fresh SQLite file, and with ``--postgres``
also on a throwaway PostgreSQL (``pgserver``, as the tests use). Prints the 1-minute load
average beside the figures: the machine is shared. Run from the repository root:

    .venv/bin/python bench/store_reads.py [--calls 5000] [--postgres]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, os.getcwd())

from service.store import ResourceRow, Store, new_id, utc_now


def _per_call_us(call: Callable[[], object], calls: int) -> float:
    for _ in range(min(200, calls)):
        call()
    start = time.perf_counter()
    for _ in range(calls):
        call()
    return (time.perf_counter() - start) / calls * 1e6


def measure(store: Store, label: str, calls: int) -> None:
    """Print the per-call cost of the hot reads on ``store``."""
    store.initialize()
    resource_id = new_id("dataset")
    row = ResourceRow(
        id=resource_id,
        kind="dataset",
        created_at=utc_now(),
        status="ready",
        parent_id=None,
        job_id=None,
        request={"k": "v"},
    )
    store.insert(row)
    get = _per_call_us(lambda: store.get("dataset", resource_id), calls)
    counts = _per_call_us(store.job_counts, calls)
    print(
        f"{label}: get {get:.0f} µs/call, job_counts {counts:.0f} µs/call "
        f"(load average {os.getloadavg()[0]:.1f})"
    )


def main() -> None:
    """Parse the arguments and measure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000)
    parser.add_argument("--postgres", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as directory:
        measure(Store(Path(directory) / "db.sqlite3"), "sqlite", args.calls)
    if args.postgres:
        from tests.postgres import new_database, throwaway_postgres

        with throwaway_postgres() as server:
            measure(Store(new_database(server)), "postgresql", args.calls)


if __name__ == "__main__":
    main()
