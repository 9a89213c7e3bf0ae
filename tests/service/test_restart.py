"""Start-up after a crash: interrupted jobs fail, leftovers go, acknowledged data stays."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient

from service.atomic import TEMP_PREFIX
from service.main import create_app
from service.store import Store, new_id
from tests.service.conftest import ESTIMATOR, GRID, chain_log, make_settings, upload, wait_job
from tests.service.stores import insert_queued_solve


def test_a_restart_fails_interrupted_jobs_and_keeps_acknowledged_work(tmp_path: Path) -> None:
    settings = make_settings(tmp_path)
    with TestClient(create_app(settings)) as client:
        ds = upload(client, chain_log(episodes=3, steps=10)).json()
        md = client.post(
            "/v1/models", json={"dataset_id": ds["id"], "grid": GRID, "estimator": ESTIMATOR}
        ).json()
        accepted = client.post(
            "/v1/policies", json={"model_id": md["id"], "gamma": 0.9, "xi": 1.0}
        ).json()
        assert wait_job(client, accepted["job_id"])["status"] == "succeeded"
        report = client.get(f"/v1/policies/{accepted['id']}").json()

    # What a crash mid-solve leaves: a running job, its policy processing, a temp file
    # half-written, and an artifact directory whose row was never committed.
    store = Store(settings.db_path)
    job = insert_queued_solve(
        store,
        parent_id=md["id"],
        request={"model_id": md["id"], "solve": {"xi": 1.0, "gamma": 0.9}},
    )
    assert store.start_job(job.id)
    partial = tmp_path / "policies" / job.target_id / f"{TEMP_PREFIX}abc-report.json"
    partial.parent.mkdir(parents=True)
    partial.write_text('{"spec": ')
    orphan = tmp_path / "models" / new_id("model")
    orphan.mkdir()
    (orphan / "arrays.npz").write_bytes(b"PK")

    with TestClient(create_app(settings)) as client:
        failed = client.get(f"/v1/jobs/{job.id}").json()
        assert failed["status"] == "failed"
        assert failed["error"]["detail"] == (
            "interrupted by a restart; resubmit the request to run it again"
        )
        assert failed["finished_at"] is not None
        status = client.get(f"/v1/policies/{job.target_id}/status").json()
        assert status["status"] == "failed"
        assert not partial.exists()
        assert not orphan.exists()
        assert client.get(f"/v1/policies/{accepted['id']}").json() == report
        assert client.get(f"/v1/datasets/{ds['id']}").json() == ds
        assert client.get(f"/v1/models/{md['id']}").json() == md
