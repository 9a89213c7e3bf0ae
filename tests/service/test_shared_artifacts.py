"""Artifacts in another place than the data directory (``SIGMAQ_ARTIFACTS_URL``).

The whole flow (upload → fit → solve → policy table → act → delete) runs through a real
``sigmaq serve`` whose jobs run in its worker processes, with the artifacts on S3 (moto's
S3 server, a real object-store protocol without rename) or on a ``file://`` folder elsewhere.
A failed commit between publishing an artifact and committing the row leaves nothing a
reader sees, and nothing that outlives the failure or the restart.
"""

from __future__ import annotations

import io
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pyarrow.parquet as pq
import pytest
from fastapi.testclient import TestClient

from service.artifact_store import ArtifactStore
from service.atomic import TEMP_PREFIX
from service.main import create_app
from service.store import Store, new_id
from tests.service._server import running_server
from tests.service.conftest import (
    ESTIMATOR,
    GAMMA,
    GRID,
    LOG_SPEC,
    N_STATES,
    chain_log,
    make_settings,
    upload,
    value_iteration,
    wait_job,
)
from tests.service.object_store import new_bucket, s3_server

LOG = chain_log(episodes=6, steps=30)
JOB_TIMEOUT_S = 120.0


@pytest.fixture(scope="module")
def s3_env() -> Iterator[dict[str, str]]:
    with s3_server() as env:
        yield env


def _job(client: httpx.Client, job_id: str) -> dict[str, Any]:
    deadline = time.monotonic() + JOB_TIMEOUT_S
    while True:
        job: dict[str, Any] = client.get(f"/v1/jobs/{job_id}").json()
        if job["status"] not in ("queued", "running"):
            assert job["status"] == "succeeded", job
            return job
        assert time.monotonic() < deadline, job
        time.sleep(0.05)


def _keys(artifacts: ArtifactStore) -> set[str]:
    root = artifacts.root + "/"
    artifacts.fs.invalidate_cache()
    found = artifacts.fs.find(artifacts.root) if artifacts.fs.exists(artifacts.root) else []
    return {path.removeprefix(root) for path in found}


