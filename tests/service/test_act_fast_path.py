"""ActFastPath answers exactly as the act route does, and only the requests that succeed.

Two apps share one data directory: the service as built, and a twin with the fast path taken
out of its middleware. Every request of the table must get the same status, headers and body
from both, and the fast path must have answered exactly the ones marked as successful.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from service.act_fast_path import ActFastPath
from service.main import create_app
from service.store import JobRow, ResourceRow, Store, new_id, utc_now
from tests.service.conftest import (
    ESTIMATOR,
    GRID,
    chain_log,
    make_settings,
    upload,
    wait_job,
)

KEY = "fast-path-key"
AUTH = {"Authorization": f"Bearer {KEY}"}


@dataclass
class Policies:
    model: str
    ready: str
    sweep: str
    processing: str
    failed: str


@dataclass
class Apps:
    fast: TestClient
    plain: TestClient
    policies: Policies
    db_path: Path


@pytest.fixture(scope="module")
def apps(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Apps]:
    settings = make_settings(tmp_path_factory.mktemp("fast"), api_keys=KEY)
    fast_app = create_app(settings)
    plain_app = create_app(settings)
    plain_app.user_middleware = [m for m in plain_app.user_middleware if m.cls is not ActFastPath]
    with TestClient(fast_app, headers=AUTH) as fast, TestClient(plain_app, headers=AUTH) as plain:
        dataset = upload(fast, chain_log(episodes=3, steps=10)).json()["id"]
        model = fast.post(
            "/v1/models", json={"dataset_id": dataset, "grid": GRID, "estimator": ESTIMATOR}
        ).json()["id"]
        solved = []
        for xi in (0.5, [0.0, 1.0]):
            accepted = fast.post(
                "/v1/policies", json={"model_id": model, "gamma": 0.9, "xi": xi}
            ).json()
            assert wait_job(fast, accepted["job_id"])["status"] == "succeeded"
            solved.append(accepted["id"])
        # Rows written after both apps started: neither start-up's recovery touches them.
        store = Store(settings.db_path)
        processing, failed, job = new_id("policy"), new_id("policy"), new_id("job")
        request = {"model_id": model}
        store.insert(
            ResourceRow(processing, "policy", utc_now(), "processing", model, job, request),
            JobRow(job, "solve", processing, utc_now(), "queued"),
        )
        error = {"status": 422, "detail": "the solver gave up"}
        store.insert(
            ResourceRow(failed, "policy", utc_now(), "failed", model, None, request, error=error)
        )
        policies = Policies(model, solved[0], solved[1], processing, failed)
        yield Apps(fast, plain, policies, settings.db_path)


@pytest.fixture
def served(apps: Apps, monkeypatch: pytest.MonkeyPatch) -> list[bool]:
    """Whether the fast path answered each request sent through ``apps.fast``."""
    record: list[bool] = []
    answer = ActFastPath._answer

    async def spy(self: ActFastPath, scope: Any, policy_id: str, body: bytes) -> Any:
        response = await answer(self, scope, policy_id, body)
        record.append(response is not None)
        return response

    monkeypatch.setattr(ActFastPath, "_answer", spy)
    return record


def _both(apps: Apps, method: str, path: str, **kwargs: Any) -> tuple[Any, Any]:
    return (
        apps.fast.request(method, path, **kwargs),
        apps.plain.request(method, path, **kwargs),
    )


def _same(fast: Any, plain: Any) -> None:
    assert fast.status_code == plain.status_code
    assert fast.headers.multi_items() == plain.headers.multi_items()
    assert fast.content == plain.content


# How a request goes: answered by the fast path, handed over to the route after it failed
# there, or not taken at all (then the fast path never tries to answer it).
SERVED = {"fast": [True], "route": [False], "untouched": []}


def _raw(body: bytes, content_type: str = "application/json") -> dict[str, Any]:
    return {"content": body, "headers": {"content-type": content_type}}


def _one(state: Any = (1.0,), **fields: Any) -> dict[str, Any]:
    return {"json": {"state": list(state) if isinstance(state, tuple) else state, **fields}}


# (name, policy, request keyword arguments, status, how it goes)
CASES: list[tuple[str, str, dict[str, Any], int, str]] = [
    ("one state", "ready", _one((2.0,)), 200, "fast"),
    ("several states", "ready", {"json": {"states": [[0.0], [3.0], [1.0]]}}, 200, "fast"),
    ("a key in X-API-Key", "ready", {**_one(), "headers": {"X-API-Key": KEY}}, 200, "fast"),
    ("a sweep with its xi", "sweep", _one(xi=1.0), 200, "fast"),
    ("a sweep without xi", "sweep", _one(), 422, "route"),
    ("a xi not in the policy", "ready", _one(xi=7.0), 422, "route"),
    ("a state of the wrong width", "ready", _one((1.0, 2.0)), 422, "route"),
    ("a value off the grid", "ready", _one((9.0,)), 422, "route"),
    ("both state and states", "ready", _one(states=[[1.0]]), 422, "route"),
    ("no states", "ready", {"json": {"states": []}}, 422, "route"),
    ("a state that is not a list", "ready", _one("x"), 422, "route"),
    ("an unknown field", "ready", _one(extra=1), 422, "route"),
    ("a NaN state", "ready", _raw(b'{"state": [NaN]}'), 422, "route"),
    ("invalid JSON", "ready", _raw(b'{"state": [1.0'), 400, "route"),
    ("an empty body", "ready", _raw(b""), 422, "route"),
    ("a body that is not JSON", "ready", _raw(b"state=1", "text/plain"), 422, "untouched"),
    ("no API key", "ready", {**_one(), "headers": {"Authorization": ""}}, 401, "route"),
    (
        "a wrong API key",
        "ready",
        {**_one(), "headers": {"Authorization": "Bearer no"}},
        401,
        "route",
    ),
    ("an unknown policy", "unknown", _one(), 404, "route"),
    ("a policy still solving", "processing", _one(), 409, "route"),
    ("a policy whose solve failed", "failed", _one(), 409, "route"),
]


@pytest.mark.parametrize(
    ("policy", "kwargs", "status", "how"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_the_fast_path_answers_as_the_route_and_only_what_succeeds(
    apps: Apps, served: list[bool], policy: str, kwargs: dict[str, Any], status: int, how: str
) -> None:
    policy_id = getattr(apps.policies, policy, "po_0000000000000000")
    fast_response, plain_response = _both(apps, "POST", f"/v1/policies/{policy_id}/act", **kwargs)
    assert fast_response.status_code == status, fast_response.text
    _same(fast_response, plain_response)
    assert served == SERVED[how]


def test_the_answer_matches_a_lookup_in_the_policy_table(apps: Apps) -> None:
    table = apps.plain.get(f"/v1/policies/{apps.policies.ready}/table").json()["data"]
    states = [[0.0], [1.0], [2.0], [3.0]]
    answer = apps.fast.post(
        f"/v1/policies/{apps.policies.ready}/act", json={"states": states}
    ).json()
    assert answer["count"] == 4
    for state, result in zip(states, answer["data"], strict=True):
        row = next(r for r in table if r["cell"] == int(state[0]))
        assert result["state"] == state
        assert result["probs"] == row["probs"]
        assert result["action"] == int(np.argmax(row["probs"]))
        assert result["q_u"] == pytest.approx(
            np.subtract(row["q"], 0.5 * np.asarray(row["sigma_q"])).tolist()
        )


@pytest.mark.parametrize(
    ("method", "suffix", "kwargs", "status"),
    [
        ("GET", "/act", {}, 405),
        ("POST", "/act/", {**_one(), "follow_redirects": False}, 307),
        ("POST", "/act", _raw(b'{"state": [1.0]}', "application/json; charset=utf-8"), 200),
        ("POST", "/act", {**_raw(b""), "content": iter([b'{"state": ', b"[1.0]}"])}, 200),
    ],
    ids=["GET", "a trailing slash", "a content type with parameters", "a chunked body"],
)
def test_requests_the_fast_path_does_not_take_reach_the_app_untouched(
    apps: Apps,
    served: list[bool],
    method: str,
    suffix: str,
    kwargs: dict[str, Any],
    status: int,
) -> None:
    path = f"/v1/policies/{apps.policies.ready}{suffix}"
    if not isinstance(kwargs.get("content", b""), bytes):  # an iterator is read once
        body = b"".join(kwargs["content"])
        fast = apps.fast.request(method, path, **{**kwargs, "content": iter([body])})
        plain = apps.plain.request(method, path, **{**kwargs, "content": iter([body])})
    else:
        fast, plain = _both(apps, method, path, **kwargs)
    assert fast.status_code == status, fast.text
    _same(fast, plain)
    assert served == []


def test_the_metrics_label_fast_answers_by_the_act_template(apps: Apps) -> None:
    def count() -> float:
        line = next(
            (
                x
                for x in apps.fast.get("/metrics").text.splitlines()
                if x.startswith(
                    'sigmaq_http_requests_total{method="POST",'
                    'route="/v1/policies/{policy_id}/act",status="200"}'
                )
            ),
            "x 0",
        )
        return float(line.rsplit(" ", 1)[1])

    before = count()
    for _ in range(3):
        apps.fast.post(f"/v1/policies/{apps.policies.ready}/act", json={"state": [1.0]})
    assert count() == before + 3


def test_a_policy_deleted_by_another_process_is_404_at_the_next_act(apps: Apps) -> None:
    accepted = apps.fast.post(
        "/v1/policies", json={"model_id": apps.policies.model, "gamma": 0.9, "xi": 0.0}
    ).json()
    assert wait_job(apps.fast, accepted["job_id"])["status"] == "succeeded"
    path = f"/v1/policies/{accepted['id']}/act"
    assert apps.fast.post(path, json={"state": [1.0]}).status_code == 200
    # The row goes the way another process's DELETE would: through its own connection.
    with sqlite3.connect(apps.db_path) as conn:
        conn.execute("DELETE FROM resources WHERE id = ?", (accepted["id"],))
    response = apps.fast.post(path, json={"state": [1.0]})
    assert response.status_code == 404
    assert response.json()["detail"].startswith(f"no policy with id {accepted['id']!r}")
