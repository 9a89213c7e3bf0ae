"""Crash consistency: SIGKILL the server mid-upload, mid-ingest and mid-solve, then restart.

The whole process group is killed at once (server and job workers), as a container kill or
an OOM-killed host would do. After a restart on the same data directory:

* everything acknowledged before the kill reads back identical (datasets, models, the report
  bytes and the CSV table), and the artifact files on disk are byte for byte the ones that
  were there before the interrupted request began: no partial artifact is left or visible;
* an interrupted job (ingest or solve) is reported as failed, with an error saying it was
  interrupted by a restart (the service's documented choice: interrupted jobs are failed,
  not re-queued); its resource is failed too (a policy answers 409 with that reason), and an
  acknowledged upload whose parse was interrupted keeps its source file byte for byte;
* new work succeeds.
"""

from __future__ import annotations

import hashlib
import io
import json
import shutil
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from tests.service._server import REPO_ROOT, Server, running_server, start_server

EXAMPLES = REPO_ROOT / "examples"
WAIT_S = 60.0
# The SQLite files, and the server's lock file (it holds the pid of the server that runs).
SQLITE_FILES = {"sigmaq.sqlite3", "sigmaq.sqlite3-wal", "sigmaq.sqlite3-shm", ".lock"}
# A 40 × 40 grid with 3 actions: the full-matrix solve runs for ~3 s on this machine and
# reports its first iteration after ~0.4 s, so it is surely running when the test kills it
# (the test waits for a reported iteration before killing). On 20 × 20 it came to finish
# in 0.1 s, before the test saw it running; 30 × 30 left a window of only 0.6 s.
SLOW_GRID = {
    "dims": [
        {"name": "x", "kind": "uniform", "bins": 40, "low": 0.0, "high": 1.0},
        {"name": "y", "kind": "uniform", "bins": 40, "low": 0.0, "high": 1.0},
    ]
}
SLOW_LOG = {
    "format": "csv",
    "layout": "timeseries",
    "state": ["x", "y"],
    "action": "a",
    "reward": "r",
    "episode": "episode",
}
ESTIMATOR = {"transitions": {"kind": "dirichlet", "alpha": 1.0}, "rewards": {"kind": "mean"}}


def synthetic_csv(episodes: int = 200, steps: int = 100, seed: int = 0) -> bytes:
    """A 2-D random walk steered by 3 actions, reward −distance² from the centre (~0.6 MB)."""
    rng = np.random.default_rng(seed)
    lines = ["episode,x,y,a,r"]
    for episode in range(episodes):
        x, y = rng.uniform(0.0, 1.0, 2)
        for _ in range(steps):
            a = int(rng.integers(0, 3))
            r = -((x - 0.5) ** 2) - (y - 0.5) ** 2 + 0.1 * rng.normal()
            lines.append(f"{episode},{x:.5f},{y:.5f},{a},{r:.5f}")
            x = min(1.0, max(0.0, x + 0.05 * (a - 1) + 0.03 * rng.normal()))
            y = min(1.0, max(0.0, y + 0.03 * rng.normal()))
    return ("\n".join(lines) + "\n").encode()


def artifacts(data_dir: Path) -> dict[str, str]:
    """Every file under the data dir but the SQLite files: relative path → SHA-256."""
    return {
        str(path.relative_to(data_dir)): hashlib.sha256(path.read_bytes()).hexdigest()
        for path in sorted(data_dir.rglob("*"))
        if path.is_file() and path.name not in SQLITE_FILES
    }


def until(condition: Any, what: str, timeout: float = WAIT_S) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


def wait_job(client: httpx.Client, job_id: str) -> dict[str, Any]:
    def ended() -> dict[str, Any] | None:
        job: dict[str, Any] = client.get(f"/v1/jobs/{job_id}").json()
        return None if job["status"] in ("queued", "running") else job

    job: dict[str, Any] = until(ended, f"job {job_id} to end")
    return job


