"""405 with a correct Allow, 400 for a body that is not JSON, and both documented (item 11)."""

from __future__ import annotations

import re
from typing import Any

import pytest
from fastapi.testclient import TestClient

from tests.service.conftest import problem

METHODS = {"get", "post", "put", "patch", "delete"}


def _concrete(template: str) -> str:
    return re.sub(r"\{[^}]+\}", "zz_1", template)


def _paths(client: TestClient) -> dict[str, Any]:
    paths: dict[str, Any] = client.get("/openapi.json").json()["paths"]
    return paths


def test_every_path_answers_options_with_405_and_the_documented_allow(
    client: TestClient,
) -> None:
    for template, item in _paths(client).items():
        expected = sorted(m.upper() for m in item)
        response = client.options(_concrete(template))
        problem(response, 405)
        assert response.headers["allow"] == ", ".join(expected), template


def test_every_method_allow_names_is_answered_and_every_other_is_405(client: TestClient) -> None:
    for template in _paths(client):
        path = _concrete(template)
        allow = client.options(path).headers["allow"].split(", ")
        for method in sorted(METHODS | {"head"}):
            status = client.request(method.upper(), path).status_code
            assert (status == 405) == (method.upper() not in allow), (method, path, status)


@pytest.mark.parametrize("body", [b"{bad", b"\xff\xfe", b"[1, 2"])
def test_a_body_that_is_not_json_is_a_documented_400(client: TestClient, body: bytes) -> None:
    paths = _paths(client)
    json_ops = [
        (template, method)
        for template, item in paths.items()
        for method, op in item.items()
        if "application/json" in op.get("requestBody", {}).get("content", {})
    ]
    assert len(json_ops) >= 3
    for template, method in json_ops:
        response = client.request(
            method.upper(),
            _concrete(template),
            content=body,
            headers={"content-type": "application/json"},
        )
        detail = problem(response, 400)["detail"]
        assert detail.startswith("the body is not valid JSON: "), detail
        documented = paths[template][method]["responses"]
        assert {"400", "413", "422"} <= set(documented), template


def test_the_422_says_it_covers_rules_between_fields(client: TestClient) -> None:
    for item in _paths(client).values():
        for op in item.values():
            if "422" in op["responses"]:
                assert "rule between fields" in op["responses"]["422"]["description"]
