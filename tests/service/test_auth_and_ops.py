"""API keys, health, metrics, and the layering rule that core never imports the web stack."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service.main import create_app
from service.store import SCHEMA_VERSION
from tests.service.conftest import make_settings, problem

KEY = "s3cret-key"


@pytest.fixture(scope="module")
def secured(tmp_path_factory: pytest.TempPathFactory) -> TestClient:
    settings = make_settings(tmp_path_factory.mktemp("auth"), api_keys=f"other,{KEY}")
    return TestClient(create_app(settings))


def test_without_a_key_every_endpoint_but_healthz_is_401(secured: TestClient) -> None:
    assert secured.get("/healthz").status_code == 200
    for path in ("/v1/datasets", "/v1/models", "/v1/policies", "/v1/jobs", "/metrics"):
        response = secured.get(path)
        body = problem(response, 401)
        assert body["detail"] == (
            "this endpoint needs an API key: send 'Authorization: Bearer <key>' or 'X-API-Key'"
        )
        assert response.headers["www-authenticate"] == "Bearer"


@pytest.mark.parametrize(
    "headers", [{"Authorization": f"Bearer {KEY}"}, {"X-API-Key": KEY}, {"X-API-Key": "other"}]
)
def test_a_valid_key_in_either_header_is_accepted(
    secured: TestClient, headers: dict[str, str]
) -> None:
    assert secured.get("/v1/datasets", headers=headers).json() == {"data": [], "count": 0}
    assert secured.get("/metrics", headers=headers).status_code == 200


@pytest.mark.parametrize(
    ("headers", "detail"),
    [
        (
            {"Authorization": "Bearer wrong"},
            "the API key is not valid; check SIGMAQ_API_KEYS on the server",
        ),
        ({"X-API-Key": "wrong"}, "the API key is not valid; check SIGMAQ_API_KEYS on the server"),
        (
            {"Authorization": f"Basic {KEY}"},
            "this endpoint needs an API key: send 'Authorization: Bearer <key>' or 'X-API-Key'",
        ),
        (
            {"X-API-Key": ""},
            "this endpoint needs an API key: send 'Authorization: Bearer <key>' or 'X-API-Key'",
        ),
    ],
)
def test_a_wrong_or_empty_key_is_401(
    secured: TestClient, headers: dict[str, str], detail: str
) -> None:
    body = problem(secured.get("/v1/jobs", headers=headers), 401)
    assert body["detail"] == detail


def test_without_configured_keys_no_key_is_needed(client: TestClient) -> None:
    assert client.get("/v1/jobs").status_code == 200


def test_healthz_reports_the_schema_version(client: TestClient) -> None:
    assert client.get("/healthz").json() == {"status": "ok", "schema_version": SCHEMA_VERSION}

    assert client.get("/healthz").json() == {"status": "ok", "schema_version": 3}


def test_metrics_count_requests_by_route_and_report_jobs(client: TestClient) -> None:
    client.get("/v1/datasets/ds_0000000000000000")
    text = client.get("/metrics").text
    assert (
        'sigmaq_http_requests_total{method="GET",route="/v1/datasets/{dataset_id}",status="404"}'
    ) in text
    assert "sigmaq_http_request_duration_seconds_bucket" in text
    assert 'sigmaq_jobs{status="queued"}' in text
    assert "sigmaq_queue_length " in text


def test_serving_on_all_interfaces_without_keys_is_refused_at_start_up(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pydantic import ValidationError

    from service.server import serve

    monkeypatch.delenv("SIGMAQ_API_KEYS", raising=False)
    with pytest.raises(ValidationError) as info:
        serve(host="0.0.0.0", port=8123, data_dir=tmp_path)
    (error,) = info.value.errors()
    assert error["msg"] == (
        "Value error, refusing to bind to '0.0.0.0' without API keys: set SIGMAQ_API_KEYS "
        "(comma-separated) or bind to 127.0.0.1"
    )
    assert list(tmp_path.iterdir()) == []


def test_core_imports_nothing_of_the_web_stack_or_the_service() -> None:
    code = (
        "import sys, core, core.pipeline, core.logs, core.report\n"
        "bad = sorted(m for m in ('fastapi', 'starlette', 'uvicorn', 'service') "
        "if m in sys.modules)\n"
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_with_keys_the_openapi_document_needs_one_and_the_docs_pages_are_off(
    secured: TestClient,
) -> None:
    problem(secured.get("/openapi.json"), 401)
    document = secured.get("/openapi.json", headers={"X-API-Key": KEY}).json()
    assert document["info"]["title"] == "SigmaQ"
    for page in ("/docs", "/redoc"):
        problem(secured.get(page, headers={"X-API-Key": KEY}), 404)


def test_without_keys_the_docs_are_served(client: TestClient) -> None:
    assert client.get("/openapi.json").json()["info"]["title"] == "SigmaQ"
    assert client.get("/docs").status_code == 200
