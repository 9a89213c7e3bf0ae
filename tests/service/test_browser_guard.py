"""Host and Origin checks of a loopback service (issue 12, item 10)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service.browser_guard import host_name
from service.main import create_app
from tests.service.conftest import chain_log, make_settings, problem

LOOPBACK = ["localhost", "localhost:8000", "127.0.0.1", "127.0.0.1:9", "127.8.9.1", "[::1]:80"]
FOREIGN = ["evil.example", "evil.example:8000", "localhost.evil.example", "10.0.0.1", "[::2]"]


@pytest.fixture(scope="module")
def keyless(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    settings = make_settings(
        tmp_path_factory.mktemp("guard"),
        allowed_hosts="sigmaq.internal",
        allowed_origins="http://tool.internal:3000",
    )
    with TestClient(create_app(settings), base_url="http://127.0.0.1:8000") as client:
        yield client


@pytest.mark.parametrize("host", [*LOOPBACK, "sigmaq.internal", "SIGMAQ.internal:1"])
def test_loopback_and_configured_hosts_are_answered(keyless: TestClient, host: str) -> None:
    assert keyless.get("/healthz", headers={"host": host}).status_code == 200


@pytest.mark.parametrize("host", FOREIGN)
@pytest.mark.parametrize("path", ["/healthz", "/v1/datasets", "/openapi.json", "/docs"])
def test_a_foreign_host_is_refused_without_keys(keyless: TestClient, host: str, path: str) -> None:
    body = problem(keyless.get(path, headers={"host": host}), 403)
    assert body["type"] == "urn:sigmaq:problem:host-not-allowed"
    assert repr(host.lower()) in body["detail"]


def test_with_keys_any_host_is_answered(tmp_path: Path) -> None:
    settings = make_settings(tmp_path, api_keys="k", allowed_hosts=[])
    with TestClient(create_app(settings)) as client:
        assert client.get("/healthz", headers={"host": "api.example.com"}).status_code == 200


def _upload(client: TestClient, headers: dict[str, str]) -> object:
    return client.post(
        "/v1/datasets",
        files={"file": ("log.csv", chain_log().encode(), "text/csv")},
        data={
            "spec": '{"format":"csv","state":["x"],"action":"a","reward":"r",'
            '"episode":"episode","time":"t"}'
        },
        headers=headers,
    )


@pytest.mark.parametrize("origin", ["http://evil.example", "null", "http://127.0.0.1:9999"])
def test_an_upload_from_a_foreign_origin_is_refused(keyless: TestClient, origin: str) -> None:
    before = keyless.get("/v1/datasets").json()["count"]
    body = problem(_upload(keyless, {"origin": origin}), 403)
    assert body["type"] == "urn:sigmaq:problem:foreign-origin"
    assert repr(origin) in body["detail"]
    assert keyless.get("/v1/datasets").json()["count"] == before


@pytest.mark.parametrize(
    "origin",
    [None, "http://127.0.0.1:8000", "http://tool.internal:3000", "HTTP://Tool.internal:3000/"],
)
def test_own_configured_or_no_origin_may_upload(keyless: TestClient, origin: str | None) -> None:
    headers = {} if origin is None else {"origin": origin}
    response = _upload(keyless, headers)
    assert response.status_code == 201, response.text  # type: ignore[attr-defined]


@pytest.mark.parametrize("method", ["DELETE", "POST"])
def test_other_writes_from_a_foreign_origin_are_refused(keyless: TestClient, method: str) -> None:
    response = keyless.request(method, "/v1/models/md_x", headers={"origin": "http://e.example"})
    assert problem(response, 403)["type"] == "urn:sigmaq:problem:foreign-origin"


def test_a_read_from_a_foreign_origin_is_answered(keyless: TestClient) -> None:
    # Reading needs no guard: without CORS headers the browser hides the answer from the page.
    assert keyless.get("/v1/datasets", headers={"origin": "http://e.example"}).status_code == 200


def test_a_foreign_origin_is_refused_with_keys_too(tmp_path: Path) -> None:
    settings = make_settings(tmp_path, api_keys="k")
    with TestClient(create_app(settings), headers={"x-api-key": "k"}) as client:
        response = _upload(client, {"origin": "http://evil.example"})
        assert problem(response, 403)["type"] == "urn:sigmaq:problem:foreign-origin"


@pytest.mark.parametrize(
    ("host", "name"),
    [("a:1", "a"), ("a", "a"), ("[::1]:8", "[::1]"), ("[::1]", "[::1]"), ("::1", "::1")],
)
def test_host_name_drops_the_port(host: str, name: str) -> None:
    assert host_name(host) == name
