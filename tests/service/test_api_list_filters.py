"""``?status=`` on the lists: only that status, ``count`` of the filtered list, 422 otherwise."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.store import ResourceRow, Store, new_id, utc_now
from tests.service.conftest import ESTIMATOR, GAMMA, GRID, chain_log, problem, upload, wait_job


@pytest.fixture(scope="module")
def made(client: TestClient) -> dict[str, Any]:
    dataset = upload(client, chain_log()).json()
    model = client.post(
        "/v1/models", json={"dataset_id": dataset["id"], "grid": GRID, "estimator": ESTIMATOR}
    ).json()
    body = {"model_id": model["id"], "xi": 0.0, "gamma": GAMMA, "objective": "certain-optimal"}
    solved = client.post("/v1/policies", json=body).json()
    assert wait_job(client, solved["job_id"])["status"] == "succeeded"
    # A failed policy, written as a failed solve leaves it (no job needed for the listing).
    store: Store = client.app.state.store  # type: ignore[attr-defined]
    failed = ResourceRow(
        id=new_id("policy"),
        kind="policy",
        created_at=utc_now(),
        status="failed",
        parent_id=model["id"],
        job_id=None,
        request={"model_id": model["id"], "solve": {"xi": 0.0, "gamma": GAMMA}},
        error={"type": "urn:sigmaq:problem:x", "title": "X", "status": 500, "detail": "broke"},
    )
    store.insert(failed)
    return {"dataset": dataset, "model": model, "solved": solved, "failed": failed.id}


def _ids(client: TestClient, path: str, **params: Any) -> tuple[list[str], int]:
    response = client.get(path, params=params)
    assert response.status_code == 200, response.text
    body = response.json()
    return [item["id"] for item in body["data"]], body["count"]


def test_status_keeps_only_that_status_on_every_list(
    client: TestClient, made: dict[str, Any]
) -> None:
    assert _ids(client, "/v1/policies", status="ready") == ([made["solved"]["id"]], 1)
    assert _ids(client, "/v1/policies", status="failed") == ([made["failed"]], 1)
    assert _ids(client, "/v1/policies", status="processing") == ([], 0)
    assert _ids(client, "/v1/policies")[1] == 2
    assert _ids(client, "/v1/datasets", status="ready") == ([made["dataset"]["id"]], 1)
    assert _ids(client, "/v1/datasets", status="failed") == ([], 0)
    assert _ids(client, "/v1/models", status="ready") == ([made["model"]["id"]], 1)
    assert _ids(client, "/v1/jobs", status="succeeded") == ([made["solved"]["job_id"]], 1)
    assert _ids(client, "/v1/jobs", status="queued") == ([], 0)


def test_status_and_pagination_combine(client: TestClient, made: dict[str, Any]) -> None:
    assert _ids(client, "/v1/policies", status="failed", offset=1) == ([], 1)
    assert _ids(client, "/v1/policies", offset=1, limit=1) == ([made["failed"]], 2)


@pytest.mark.parametrize(
    ("path", "status"),
    [("/v1/datasets", "succeeded"), ("/v1/jobs", "ready"), ("/v1/models", "READY")],
)
def test_a_status_the_list_does_not_have_is_a_422(
    client: TestClient, made: dict[str, Any], path: str, status: str
) -> None:
    body = problem(client.get(path, params={"status": status}), 422)
    assert "status" in body["detail"]
