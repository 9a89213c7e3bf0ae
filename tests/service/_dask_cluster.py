"""A Dask cluster of real processes for the multi-node tests: ``dask scheduler`` and workers.

The deployment's shape without Docker: one scheduler on a loopback port and single-threaded
workers (``--nthreads 1``, as docker/compose.cluster.yaml runs them), each process in its own
session so that stopping one stops its nanny's child too. :func:`dask_cluster` always stops
every process, whatever the test body raised; every wait is bounded.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from tests.service._server import REPO_ROOT

__all__ = ["START_TIMEOUT_S", "DaskCluster", "dask_cluster"]

# Each worker imports numpy, scipy, pandas and SigmaQ's job code when its first task arrives,
# but starts with distributed's imports only; on a loaded 2-core machine that takes seconds.
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 10.0


@dataclass
class DaskCluster:
    """A running scheduler and its workers.

    Attributes:
        address: The scheduler's address, ``tcp://127.0.0.1:<port>``.
        processes: The scheduler's and the workers' processes (each leads its own group).
    """

    address: str
    processes: list[subprocess.Popen[bytes]]


def _dask(*args: str | Path) -> list[str]:
    return [sys.executable, "-m", "dask", *(str(a) for a in args)]


def _spawn(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
    with log.open("ab") as out:
        return subprocess.Popen(
            args,
            cwd=REPO_ROOT,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


def _stop(process: subprocess.Popen[bytes]) -> None:
    # The worker's nanny forwards SIGTERM to its worker; SIGKILL the group if that hangs
    # (SIGCONT first: a test may have left a worker stopped).
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGCONT)
        os.killpg(process.pid, signal.SIGTERM)
    with contextlib.suppress(subprocess.TimeoutExpired):
        process.wait(timeout=STOP_TIMEOUT_S)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=STOP_TIMEOUT_S)


def _scheduler_address(file: Path, scheduler: subprocess.Popen[bytes], log: Path) -> str:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if scheduler.poll() is not None:
            msg = f"dask scheduler exited with {scheduler.returncode}:\n{log.read_text()}"
            raise RuntimeError(msg)
        with contextlib.suppress(FileNotFoundError, json.JSONDecodeError, KeyError):
            address: str = json.loads(file.read_text())["address"]
            return address
        time.sleep(0.05)
    msg = f"dask scheduler wrote no address within {START_TIMEOUT_S} s:\n{log.read_text()}"
    raise RuntimeError(msg)


@contextlib.contextmanager
def dask_cluster(directory: Path, workers: int = 2) -> Iterator[DaskCluster]:
    """Start a scheduler and ``workers`` single-threaded workers; stop them all at the end.

    Args:
        directory: Where the scheduler file and the processes' logs go (created if missing).
        workers: How many ``dask worker`` processes to start.

    Yields:
        The cluster, once the scheduler listens. The workers may still be starting (their
        imports take seconds): wait for them with ``Client.wait_for_workers`` when it matters;
        a task submitted before waits for them at the scheduler.
    """
    directory.mkdir(parents=True, exist_ok=True)
    file = directory / "scheduler.json"
    processes: list[subprocess.Popen[bytes]] = []
    try:
        log = directory / "scheduler.log"
        scheduler = _spawn(
            _dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                  "--scheduler-file", file),
            log,
        )  # fmt: skip
        processes.append(scheduler)
        address = _scheduler_address(file, scheduler, log)
        for index in range(workers):
            single = ("--nthreads", "1", "--nworkers", "1", "--no-dashboard")
            args = _dask("worker", address, *single, "--host", "127.0.0.1", "--name", f"w{index}")
            processes.append(_spawn(args, directory / f"worker-{index}.log"))
        yield DaskCluster(address=address, processes=processes)
    finally:
        for process in reversed(processes):
            _stop(process)