def upload(client: httpx.Client, data: bytes, log_spec: dict[str, Any]) -> dict[str, Any]:
    response = client.post(
        "/v1/datasets",
        files={"file": ("log.csv", data, "text/csv")},
        data={"spec": json.dumps(log_spec)},
    )
    assert response.status_code == 201, response.text
    body: dict[str, Any] = response.json()
    return body


def fit(client: httpx.Client, dataset_id: str, grid: dict[str, Any], estimator: Any) -> str:
    response = client.post(
        "/v1/models", json={"dataset_id": dataset_id, "grid": grid, "estimator": estimator}
    )
    assert response.status_code == 201, response.text
    model_id: str = response.json()["id"]
    return model_id


def post_solve(client: httpx.Client, model_id: str, **solve: Any) -> dict[str, Any]:
    response = client.post("/v1/policies", json={"model_id": model_id, **solve})
    assert response.status_code == 202, response.text
    accepted: dict[str, Any] = response.json()
    return accepted


def acknowledged_work(client: httpx.Client) -> dict[str, Any]:
    """Upload, fit and solve Table 1; return every id and what the API showed for them."""
    spec = json.loads((EXAMPLES / "table1.json").read_text())
    dataset = upload(client, (EXAMPLES / "table1.csv").read_bytes(), spec["log"])
    model_id = fit(client, dataset["id"], spec["grid"], spec["estimator"])
    accepted = post_solve(client, model_id, **spec["solve"])
    assert wait_job(client, accepted["job_id"])["status"] == "succeeded"
    return {**snapshot(client, dataset["id"], model_id, accepted["id"]), "spec": spec}


def snapshot(
    client: httpx.Client, dataset_id: str, model_id: str, policy_id: str
) -> dict[str, Any]:
    def get(path: str, **params: str) -> httpx.Response:
        response = client.get(path, params=params)
        assert response.status_code == 200, f"{path}: {response.text}"
        return response

    return {
        "ids": (dataset_id, model_id, policy_id),
        "dataset": get(f"/v1/datasets/{dataset_id}").json(),
        "model": get(f"/v1/models/{model_id}").json(),
        "report": get(f"/v1/policies/{policy_id}").content,
        "csv": get(f"/v1/policies/{policy_id}/table", format="csv").content,
    }


def assert_intact(client: httpx.Client, before: dict[str, Any]) -> None:
    after = snapshot(client, *before["ids"])
    for key in ("dataset", "model", "report", "csv"):
        assert after[key] == before[key], key


