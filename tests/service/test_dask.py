"""Jobs and ξ sweeps on a Dask cluster: a LocalCluster of two worker processes.

The end-to-end API flow with SIGMAQ_EXECUTOR=dask, cancellation of a running solve, a worker
killed mid-solve, and the distributed sweep (service and ``sigmaq solve --scheduler``) giving
exactly the sequential sweep's report.
"""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import dask
import numpy as np
import pytest
from distributed import Client, LocalCluster, get_task_stream
from fastapi.testclient import TestClient

from core.errors import LogReadError
from core.fitted import fit_model
from core.pipeline import solve_model
from core.spec import parse_spec
from service.cli import main
from service.dask_sweep import DaskSweep
from service.dask_worker import WORKER_CONFIG, limit_ingest_here
from service.ingest_limits import ingest_limits
from service.main import create_app
from tests.service.conftest import (
    ESTIMATOR,
    GRID,
    LOG_SPEC,
    chain_log,
    make_settings,
    upload,
    wait_job,
)

SIDE = 14
"""The slow model's grid is SIDE × SIDE cells: a full-matrix solve there takes seconds."""


@pytest.fixture(scope="module")
def cluster() -> Iterator[LocalCluster]:
    with (
        dask.config.set(WORKER_CONFIG),
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as local,
    ):
        yield local


def _trim_threshold() -> str | None:
    return os.environ.get("MALLOC_TRIM_THRESHOLD_")


def test_worker_config_keeps_dask_malloc_trim_out_of_workers(dask_client: Client) -> None:
    # Dask's default would set it (65536) and with it freeze glibc's mmap threshold.
    assert set(dask_client.run(_trim_threshold).values()) == {None}


@pytest.fixture(scope="module")
def dask_client(cluster: LocalCluster) -> Iterator[Client]:
    with Client(cluster) as client:
        yield client


@pytest.fixture
def api(cluster: LocalCluster, tmp_path: Path) -> Iterator[TestClient]:
    settings = make_settings(
        tmp_path,
        executor="dask",
        dask_scheduler=cluster.scheduler_address,
        inline_bytes=1,
        inline_rows=1,
    )
    with TestClient(create_app(settings)) as client:
        yield client


def _grid_log(side: int = SIDE, rows: int = 6000, seed: int = 3) -> str:
    """Transitions of a side × side grid world under random actions, as CSV text.

    Actions 0..3 move up, down, right, left w.p. 0.7 (else a random neighbour or stay); the
    reward is 1 at the far corner, plus noise.
    """
    rng = np.random.default_rng(seed)
    x, y = rng.integers(0, side, rows), rng.integers(0, side, rows)
    a = rng.integers(0, 4, rows)
    moves = np.array([[0, 1], [0, -1], [1, 0], [-1, 0], [0, 0]])
    pick = np.where(rng.random(rows) < 0.7, a, rng.integers(0, 5, rows))
    nx = np.clip(x + moves[pick, 0], 0, side - 1)
    ny = np.clip(y + moves[pick, 1], 0, side - 1)
    r = ((nx == side - 1) & (ny == side - 1)) + 0.1 * rng.standard_normal(rows)
    lines = ["x,y,a,nx,ny,r"]
    lines += [
        f"{p},{q},{u},{v},{w},{z:.6f}" for p, q, u, v, w, z in zip(x, y, a, nx, ny, r, strict=True)
    ]
    return "\n".join(lines) + "\n"


_GRID_SPEC: dict[str, Any] = {
    "log": {
        "format": "csv",
        "layout": "transitions",
        "state": ["x", "y"],
        "next_state": ["nx", "ny"],
        "action": "a",
        "reward": "r",
    },
    "grid": {
        "dims": [
            {"name": "x", "kind": "discrete", "values": list(range(SIDE))},
            {"name": "y", "kind": "discrete", "values": list(range(SIDE))},
        ]
    },
    "estimator": {"transitions": {"kind": "dirichlet", "alpha": 0.1}},
    "solve": {"objective": "certain-optimal", "gamma": 0.99, "method": "full", "xi": 1.0},
}


