"""ETag on the immutable reports and tables; ``If-None-Match`` with that tag answers 304."""

from __future__ import annotations

import hashlib
import json
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.etags import matches
from service.openapi import generate
from tests.service.conftest import ESTIMATOR, GAMMA, GRID, chain_log, upload, wait_job


@pytest.fixture(scope="module")
def ids(client: TestClient) -> dict[str, str]:
    dataset = upload(client, chain_log()).json()
    model = client.post(
        "/v1/models", json={"dataset_id": dataset["id"], "grid": GRID, "estimator": ESTIMATOR}
    ).json()
    body = {"model_id": model["id"], "xi": [0.0, 1.0], "gamma": GAMMA}
    policy = client.post("/v1/policies", json={**body, "objective": "certain-optimal"}).json()
    assert wait_job(client, policy["job_id"])["status"] == "succeeded"
    return {"dataset": dataset["id"], "policy": policy["id"]}


def _reads(ids: dict[str, str]) -> list[tuple[str, dict[str, Any]]]:
    po, ds = ids["policy"], ids["dataset"]
    return [
        (f"/v1/policies/{po}", {}),
        (f"/v1/policies/{po}", {"xi": 1.0}),
        (f"/v1/policies/{po}/report.html", {}),
        (f"/v1/policies/{po}/table", {}),
        (f"/v1/policies/{po}/table", {"format": "csv", "visited": "true"}),
        (f"/v1/policies/{po}/table", {"format": "parquet"}),
        (f"/v1/datasets/{ds}/table", {}),
        (f"/v1/datasets/{ds}/table", {"format": "csv"}),
    ]


def test_each_representation_has_a_stable_tag_and_a_match_is_a_304(
    client: TestClient, ids: dict[str, str]
) -> None:
    tags = []
    for path, params in _reads(ids):
        first = client.get(path, params=params)
        assert first.status_code == 200, (path, params)
        tag = first.headers["etag"]
        assert client.get(path, params=params).headers["etag"] == tag
        again = client.get(path, params=params, headers={"If-None-Match": tag})
        assert (again.status_code, again.content, again.headers["etag"]) == (304, b"", tag)
        listed = client.get(path, params=params, headers={"If-None-Match": f'"x", W/{tag}'})
        assert listed.status_code == 304
        other = client.get(path, params=params, headers={"If-None-Match": '"something-else"'})
        assert (other.status_code, other.content) == (200, first.content)
        tags.append(tag)
    assert len(set(tags)) == len(tags)  # every representation has its own tag


def test_the_tag_of_a_body_is_the_hash_of_its_bytes(
    client: TestClient, ids: dict[str, str]
) -> None:
    response = client.get(f"/v1/policies/{ids['policy']}")
    assert response.headers["etag"] == f'"{hashlib.sha256(response.content).hexdigest()[:32]}"'


@pytest.mark.parametrize(
    ("header", "expected"),
    [
        (None, False),
        ("*", True),
        ('"abc"', True),
        ('W/"abc"', True),
        ('"abd", "abc"', True),
        ('"ab"', False),
        ("abc", False),
        ("", False),
    ],
)
def test_if_none_match_is_compared_weakly(header: str | None, expected: bool) -> None:
    assert matches(header, '"abc"') is expected


def test_the_document_shows_the_etag_and_the_304() -> None:
    paths = json.loads(generate())["paths"]
    tagged = [
        op
        for item in paths.values()
        for op in item.values()
        if any(p["name"] == "if-none-match" for p in op.get("parameters", []))
    ]
    assert sorted(op["operationId"] for op in tagged) == [
        "getDatasetTable",
        "getPolicyReport",
        "getPolicyReportHtml",
        "getPolicyTable",
    ]
    for op in tagged:
        assert "ETag" in op["responses"]["200"]["headers"]
        assert "304" in op["responses"]