@pytest.fixture(scope="module")
def golden(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """A data dir holding acknowledged work (Table 1 uploaded, fitted, solved), and what the
    API showed for it. The server that made it was stopped cleanly; each test runs on a copy.
    """
    root = tmp_path_factory.mktemp("golden")
    log = root / "server.log"
    with running_server(root / "data", log_path=log, env=_env(root)) as srv, srv.client() as c:
        before = acknowledged_work(c)
    return root / "data", before


@pytest.fixture
def data_dir(tmp_path: Path, golden: tuple[Path, dict[str, Any]]) -> Path:
    shutil.copytree(golden[0], tmp_path / "data")
    return tmp_path / "data"


@pytest.fixture
def before(golden: tuple[Path, dict[str, Any]]) -> dict[str, Any]:
    return golden[1]


@pytest.fixture
def server(tmp_path: Path, data_dir: Path) -> Iterator[Server]:
    with running_server(data_dir, log_path=tmp_path / "server.log", env=_env(tmp_path)) as srv:
        yield srv


def _env(tmp_path: Path) -> dict[str, str]:
    # Own TMPDIR: anything the server spools outside its data dir is visible to the test too.
    tmp = tmp_path / "tmp"
    tmp.mkdir(exist_ok=True)
    return {"SIGMAQ_WORKERS": "1", "TMPDIR": str(tmp)}


def restart(tmp_path: Path, data_dir: Path) -> Server:
    return start_server(data_dir, log_path=tmp_path / "server.log", env=_env(tmp_path))


def test_a_kill_during_an_upload_keeps_what_was_acknowledged_and_leaves_no_partial_dataset(
    tmp_path: Path, data_dir: Path, server: Server, before: dict[str, Any]
) -> None:
    with server.client() as client:
        assert_intact(client, before)
    files_before = artifacts(data_dir)

    # A large body streamed slowly: 65 kB every 10 ms for 195 MB, far longer than the test waits.
    stop = threading.Event()
    boundary = "crash-test-boundary"
    log_spec = json.dumps(before["spec"]["log"])

    def body() -> Iterator[bytes]:
        yield (
            f'--{boundary}\r\nContent-Disposition: form-data; name="spec"\r\n\r\n'
            f"{log_spec}\r\n--{boundary}\r\n"
            'Content-Disposition: form-data; name="file"; filename="big.csv"\r\n'
            "Content-Type: text/csv\r\n\r\ns,a,r,s_next\r\n"
        ).encode()
        row = b"1,1,1.0,2\n" * 6_500
        for _ in range(3_000):
            if stop.is_set():
                return
            yield row
            time.sleep(0.01)

    outcome: list[BaseException | httpx.Response] = []

    def send() -> None:
        try:
            with server.client(timeout=60.0) as client:
                outcome.append(
                    client.post(
                        "/v1/datasets",
                        content=body(),
                        headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
                    )
                )
        except httpx.HTTPError as err:
            outcome.append(err)

    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    try:
        # The server is writing the upload: a new file under the data dir holds > 256 KiB.
        def partial_upload() -> bool:
            sizes = artifacts_sizes(data_dir)
            return any(size > 256 * 1024 for p, size in sizes.items() if p not in files_before)

        until(partial_upload, "the upload to reach the data dir")
        server.kill()
    finally:
        stop.set()
        sender.join(timeout=WAIT_S)
    assert not sender.is_alive()
    assert len(outcome) == 1
    assert isinstance(outcome[0], httpx.HTTPError), "the killed upload was answered"

    restarted = restart(tmp_path, data_dir)
    try:
        assert artifacts(data_dir) == files_before
        assert list((tmp_path / "tmp").iterdir()) == []
        with restarted.client() as client:
            assert_intact(client, before)
            listed = client.get("/v1/datasets").json()
            assert [d["id"] for d in listed["data"]] == [before["ids"][0]]
            assert listed["count"] == 1
            # New work on the restarted server: another upload and fit (the solve test
            # runs a new solve after its restart).
            spec = before["spec"]
            dataset = upload(client, (EXAMPLES / "table1.csv").read_bytes(), spec["log"])
            assert dataset["summary"] == before["dataset"]["summary"]
            model_id = fit(client, dataset["id"], spec["grid"], spec["estimator"])
            model = client.get(f"/v1/models/{model_id}").json()
            assert model["summary"] == before["model"]["summary"]
    finally:
        restarted.stop()


def artifacts_sizes(data_dir: Path) -> dict[str, int]:
    """Every file under the data dir but the SQLite files: relative path → size in bytes."""
    sizes = {}
    for path in data_dir.rglob("*"):
        try:
            if path.is_file() and path.name not in SQLITE_FILES:
                sizes[str(path.relative_to(data_dir))] = path.stat().st_size
        except FileNotFoundError:  # renamed or removed while listing
            continue
    return sizes


def test_a_kill_during_a_solve_fails_the_job_as_interrupted_and_keeps_earlier_reports(
    tmp_path: Path, data_dir: Path, server: Server, before: dict[str, Any]
) -> None:
    with server.client() as client:
        slow_dataset = upload(client, synthetic_csv(), SLOW_LOG)
        slow_model = fit(client, slow_dataset["id"], SLOW_GRID, ESTIMATOR)
        files_before = artifacts(data_dir)
        accepted = post_solve(
            client, slow_model, xi=1.0, gamma=0.99, method="full", objective="certain-optimal"
        )

        def iterating() -> bool:
            job = client.get(f"/v1/jobs/{accepted['job_id']}").json()
            assert job["status"] in ("queued", "running"), job
            return job["status"] == "running" and (job["iteration"] or 0) >= 1

        until(iterating, "the solve to report an iteration")
    server.kill()

    restarted = restart(tmp_path, data_dir)
    try:
        assert artifacts(data_dir) == files_before
        with restarted.client() as client:
            assert_intact(client, before)
            listed = client.get("/v1/datasets").json()["data"]
            assert [d["id"] for d in listed] == [before["ids"][0], slow_dataset["id"]]
            job = client.get(f"/v1/jobs/{accepted['job_id']}").json()
            assert job["status"] == "failed"
            assert "interrupted by a restart" in job["error"]["detail"]
            status = client.get(f"/v1/policies/{accepted['id']}/status").json()
            assert status["status"] == "failed"
            response = client.get(f"/v1/policies/{accepted['id']}")
            assert response.status_code == 409
            assert response.headers["content-type"].startswith("application/problem+json")
            assert "interrupted by a restart" in response.json()["detail"]
            # The slow model itself was acknowledged and is still usable: a quick solve works.
            quick = post_solve(client, slow_model, xi=0.0, gamma=0.9, method="diagonal")
            assert wait_job(client, quick["job_id"])["status"] == "succeeded"
            report = client.get(f"/v1/policies/{quick['id']}").json()
            cells = report["solutions"][0]["cells"]
            assert len(cells) == 1600
            assert all(abs(sum(c["probs"]) - 1.0) < 1e-9 for c in cells)
    finally:
        restarted.stop()


def test_the_synthetic_log_is_what_the_slow_solve_expects() -> None:
    text = synthetic_csv().decode()
    rows = list(io.StringIO(text))
    assert rows[0].strip() == "episode,x,y,a,r"
    assert len(rows) == 1 + 200 * 100
    values = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)
    assert values[:, 1:3].min() >= 0.0
    assert values[:, 1:3].max() <= 1.0
    assert set(np.unique(values[:, 3])) == {0.0, 1.0, 2.0}


