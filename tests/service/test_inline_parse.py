"""Small uploads are parsed in worker processes with the ingest limits, never in the server."""

from __future__ import annotations

import contextlib
import os
import signal
import time
from pathlib import Path

import psutil
import pytest
from fastapi.testclient import TestClient

from service.main import create_app
from tests.broken_files import MCAP_SPEC, zstd_bomb
from tests.service.conftest import chain_log, make_settings, upload

_MIB = 1024 * 1024


def _pool_workers() -> set[int]:
    """Pids of this process's spawned pool workers (not multiprocessing's resource tracker)."""
    pids = set()
    for child in psutil.Process().children():
        with contextlib.suppress(psutil.Error):
            if "spawn_main" in " ".join(child.cmdline()):
                pids.add(child.pid)
    return pids


@pytest.fixture
def process_app(tmp_path: Path):
    with TestClient(create_app(make_settings(tmp_path, executor="process", workers=1))) as client:
        yield client


def test_the_workers_are_started_with_the_app_not_by_the_first_upload(tmp_path: Path):
    before = _pool_workers()
    app = create_app(make_settings(tmp_path, executor="process", workers=1))
    try:
        # one job worker and two parse workers, before any request was made
        deadline = time.monotonic() + 60
        while len(_pool_workers() - before) < 3 and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(1.0)  # and no more than those
        assert len(_pool_workers() - before) == 3
    finally:
        app.state.executor.shutdown()
        app.state.inline_parser.shutdown()


def test_a_small_upload_over_the_memory_budget_is_refused_by_its_worker(tmp_path: Path):
    # Declares 60 MiB (under the 64 MiB record cap): reading it needs more than the 16 MiB
    # budget, which the server process would have granted (it is never limited).
    bomb = zstd_bomb(total=60 * _MIB, declared=60 * _MIB)
    settings = make_settings(tmp_path, executor="process", workers=1, ingest_memory_bytes=16 * _MIB)
    with TestClient(create_app(settings)) as client:
        response = upload(client, bomb, MCAP_SPEC)
    assert response.status_code == 422
    assert "ingest limit of 16 MiB" in response.json()["detail"]


def test_the_app_answers_its_first_request_only_once_the_parse_workers_run(process_app):
    warming = process_app.app.state.inline_parser._warming
    assert len(warming) == 2
    assert all(future.done() and future.exception() is None for future in warming)


def test_a_valid_small_upload_is_parsed_by_a_worker(process_app):
    response = upload(process_app, chain_log())
    assert response.status_code == 201, response.text
    assert response.json()["status"] == "ready"


def test_a_dead_parse_worker_costs_one_request_and_the_next_upload_works(process_app):
    parser = process_app.app.state.inline_parser
    assert upload(process_app, chain_log()).status_code == 201
    for pid in list(parser._pool._processes):  # the pool's own processes, not the job worker
        os.kill(pid, signal.SIGKILL)
    time.sleep(0.5)  # the pool's manager thread notices the deaths and breaks the pool
    died = upload(process_app, chain_log())
    assert died.status_code == 500
    assert died.json()["type"] == "urn:sigmaq:problem:worker-died"
    assert "nothing was stored" in died.json()["detail"]
    again = upload(process_app, chain_log())
    assert again.status_code == 201, again.text
    listed = process_app.get("/v1/datasets").json()
    assert listed["count"] == 2  # the failed upload left no dataset
