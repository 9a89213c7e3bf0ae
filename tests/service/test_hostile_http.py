"""Hostile input at the HTTP boundary (issue 12): every one is a 4xx, never a 500."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from service.deps import MAX_OFFSET
from tests.service.conftest import problem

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