def test_a_kill_during_an_ingest_job_keeps_the_upload_and_fails_the_dataset_as_interrupted(
    tmp_path: Path, data_dir: Path, server: Server, before: dict[str, Any]
) -> None:
    spec = before["spec"]
    # 3 million rows (30 MB): above the inline limit (SIGMAQ_INLINE_BYTES, 8 MiB by default),
    # so the parse runs as a job, chunk by chunk, writing the Parquet table as it goes.
    body = b"s,a,r,s_next\n" + b"1,1,1.0,2\n" * 3_000_000
    with server.client() as client:
        files_before = artifacts(data_dir)
        response = client.post(
            "/v1/datasets",
            files={"file": ("big.csv", body, "text/csv")},
            data={"spec": json.dumps(spec["log"])},
        )
        assert response.status_code == 202, response.text
        accepted = response.json()

        def parsing() -> bool:
            job = client.get(f"/v1/jobs/{accepted['job_id']}").json()
            assert job["status"] in ("queued", "running"), job
            return bool(job["status"] == "running" and job["progress"] > 0.0)

        until(parsing, "the ingest job to report progress")
    server.kill()

    restarted = restart(tmp_path, data_dir)
    try:
        # The upload was acknowledged (202) and is kept byte for byte; the table it was
        # being parsed into is not visible, whole or partial.
        source = f"datasets/{accepted['id']}/source"
        after = artifacts(data_dir)
        assert set(after) - set(files_before) == {source}
        assert after[source] == hashlib.sha256(body).hexdigest()
        assert {k: v for k, v in after.items() if k != source} == files_before
        with restarted.client() as client:
            assert_intact(client, before)
            job = client.get(f"/v1/jobs/{accepted['job_id']}").json()
            assert job["status"] == "failed"
            assert "interrupted by a restart" in job["error"]["detail"]
            dataset = client.get(f"/v1/datasets/{accepted['id']}").json()
            assert dataset["status"] == "failed"
            assert dataset["summary"] is None
            preview = client.get(f"/v1/datasets/{accepted['id']}/preview")
            assert preview.status_code == 409
    finally:
        restarted.stop()
