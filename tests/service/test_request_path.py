"""The request path's own middleware: metrics per label set, and the body cap's framing rule."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import pytest
from prometheus_client.parser import text_string_to_metric_families
from starlette.types import Message, Receive, Scope, Send

from service.limits import BodyLimitMiddleware
from service.metrics import Metrics, MetricsMiddleware
from service.store import Store


def _scope(path: str, headers: list[tuple[bytes, bytes]], method: str = "POST") -> Scope:
    return {
        "type": "http",
        "method": method,
        "path": path,
        "raw_path": path.encode(),
        "query_string": b"",
        "root_path": "",
        "headers": headers,
    }


def _run(app: Any, scope: Scope, chunks: list[bytes]) -> list[Message]:
    """Call an ASGI app with the body in ``chunks``; return what it sent."""
    messages = [
        {"type": "http.request", "body": c, "more_body": i < len(chunks) - 1}
        for i, c in enumerate(chunks)
    ]
    sent: list[Message] = []

    async def receive() -> Message:
        return messages.pop(0) if messages else {"type": "http.disconnect"}

    async def send(message: Message) -> None:
        sent.append(message)

    asyncio.run(app(scope, receive, send))
    return sent


async def _echo(scope: Scope, receive: Receive, send: Send) -> None:
    """Read the whole body and answer it back with status 200."""
    body = b""
    while True:
        message = await receive()
        body += message.get("body", b"")
        if not message.get("more_body", False):
            break
    await send({"type": "http.response.start", "status": 200, "headers": []})
    await send({"type": "http.response.body", "body": body})


def _status_and_body(sent: list[Message]) -> tuple[int, bytes]:
    return sent[0]["status"], b"".join(m.get("body", b"") for m in sent[1:])


def test_a_body_within_its_declared_length_and_the_limit_reaches_the_app_whole() -> None:
    app = BodyLimitMiddleware(_echo, limit=10)
    scope = _scope("/v1/policies/p/act", [(b"content-length", b"10")])
    assert _status_and_body(_run(app, scope, [b"01234", b"56789"])) == (200, b"0123456789")


@pytest.mark.parametrize(
    "headers",
    [
        [],
        [(b"transfer-encoding", b"chunked")],
        # Transfer-Encoding frames the body, not Content-Length: the length proves nothing.
        [(b"content-length", b"4"), (b"transfer-encoding", b"chunked")],
        [(b"content-length", b"4 ")],
    ],
)
def test_a_body_not_framed_by_a_valid_length_is_counted_and_refused_past_the_limit(
    headers: list[tuple[bytes, bytes]],
) -> None:
    app = BodyLimitMiddleware(_echo, limit=10)
    status, body = _status_and_body(_run(app, _scope("/x", headers), [b"012345", b"6789ab"]))
    assert status == 413
    assert json.loads(body)["detail"].startswith("the request body is larger than 10 bytes")


def test_a_declared_length_over_the_limit_is_refused_before_the_body_is_read() -> None:
    app = BodyLimitMiddleware(_echo, limit=10)
    status, body = _status_and_body(_run(app, _scope("/x", [(b"content-length", b"11")]), []))
    assert status == 413
    assert json.loads(body)["instance"] == "/x"


def _samples(metrics: Metrics) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    out = {}
    for family in text_string_to_metric_families(metrics.render().decode()):
        for sample in family.samples:
            out[(sample.name, tuple(sorted(sample.labels.items())))] = sample.value
    return out


def test_metrics_count_every_request_by_method_template_and_status(tmp_path: Path) -> None:
    store = Store(tmp_path / "db.sqlite3")
    store.initialize()
    metrics = Metrics(store)
    statuses = iter([200, 200, 404, 200])

    class _Route:
        path = "/v1/policies/{policy_id}/act"

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        scope["route"] = _Route()
        await send({"type": "http.response.start", "status": next(statuses), "headers": []})
        await send({"type": "http.response.body", "body": b""})

    middleware = MetricsMiddleware(app, metrics)
    for method in ("POST", "POST", "POST", "GET"):
        _run(middleware, _scope("/v1/policies/p/act", [], method=method), [b""])
    samples = _samples(metrics)
    route = ("route", "/v1/policies/{policy_id}/act")

    def count(method: str, status: str) -> float:
        key = (("method", method), route, ("status", status))
        return samples[("sigmaq_http_requests_total", key)]

    assert count("POST", "200") == 2
    assert count("POST", "404") == 1
    assert count("GET", "200") == 1
    latency = "sigmaq_http_request_duration_seconds_count"
    assert samples[(latency, (("method", "POST"), route))] == 3
    assert samples[(latency, (("method", "GET"), route))] == 1
