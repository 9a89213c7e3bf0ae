"""Hostile input at the HTTP boundary (issue 12): every one is a 4xx, never a 500."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from service.deps import MAX_OFFSET
from tests.service.conftest import chain_log, problem, upload

LISTS = ["/v1/datasets", "/v1/models", "/v1/policies", "/v1/jobs"]


@pytest.mark.parametrize("path", LISTS)
@pytest.mark.parametrize("offset", [MAX_OFFSET + 1, 2**63, 10**30])
def test_huge_offset_is_a_422_naming_the_bound(client: TestClient, path: str, offset: int) -> None:
    body = problem(client.get(path, params={"offset": offset}), 422)
    assert "offset" in body["detail"]
    assert str(MAX_OFFSET) in body["detail"]


@pytest.mark.parametrize("path", LISTS)
def test_largest_offset_is_an_empty_page(client: TestClient, path: str) -> None:
    page = client.get(path, params={"offset": MAX_OFFSET, "limit": 500})
    assert page.status_code == 200, page.text
    assert page.json()["data"] == []


def test_a_spec_part_nested_200000_deep_is_a_422_saying_so(client: TestClient) -> None:
    deep = "[" * 200_000 + "]" * 200_000
    body = problem(upload(client, chain_log(), deep), 422)
    assert body["detail"].startswith("Cannot parse the 'spec' part: it is nested more than")


@pytest.mark.parametrize("path", ["/v1/models", "/v1/policies", "/v1/models/m/act"])
@pytest.mark.parametrize("depth", [200_000, 5_000, 900])
def test_a_json_body_nested_deep_is_a_4xx(client: TestClient, path: str, depth: int) -> None:
    deep = '{"a":' * depth + "1" + "}" * depth
    response = client.post(path, content=deep, headers={"content-type": "application/json"})
    assert response.status_code in (400, 404, 422), response.text
    assert response.headers["content-type"] == "application/problem+json"
