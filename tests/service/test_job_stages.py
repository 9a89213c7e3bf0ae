"""A job reports the stages of its work, in order, and its resource shows the current one."""

from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.main import create_app
from service.store import Store
from tests.service.conftest import chain_log, make_settings, upload, wait_job


@pytest.fixture
def seen(monkeypatch: pytest.MonkeyPatch) -> dict[str, list[str]]:
    """The stages each job reported, by job id (recorded at the store)."""
    stages: dict[str, list[str]] = {}
    original = Store.report_progress

    def record(self: Store, job_id: str, *args: Any, stage: str | None = None) -> bool:
        if stage is not None:
            stages.setdefault(job_id, []).append(stage)
        return original(self, job_id, *args, stage=stage)

    monkeypatch.setattr(Store, "report_progress", record)
    return stages


def _job(client: TestClient, response: Any) -> dict[str, Any]:
    assert response.status_code in (201, 202), response.text
    job = wait_job(client, response.json()["job_id"])
    assert job["status"] == "succeeded", job
    return job


def test_ingest_fit_and_solve_jobs_report_their_stages_in_order(
    tmp_path: Path, seen: dict[str, list[str]]
) -> None:
    settings = make_settings(tmp_path, inline_bytes=0, inline_rows=0)
    with TestClient(create_app(settings)) as client:
        ingest = _job(client, upload(client, chain_log()))
        assert seen[ingest["id"]] == ["read"]
        assert ingest["stage"] == "read"
        dataset_id = ingest["target_id"]
        # A quantile grid needs the data: a grid pass, then the counting pass.
        grid = {"dims": [{"name": "x", "kind": "quantile", "bins": 2}]}
        fit = _job(client, client.post("/v1/models", json={"dataset_id": dataset_id, "grid": grid}))
        assert seen[fit["id"]] == ["grid", "count"]
        model_id = fit["target_id"]
        body = {"model_id": model_id, "objective": "certain-optimal", "xi": [0, 1], "gamma": 0.9}
        solve = _job(client, client.post("/v1/policies", json=body))
        assert seen[solve["id"]] == [
            "fit",
            "solve ξ 1 of 2",
            "solve ξ 2 of 2",
            "evaluate",
            "check",
        ]
        assert solve["stage"] == "check"
        improve = _job(client, client.post("/v1/policies", json={"model_id": model_id}))
        # The improvement method chooses the whole default sweep (three ξ) at once.
        assert seen[improve["id"]] == ["fit", "solve ξ 1-3 of 3", "check", "evaluate"]
        assert client.get(f"/v1/jobs/{improve['id']}").json()["stage"] == "evaluate"
