"""examples/client.py: it waits as long as ``Retry-After`` says, and runs against a real server."""

from __future__ import annotations

import importlib.util
import io
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from email.utils import format_datetime
from types import ModuleType
from typing import Any

import httpx
import numpy as np
import pytest

from tests.service._server import REPO_ROOT, Server, running_server


def _load_client() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "sigmaq_example_client_retry", REPO_ROOT / "examples" / "client.py"
    )
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


CLIENT = _load_client()
# The paper's Table 1, row ξ = 1: π(1, a1) ≈ 0.61 and π(2, a1) ≈ 0.78.
PAPER_PI_A1 = [0.61, 0.78]
PAPER_ATOL = 0.03


def test_the_client_waits_as_long_as_each_answer_asks(monkeypatch: pytest.MonkeyPatch) -> None:
    # The job answers "running" twice, asking for 2 s and then 0 s, then "succeeded".
    answers = iter([("running", "2"), ("running", "0"), ("succeeded", None)])
    seen: list[str] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request.url.path)
        status, retry = next(answers)
        headers = {} if retry is None else {"Retry-After": retry}
        return httpx.Response(200, json={"id": "jb_1", "status": status}, headers=headers)

    slept: list[float] = []
    monkeypatch.setattr(CLIENT.time, "sleep", slept.append)
    accepted = httpx.Response(
        202, headers={"Location": "/v1/jobs/jb_1", "Retry-After": "3"}, json={"job_id": "jb_1"}
    )
    with httpx.Client(base_url="http://sigmaq.test", transport=httpx.MockTransport(handler)) as c:
        CLIENT.wait(c, accepted)
    assert slept == [3.0, 2.0, 0.0]
    assert seen == ["/v1/jobs/jb_1"] * 3


@pytest.mark.parametrize(
    ("header", "expected"),
    [
        (None, CLIENT.DEFAULT_PAUSE_S),
        ("4", 4.0),
        ("-5", 0.0),
        ("86400", CLIENT.LONGEST_PAUSE_S),
        ("soon", CLIENT.DEFAULT_PAUSE_S),
    ],
)
def test_retry_after_in_seconds_is_read_and_bounded(header: str | None, expected: float) -> None:
    headers = {} if header is None else {"Retry-After": header}
    assert CLIENT.pause(httpx.Response(202, headers=headers)) == expected


def test_retry_after_as_an_http_date_is_the_time_left() -> None:
    when = format_datetime(datetime.now(UTC) + timedelta(seconds=10), usegmt=True)
    assert CLIENT.pause(httpx.Response(409, headers={"Retry-After": when})) == pytest.approx(
        10.0, abs=1.5
    )


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    root = tmp_path_factory.mktemp("client")
    # Every upload and fit runs as a job too, so the client follows three 202 answers.
    env = {"SIGMAQ_INLINE_BYTES": "1", "SIGMAQ_INLINE_ROWS": "1", "SIGMAQ_WORKERS": "1"}
    with running_server(root / "data", log_path=root / "server.log", env=env) as srv:
        yield srv


def test_the_example_runs_against_a_real_server_through_jobs(server: Server) -> None:
    out = io.StringIO()
    with server.client() as client:
        report: dict[str, Any] = CLIENT.run(client, out)
        jobs = client.get("/v1/jobs", params={"status": "succeeded"}).json()
        left = [client.get(f"/v1/{r}").json()["count"] for r in ("datasets", "models", "policies")]
    assert sorted(j["kind"] for j in jobs["data"]) == ["fit", "ingest", "solve"], server.log()
    assert left == [0, 0, 0]
    (solution,) = report["solutions"]
    probs = np.array([cell["probs"] for cell in solution["cells"]])
    np.testing.assert_allclose(probs[:, 0], PAPER_PI_A1, atol=PAPER_ATOL)
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("guaranteed start value ")
    assert [line.split(":")[0] for line in lines[4:]] == ["state [1.0]", "state [2.0]"]