@pytest.mark.timeout(600)
@pytest.mark.parametrize("where", ["s3", "file"])
def test_the_whole_flow_keeps_its_artifacts_in_the_store(
    where: str, tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    env = {"SIGMAQ_WORKERS": "1", "SIGMAQ_INLINE_BYTES": "0", "SIGMAQ_INLINE_ROWS": "0"}
    if where == "s3":
        env.update(request.getfixturevalue("s3_env"))
        url = f"s3://{new_bucket()}/sigmaq"
    else:
        url = f"file://{tmp_path}/shared"
    env["SIGMAQ_ARTIFACTS_URL"] = url
    data_dir = tmp_path / "data"
    artifacts = ArtifactStore(url, data_dir)
    with running_server(data_dir, log_path=tmp_path / "server.log", env=env) as server:
        client = server.client(timeout=60.0)
        # Every step is a job (inline limits 0), run by the server's worker processes.
        files = {"file": ("log.csv", LOG.encode(), "text/csv")}
        created = client.post("/v1/datasets", files=files, data={"spec": json.dumps(LOG_SPEC)})
        assert created.status_code == 202, created.text
        ds = created.json()["id"]
        _job(client, created.json()["job_id"])
        body = {"dataset_id": ds, "grid": GRID, "estimator": ESTIMATOR}
        created = client.post("/v1/models", json=body)
        assert created.status_code == 202, created.text
        md = created.json()["id"]
        _job(client, created.json()["job_id"])
        body = {
            "model_id": md,
            "gamma": GAMMA,
            "xi": 0.0,
            "objective": "certain-optimal",
            "policy": "deterministic",
        }
        created = client.post("/v1/policies", json=body)
        assert created.status_code == 202, created.text
        po = created.json()["id"]
        _job(client, created.json()["job_id"])

        expected = {
            f"datasets/{ds}/source",
            f"datasets/{ds}/table.parquet",
            f"models/{md}/arrays.npz",
            f"models/{md}/metadata.json",
            f"policies/{po}/report.json",
        }
        assert _keys(artifacts) == expected
        assert artifacts.read_bytes(f"datasets/{ds}/source") == LOG.encode()
        # The data directory holds no artifact of its own (a remote store's cache aside).
        for kind in ("datasets", "models", "policies"):
            assert not (data_dir / kind).exists()

        table = client.get(f"/v1/policies/{po}/table").json()
        q = np.array([row["q"] for row in table["data"]])
        np.testing.assert_allclose(q, value_iteration(LOG, GAMMA), rtol=1e-6, atol=1e-8)
        acted = client.post(f"/v1/policies/{po}/act", json={"states": [[x] for x in range(4)]})
        assert acted.status_code == 200, acted.text
        # Moving right (action 1) reaches the rewarding state 3 from anywhere.
        assert [r["action"] for r in acted.json()["data"]] == [1] * N_STATES
        download = client.get(f"/v1/datasets/{ds}/table", params={"format": "parquet"})
        assert download.content == artifacts.read_bytes(f"datasets/{ds}/table.parquet")
        assert pq.read_table(io.BytesIO(download.content)).num_rows == len(LOG.splitlines()) - 1

        deleted = client.delete(f"/v1/datasets/{ds}", params={"cascade": "true"})
        assert deleted.status_code == 204, deleted.text
        assert _keys(artifacts) == set()
        cached = data_dir / "cache"
        assert not cached.exists() or not [p for p in cached.rglob("*") if p.is_file()]
        client.close()


def test_a_failed_row_commit_leaves_only_an_orphan_that_the_restart_removes(
    s3_env: dict[str, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = make_settings(tmp_path / "data", artifacts_url=f"s3://{new_bucket()}/sigmaq")
    artifacts = settings.artifacts
    with TestClient(create_app(settings)) as client:
        ds = upload(client, LOG).json()
        md = client.post(
            "/v1/models", json={"dataset_id": ds["id"], "grid": GRID, "estimator": ESTIMATOR}
        ).json()
        committed = Store.complete_job

        def lost(self: Store, job_id: str, status: str, **kwargs: Any) -> bool:
            if status == "succeeded":
                raise RuntimeError("the database went away")
            return committed(self, job_id, status, **kwargs)  # type: ignore[arg-type]

        # The solve publishes its report, then its row commit fails.
        monkeypatch.setattr(Store, "complete_job", lost)
        accepted = client.post(
            "/v1/policies", json={"model_id": md["id"], "gamma": GAMMA, "xi": 1.0}
        ).json()
        report_key = f"policies/{accepted['id']}/report.json"
        job = wait_job(client, accepted["job_id"], timeout=60.0)
        # Never ready: the row is the commit marker, so the published report is not served.
        assert job["status"] == "failed"
        assert client.get(f"/v1/policies/{accepted['id']}").status_code == 409
        # The executor took the worker for dead and removes what it had published (after
        # the row says "failed", so a reader never finds a ready row without its artifacts).
        deadline = time.monotonic() + 30.0
        while artifacts.exists(report_key) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not artifacts.exists(report_key)
        monkeypatch.undo()

    # What a crash at the same point leaves (no executor to clean up): a published report
    # without a ready row, a temp key, and a model folder whose row was never inserted.
    store = Store(settings.db_path)
    orphan = f"models/{new_id('model')}/arrays.npz"
    artifacts.write_bytes(orphan, b"PK")
    artifacts.fs.pipe_file(f"{artifacts.root}/datasets/{ds['id']}/{TEMP_PREFIX}ab-table", b"P")
    assert artifacts.exists(orphan)
    with TestClient(create_app(settings)) as client:
        assert not artifacts.exists(orphan)
        assert artifacts.names(f"datasets/{ds['id']}") == ["source", "table.parquet"]
        assert client.get(f"/v1/models/{md['id']}").json() == md
        assert client.get(f"/v1/datasets/{ds['id']}/preview").status_code == 200
    failed = store.get("policy", accepted["id"])
    assert failed is not None
    assert failed.status == "failed"


@pytest.mark.timeout(600)
def test_jobs_on_a_dask_cluster_read_and_write_the_object_store(
    s3_env: dict[str, str], tmp_path: Path
) -> None:
    from distributed import LocalCluster

    url = f"s3://{new_bucket()}/sigmaq"
    # The workers are processes started now: they inherit the endpoint's AWS_* variables.
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as cluster:
        settings = make_settings(
            tmp_path / "data",
            executor="dask",
            dask_scheduler=cluster.scheduler_address,
            inline_bytes=1,
            inline_rows=1,
            artifacts_url=url,
        )
        with TestClient(create_app(settings)) as client:
            ds = upload(client, LOG).json()
            assert wait_job(client, ds["job_id"], 90)["status"] == "succeeded"
            body = {"dataset_id": ds["id"], "grid": GRID, "estimator": ESTIMATOR}
            md = client.post("/v1/models", json=body).json()
            assert wait_job(client, md["job_id"], 90)["status"] == "succeeded"
            body = {"model_id": md["id"], "gamma": GAMMA, "xi": 0.0}
            po = client.post("/v1/policies", json=body | {"objective": "certain-optimal"}).json()
            assert wait_job(client, po["job_id"], 90)["status"] == "succeeded"
            acted = client.post(f"/v1/policies/{po['id']}/act", json={"state": [0.0]})
            assert acted.json()["data"][0]["action"] == 1
    assert _keys(settings.artifacts) == {
        f"datasets/{ds['id']}/source",
        f"datasets/{ds['id']}/table.parquet",
        f"models/{md['id']}/arrays.npz",
        f"models/{md['id']}/metadata.json",
        f"policies/{po['id']}/report.json",
    }
