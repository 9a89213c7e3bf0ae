"""Listing in pages, and deletes that say what depends on what."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.main import create_app
from tests.service.conftest import (
    ESTIMATOR,
    GRID,
    chain_log,
    make_settings,
    problem,
    upload,
    wait_job,
)


@pytest.fixture
def fresh(tmp_path: Path) -> Any:
    with TestClient(create_app(make_settings(tmp_path))) as c:
        yield c, tmp_path


def _chain(client: TestClient) -> tuple[str, str, str]:
    ds = upload(client, chain_log(episodes=3, steps=10)).json()["id"]
    md = client.post(
        "/v1/models", json={"dataset_id": ds, "grid": GRID, "estimator": ESTIMATOR}
    ).json()["id"]
    accepted = client.post("/v1/policies", json={"model_id": md, "gamma": 0.9, "xi": 1.0})
    po = accepted.json()
    assert wait_job(client, po["job_id"])["status"] == "succeeded"
    return ds, md, po["id"]


def test_datasets_are_listed_oldest_first_in_pages(fresh: Any) -> None:
    client, _ = fresh
    ids = [upload(client, chain_log(episodes=1, steps=3 + k)).json()["id"] for k in range(5)]
    everything = client.get("/v1/datasets").json()
    assert everything["count"] == 5
    assert [d["id"] for d in everything["data"]] == ids
    page = client.get("/v1/datasets", params={"offset": 3, "limit": 10}).json()
    assert (page["count"], [d["id"] for d in page["data"]]) == (5, ids[3:])
    empty = client.get("/v1/datasets", params={"offset": 9}).json()
    assert empty == {"data": [], "count": 5}
    body = problem(client.get("/v1/datasets", params={"limit": 501}), 422)
    assert body["detail"] == "query.limit: Input should be less than or equal to 500"


def test_a_dataset_with_models_is_not_deleted_without_cascade(fresh: Any) -> None:
    client, _ = fresh
    ds, md, po = _chain(client)
    body = problem(client.delete(f"/v1/datasets/{ds}"), 409)
    assert body["detail"] == (
        f"dataset {ds!r} is used by model {md}, policy {po}; delete those first or repeat "
        "with ?cascade=true to delete them too"
    )
    assert body["dependents"] == [md, po]
    assert client.get(f"/v1/datasets/{ds}").status_code == 200


def test_cascade_deletes_the_dataset_its_models_policies_and_artifacts(fresh: Any) -> None:
    client, data_dir = fresh
    ds, md, po = _chain(client)
    keep = _chain(client)
    assert client.delete(f"/v1/datasets/{ds}", params={"cascade": "true"}).status_code == 204
    for path in (f"/v1/datasets/{ds}", f"/v1/models/{md}", f"/v1/policies/{po}"):
        problem(client.get(path), 404)
    for sub, rid in (("datasets", ds), ("models", md), ("policies", po)):
        assert not (data_dir / sub / rid).exists()
    assert client.get(f"/v1/policies/{keep[2]}").status_code == 200
    assert client.get("/v1/datasets").json()["count"] == 1


def test_a_model_with_policies_needs_cascade_and_a_policy_goes_alone(fresh: Any) -> None:
    client, data_dir = fresh
    ds, md, po = _chain(client)
    body = problem(client.delete(f"/v1/models/{md}"), 409)
    assert body["detail"] == (
        f"model {md!r} is used by policy {po}; delete those first or repeat with "
        "?cascade=true to delete them too"
    )
    assert client.delete(f"/v1/policies/{po}").status_code == 204
    assert not (data_dir / "policies" / po).exists()
    assert client.delete(f"/v1/models/{md}").status_code == 204
    assert client.get(f"/v1/datasets/{ds}").json()["status"] == "ready"
    problem(client.delete(f"/v1/models/{md}"), 404)


def test_models_are_listed_and_fetched(fresh: Any) -> None:
    client, _ = fresh
    ds, md, _ = _chain(client)
    listed = client.get("/v1/models").json()
    assert [m["id"] for m in listed["data"]] == [md]
    got = client.get(f"/v1/models/{md}").json()
    assert (got["dataset_id"], got["status"], got["grid"]["dims"][0]["name"]) == (ds, "ready", "x")


def test_uploaded_file_names_never_reach_the_file_system(fresh: Any) -> None:
    client, data_dir = fresh
    response = client.post(
        "/v1/datasets",
        files={"file": ("../../escape.csv", chain_log(episodes=1, steps=4).encode(), "text/csv")},
        data={"spec": '{"format": "csv", "state": ["x"], "action": "a", "reward": "r"}'},
    )
    assert response.status_code == 201, response.text
    ds = response.json()["id"]
    assert sorted(p.name for p in (data_dir / "datasets" / ds).iterdir()) == [
        "source",
        "table.parquet",
    ]
    assert not any("escape" in str(p) for p in data_dir.parent.rglob("*escape*"))
