"""/metrics after jobs: duration and queue-wait histograms per job kind, process and GC figures."""

from __future__ import annotations

import time
from datetime import datetime
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from prometheus_client.parser import text_string_to_metric_families

from service.metrics import Metrics
from service.store import JobRow, Store, new_id
from tests.service.conftest import ESTIMATOR, GAMMA, GRID, chain_log, upload, wait_job

Samples = dict[tuple[str, tuple[tuple[str, str], ...]], float]


def _scrape(client: TestClient) -> Samples:
    out: Samples = {}
    for family in text_string_to_metric_families(client.get("/metrics").text):
        for s in family.samples:
            out[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return out


def _seconds(start: str, end: str) -> float:
    return (datetime.fromisoformat(end) - datetime.fromisoformat(start)).total_seconds()


def test_a_finished_job_is_in_the_duration_and_queue_wait_histograms(client: TestClient) -> None:
    dataset = upload(client, chain_log()).json()
    model = client.post(
        "/v1/models", json={"dataset_id": dataset["id"], "grid": GRID, "estimator": ESTIMATOR}
    ).json()
    body = {"model_id": model["id"], "xi": 0.0, "gamma": GAMMA, "objective": "certain-optimal"}
    accepted = client.post("/v1/policies", json=body).json()
    job = wait_job(client, accepted["job_id"])
    assert job["status"] == "succeeded"
    done = ("sigmaq_job_duration_seconds_count", (("kind", "solve"), ("status", "succeeded")))
    deadline = time.monotonic() + 10.0
    samples = _scrape(client)
    # The executor observes the job just after the worker's last write; wait for it.
    while samples.get(done) != 1.0 and time.monotonic() < deadline:
        time.sleep(0.02)
        samples = _scrape(client)
    assert samples[done] == 1.0
    duration = samples[("sigmaq_job_duration_seconds_sum", done[1])]
    assert duration == pytest.approx(_seconds(job["started_at"], job["finished_at"]), abs=1e-6)
    wait = (("kind", "solve"),)
    assert samples[("sigmaq_job_queue_wait_seconds_count", wait)] == 1.0
    queued = _seconds(job["created_at"], job["started_at"])
    assert samples[("sigmaq_job_queue_wait_seconds_sum", wait)] == pytest.approx(queued, abs=1e-6)
    # The upload and the fit ran inline (no job): no ingest or fit series.
    assert not any(labels == (("kind", "fit"),) for _, labels in samples)
    for (name, labels), count in samples.items():
        if name == "sigmaq_job_duration_seconds_bucket" and ("kind", "solve") in labels:
            le = float(dict(labels)["le"])
            assert count == (1.0 if duration <= le else 0.0), le


def test_the_process_and_gc_collectors_are_scraped(client: TestClient) -> None:
    names = {name for name, _ in _scrape(client)}
    assert {"process_resident_memory_bytes", "process_cpu_seconds_total"} <= names
    assert "python_gc_collections_total" in names


def test_a_job_that_never_started_is_not_observed(tmp_path: Path) -> None:
    store = Store(tmp_path / "db.sqlite3")
    store.initialize()
    metrics = Metrics(store)
    never = JobRow(
        id=new_id("job"),
        kind="fit",
        target_id="md_0000000000000000",
        created_at="2026-12-17T01:00:00+00:00",
        status="cancelled",
        finished_at="2026-12-17T01:00:05+00:00",
    )
    metrics.observe_job(never)
    ran = JobRow(
        id=new_id("job"),
        kind="fit",
        target_id="md_0000000000000000",
        created_at="2026-12-17T01:00:00+00:00",
        status="failed",
        started_at="2026-12-17T01:00:02.5+00:00",
        finished_at="2026-12-17T01:00:12.5+00:00",
    )
    metrics.observe_job(ran)
    text = metrics.render().decode()
    assert 'sigmaq_job_queue_wait_seconds_count{kind="fit"} 1.0' in text
    assert 'sigmaq_job_queue_wait_seconds_sum{kind="fit"} 2.5' in text
    assert 'sigmaq_job_duration_seconds_sum{kind="fit",status="failed"} 10.0' in text
    assert 'sigmaq_job_duration_seconds_count{kind="fit",status="cancelled"}' not in text
