"""``Location`` on every 201 and 202, ``Retry-After`` on a 202 whose job has not ended."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.main import create_app
from service.openapi import generate
from service.store import Store
from tests.service.conftest import (
    ESTIMATOR,
    GAMMA,
    GRID,
    chain_log,
    make_settings,
    upload,
    wait_job,
)
from tests.service.stores import insert_queued_solve


@pytest.fixture(scope="module")
def jobs_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """An app that parses every upload and fits every model as a job."""
    settings = make_settings(tmp_path_factory.mktemp("jobs"), inline_bytes=1, inline_rows=1)
    with TestClient(create_app(settings)) as c:
        yield c


def _follow(client: TestClient, location: str) -> dict[str, Any]:
    response = client.get(location)
    assert response.status_code == 200, response.text
    body: dict[str, Any] = response.json()
    return body


def test_a_201_points_at_the_resource_it_created(client: TestClient) -> None:
    dataset = upload(client, chain_log())
    assert dataset.status_code == 201
    assert dataset.headers["location"] == f"/v1/datasets/{dataset.json()['id']}"
    assert _follow(client, dataset.headers["location"]) == dataset.json()
    model = client.post(
        "/v1/models",
        json={"dataset_id": dataset.json()["id"], "grid": GRID, "estimator": ESTIMATOR},
    )
    assert model.status_code == 201
    assert model.headers["location"] == f"/v1/models/{model.json()['id']}"
    assert "retry-after" not in model.headers


def test_a_202_points_at_its_job_and_says_when_to_look_again(jobs_client: TestClient) -> None:
    dataset = upload(jobs_client, chain_log())
    assert dataset.status_code == 202
    body = dataset.json()
    assert dataset.headers["location"] == f"/v1/jobs/{body['job_id']}"
    assert dataset.headers["retry-after"] == "1"
    job = _follow(jobs_client, dataset.headers["location"])
    assert (job["id"], job["target_id"]) == (body["job_id"], body["id"])
    wait_job(jobs_client, body["job_id"])
    model = jobs_client.post(
        "/v1/models", json={"dataset_id": body["id"], "grid": GRID, "estimator": ESTIMATOR}
    )
    assert model.status_code == 202
    assert model.headers["location"] == f"/v1/jobs/{model.json()['job_id']}"
    assert wait_job(jobs_client, model.json()["job_id"])["status"] == "succeeded"
    policy = jobs_client.post(
        "/v1/policies", json={"model_id": model.json()["id"], "xi": 0.0, "gamma": GAMMA}
    )
    assert policy.status_code == 202
    assert policy.headers["location"] == f"/v1/jobs/{policy.json()['job_id']}"
    assert policy.headers["retry-after"] == "1"
    assert wait_job(jobs_client, policy.json()["job_id"])["status"] == "succeeded"
    ended = jobs_client.get(policy.headers["location"])
    assert "retry-after" not in ended.headers


def test_cancelling_a_waiting_job_points_at_it_and_asks_to_poll(client: TestClient) -> None:
    # A job that waits for a worker: its row exists, nothing runs it.
    store: Store = client.app.state.store  # type: ignore[attr-defined]
    job = insert_queued_solve(
        store, request={"model_id": "md_0000000000000000", "solve": {"xi": 0.0, "gamma": GAMMA}}
    )
    waiting = client.get(f"/v1/jobs/{job.id}")
    assert (waiting.json()["status"], waiting.headers["retry-after"]) == ("queued", "1")
    response = client.delete(f"/v1/jobs/{job.id}")
    assert response.status_code == 202, response.text
    assert response.json()["cancel_requested"] is True
    assert response.headers["location"] == f"/v1/jobs/{job.id}"
    assert response.headers["retry-after"] == "1"


def test_the_document_names_the_headers_of_every_201_and_202() -> None:
    paths = json.loads(generate())["paths"]
    seen = 0
    for item in paths.values():
        for op in item.values():
            for code in ("201", "202"):
                if code in op["responses"]:
                    assert "Location" in op["responses"][code]["headers"], op["operationId"]
                    seen += 1
    # datasets 201/202, parts 202, partitioned datasets 202, models 201/202, policies 202,
    # cancel 202
    assert seen == 8