def _slow_policy(client: TestClient) -> dict[str, Any]:
    """A running-for-seconds sweep of the grid world, submitted as a job."""
    ds = upload(client, _grid_log(), _GRID_SPEC["log"]).json()
    assert wait_job(client, ds["job_id"], 60)["status"] == "succeeded"
    body = {"dataset_id": ds["id"], "grid": _GRID_SPEC["grid"]}
    md = client.post("/v1/models", json=body | {"estimator": _GRID_SPEC["estimator"]}).json()
    assert wait_job(client, md["job_id"], 60)["status"] == "succeeded"
    solve = _GRID_SPEC["solve"] | {"xi": [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]}
    accepted = client.post("/v1/policies", json={"model_id": md["id"]} | solve)
    assert accepted.status_code == 202, accepted.text
    policy: dict[str, Any] = accepted.json()
    return policy


def _wait_running(client: TestClient, job_id: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while client.get(f"/v1/jobs/{job_id}").json()["status"] != "running":
        assert time.monotonic() < deadline, f"job {job_id} never started"
        time.sleep(0.02)


def test_upload_fit_solve_and_act_run_as_tasks_on_the_cluster(
    api: TestClient, dask_client: Client
) -> None:
    with get_task_stream(dask_client) as stream:
        ds = upload(api, chain_log()).json()
        assert wait_job(api, ds["job_id"], 60)["status"] == "succeeded"
        body = {"dataset_id": ds["id"], "grid": GRID, "estimator": ESTIMATOR}
        md = api.post("/v1/models", json=body).json()
        assert wait_job(api, md["job_id"], 60)["status"] == "succeeded"
        solve = {"gamma": 0.9, "xi": [0.0, 1.0, 2.0], "objective": "certain-optimal"}
        pol = api.post("/v1/policies", json={"model_id": md["id"]} | solve).json()
        job = wait_job(api, pol["job_id"], 60)
    assert (job["status"], job["progress"]) == ("succeeded", 1.0), job
    keys = [task["key"] for task in stream.data]
    for job_id in (ds["job_id"], md["job_id"], pol["job_id"]):
        assert f"sigmaq-job-{job_id}" in keys
    # The sweep's three solves ran as tasks of their own.
    assert sum(str(key).startswith("solve_xi-") for key in keys) == 3
    report = api.get(f"/v1/policies/{pol['id']}").json()
    assert [s["xi"] for s in report["solutions"]] == [0.0, 1.0, 2.0]
    # The executor observes each ended job in /metrics, as the local pool does.
    line = 'sigmaq_job_duration_seconds_count{kind="solve",status="succeeded"} 1.0'
    deadline = time.monotonic() + 10.0
    while line not in api.get("/metrics").text and time.monotonic() < deadline:
        time.sleep(0.05)
    assert line in api.get("/metrics").text
    acted = api.post(f"/v1/policies/{pol['id']}/act", json={"state": [3.0], "xi": 1.0})
    assert acted.status_code == 200, acted.text
    assert acted.json()["data"][0]["q_u"] == report["solutions"][1]["cells"][3]["q_u"]


def test_cancelling_a_running_solve_on_the_cluster_stops_it(api: TestClient) -> None:
    policy = _slow_policy(api)
    _wait_running(api, policy["job_id"])
    assert api.delete(f"/v1/jobs/{policy['job_id']}").status_code == 202
    job = wait_job(api, policy["job_id"], 60)
    assert job["status"] == "cancelled", job
    assert job["error"]["type"].endswith("job-cancelled")
    assert api.get(f"/v1/policies/{policy['id']}/status").json()["status"] == "failed"


def test_a_worker_killed_mid_solve_fails_the_job_with_the_reason(
    api: TestClient, dask_client: Client
) -> None:
    policy = _slow_policy(api)
    _wait_running(api, policy["job_id"])
    key = f"sigmaq-job-{policy['job_id']}"
    pids = dask_client.run(os.getpid)
    holder = next(w for w, keys in dask_client.processing().items() if key in keys)
    os.kill(pids[holder], signal.SIGKILL)
    job = wait_job(api, policy["job_id"], 60)
    assert job["status"] == "failed", job
    assert job["error"]["type"].endswith("worker-died")
    assert "Dask worker" in job["error"]["detail"]
    assert api.get(f"/v1/policies/{policy['id']}/status").json()["status"] == "failed"
    dask_client.wait_for_workers(2, timeout=60)  # the nanny restarts it for the next tests


def test_an_ingest_on_a_worker_keeps_its_memory_limit(dask_client: Client) -> None:
    def parse_under_budget(budget: int, size: int) -> str:
        # What run_dask_job does first, then an ingest's limits around an allocation.
        limit_ingest_here()
        try:
            with ingest_limits(budget, None, file="the uploaded log"):
                block = bytearray(size)
                block[-1] = 1
        except LogReadError as err:
            return err.message
        return "allocated"

    mib = 1024 * 1024
    future = dask_client.submit(parse_under_budget, 64 * mib, 512 * mib, pure=False)
    assert future.result(timeout=60) == (
        "Cannot read the uploaded log: parsing it needs more memory than the ingest limit of "
        "64 MiB per worker (SIGMAQ_INGEST_MEMORY_BYTES)"
    )
    again = dask_client.submit(parse_under_budget, 1024 * mib, 512 * mib, pure=False)
    assert again.result(timeout=60) == "allocated"  # the limit was lifted after the parse


def _fitted_grid_world(tmp_path: Path) -> Any:
    log = tmp_path / "grid.csv"
    log.write_text(_grid_log(side=6, rows=1000))
    spec = parse_spec(_GRID_SPEC | {"grid": {"dims": [
        {"name": "x", "kind": "discrete", "values": list(range(6))},
        {"name": "y", "kind": "discrete", "values": list(range(6))},
    ]}})  # fmt: skip
    from core.logs import read_log

    model = fit_model(
        lambda: read_log(log, spec.log, chunk_rows=1000), spec.log, spec.grid, spec.estimator
    )
    return model, spec


def test_a_sweep_fanned_out_over_the_cluster_equals_the_sequential_sweep(
    dask_client: Client, tmp_path: Path
) -> None:
    model, spec = _fitted_grid_world(tmp_path)
    solve = spec.solve.model_copy(update={"xi": [0.5, 1.0, 2.0, 4.0], "gamma": 0.9})
    local = solve_model(model, solve)
    with get_task_stream(dask_client) as stream:
        distributed = solve_model(model, solve, sweep=DaskSweep(dask_client))
    assert sum(str(t["key"]).startswith("solve_xi-") for t in stream.data) == 5  # with ξ = 0
    assert distributed.model_dump_json() == local.model_dump_json()


def test_solve_with_scheduler_writes_the_local_report(
    cluster: LocalCluster, tmp_path: Path
) -> None:
    log, spec = tmp_path / "chain.csv", tmp_path / "spec.json"
    log.write_text(chain_log())
    grid = {"dims": [{"name": "x", "kind": "discrete", "values": [0, 1, 2, 3]}]}
    solve = {"objective": "certain-optimal", "gamma": 0.9, "xi": 1.0}
    spec.write_text(
        json.dumps({"log": LOG_SPEC, "grid": grid, "estimator": ESTIMATOR, "solve": solve})
    )
    args = ["solve", str(log), "--spec", str(spec), "--xi", "0.5", "1", "3", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "local.json")]) == 0
    remote = ["--out", str(tmp_path / "dask.json"), "--scheduler", cluster.scheduler_address]
    assert main([*args, *remote]) == 0
    local_text = (tmp_path / "local.json").read_text()
    assert json.loads(local_text)["solutions"][2]["xi"] == 3.0
    assert (tmp_path / "dask.json").read_text() == local_text


def test_calibrate_with_scheduler_prints_the_local_coverage(
    cluster: LocalCluster, capsys: pytest.CaptureFixture[str]
) -> None:
    examples = Path(__file__).resolve().parents[2] / "examples"
    args = ["calibrate", str(examples / "table1.csv"), "--spec", str(examples / "table1.json")]
    args += ["--samples", "200", "--xi", "0", "1", "2", "--quiet"]
    assert main(args) == 0
    local = capsys.readouterr().out
    assert main([*args, "--scheduler", cluster.scheduler_address]) == 0
    assert capsys.readouterr().out == local
    assert [c["xi"] for c in json.loads(local)["coverage"]] == [0, 1, 2]
