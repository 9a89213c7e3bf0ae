"""What a failed, cancelled or interrupted job leaves on disk (issue 12, item 12)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

import service.worker
from core.errors import SolverError
from service.job_context import WorkerContext
from service.main import create_app
from service.store import JobRow, ResourceRow, Store, new_id, utc_now
from tests.service.conftest import (
    ESTIMATOR,
    GRID,
    LOG_SPEC,
    chain_log,
    make_settings,
    upload,
    wait_job,
)


def _failed_ingest(tmp_path: Path, **overrides: Any) -> Path:
    """Upload a log lacking the reward column, parsed as a job (it fails); its directory."""
    settings = make_settings(tmp_path, inline_bytes=1, **overrides)
    broken = chain_log().replace("episode,t,x,a,r", "episode,t,x,a,reward")
    with TestClient(create_app(settings)) as client:
        accepted = upload(client, broken, LOG_SPEC)
        assert accepted.status_code == 202, accepted.text
        job = wait_job(client, accepted.json()["job_id"])
        assert job["status"] == "failed"
        assert job["error"]["status"] == 422
        dataset = client.get(f"/v1/datasets/{accepted.json()['id']}").json()
        assert dataset["status"] == "failed"
        assert "'r'" in dataset["error"]["detail"]
    return tmp_path / "datasets" / accepted.json()["id"]


def test_a_failed_ingest_leaves_its_row_and_error_but_not_the_upload(tmp_path: Path) -> None:
    assert not _failed_ingest(tmp_path).exists()


def test_keep_failed_uploads_keeps_only_the_upload_for_diagnosis(tmp_path: Path) -> None:
    directory = _failed_ingest(tmp_path, keep_failed_uploads=True)
    assert sorted(p.name for p in directory.iterdir()) == ["source"]
    assert "episode,t,x,a,reward" in (directory / "source").read_text()


def _solvable(client: TestClient) -> str:
    ds = upload(client, chain_log(episodes=3, steps=10)).json()
    body = {"dataset_id": ds["id"], "grid": GRID, "estimator": ESTIMATOR}
    model_id: str = client.post("/v1/models", json=body).json()["id"]
    return model_id


@pytest.mark.parametrize("how", ["failed", "cancelled"])
def test_a_solve_that_wrote_its_report_and_then_failed_leaves_no_report(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, how: str
) -> None:
    def late_failure(context: WorkerContext, kind: str, target_id: str, _: Any) -> None:
        report = context.data_dir / "policies" / target_id / "report.json"
        report.parent.mkdir(parents=True, exist_ok=True)
        report.write_text('{"complete": true}')
        if how == "cancelled":
            raise service.worker.JobCancelled
        msg = "a failure after the report was written"
        raise SolverError(msg)

    with TestClient(create_app(make_settings(tmp_path))) as client:
        model_id = _solvable(client)
        monkeypatch.setattr(service.worker, "run_task", late_failure)
        accepted = client.post(
            "/v1/policies", json={"model_id": model_id, "gamma": 0.9, "xi": 1.0}
        ).json()
        assert wait_job(client, accepted["job_id"])["status"] == how
        assert client.get(f"/v1/policies/{accepted['id']}/status").json()["status"] in (
            "failed",
            "cancelled",
        )
    assert not (tmp_path / "policies" / accepted["id"]).exists()


def test_a_restart_removes_an_interrupted_solve_s_report_but_keeps_an_upload(
    tmp_path: Path,
) -> None:
    settings = make_settings(tmp_path)
    with TestClient(create_app(settings)) as client:
        model_id = _solvable(client)
    store = Store(settings.db_path)
    interrupted = {}
    for kind, job_kind, name in (
        ("policy", "solve", "report.json"),
        ("dataset", "ingest", "source"),
    ):
        job = JobRow(
            id=new_id("job"),
            kind=job_kind,
            target_id=new_id(kind),  # type: ignore[arg-type]
            created_at=utc_now(),
            status="queued",
        )
        store.insert(
            ResourceRow(
                id=job.target_id,
                kind=kind,  # type: ignore[arg-type]
                created_at=utc_now(),
                status="processing",
                parent_id=model_id if kind == "policy" else None,
                job_id=job.id,
                request={},
            ),
            job,
        )
        assert store.start_job(job.id)
        plural = "policies" if kind == "policy" else "datasets"
        artifact = tmp_path / plural / job.target_id / name
        artifact.parent.mkdir(parents=True)
        artifact.write_text("written before the crash")
        interrupted[kind] = artifact
    with TestClient(create_app(settings)):
        pass
    assert not interrupted["policy"].parent.exists()
    assert interrupted["dataset"].read_text() == "written before the crash"
