"""A model without a grid and a policy without ξ or γ, through the API and the CLI."""

import json
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient

from core.report import Report
from service.cli import main
from service.report_html import render_report
from tests.service.conftest import LOG_SPEC, chain_log, upload, wait_job


def test_a_model_without_a_grid_gets_the_automatic_one_and_reports_its_edges(
    client: TestClient,
) -> None:
    dataset = upload(client, chain_log()).json()
    response = client.post("/v1/models", json={"dataset_id": dataset["id"]})
    assert response.status_code == 201, response.text
    model: dict[str, Any] = response.json()
    assert model["grid"] is None
    # 480 rows allow 24 cells; the chain's four states fit, so they are kept as values.
    assert model["summary"]["edges"] == {"x": [0.0, 1.0, 2.0, 3.0]}
    assert model["summary"]["cells"] == 4
    response = client.post("/v1/policies", json={"model_id": model["id"]})
    assert response.status_code == 202, response.text
    job = wait_job(client, response.json()["job_id"])
    assert job["status"] == "succeeded", job
    report = client.get(f"/v1/policies/{response.json()['id']}").json()
    assert [s["xi"] for s in report["solutions"]] == [0.0, 1.0, 2.0]
    assert report["spec"]["solve"]["gamma"] == 0.99
    assert report["spec"]["grid"]["dims"] == [
        {"name": "x", "kind": "discrete", "values": [0.0, 1.0, 2.0, 3.0]}
    ]
    assert report["dims"][0]["note"].startswith("automatic grid (at most 24 cells for 480 rows)")


def test_sigmaq_solve_needs_only_the_log_part_of_a_spec(tmp_path: Path) -> None:
    log, spec, out = tmp_path / "chain.csv", tmp_path / "spec.json", tmp_path / "r.json"
    log.write_text(chain_log(), encoding="utf-8")
    spec.write_text(json.dumps({"log": LOG_SPEC}), encoding="utf-8")
    assert main(["solve", str(log), "--spec", str(spec), "--out", str(out), "--quiet"]) == 0
    report = Report.model_validate_json(out.read_text(encoding="utf-8"))
    assert report.spec.grid is not None
    assert [d.kind for d in report.spec.grid.dims] == ["discrete"]
    assert report.dims[0].note.startswith("automatic grid")
    assert [s.xi for s in report.solutions] == [0.0, 1.0, 2.0]
    page = render_report(report, source=log.name)
    assert "The spec gave no grid: SigmaQ chose it automatically (x: automatic grid" in page
    # The resolved spec reproduces the run: fed back, it gives the same grid and figures.
    again = tmp_path / "again.json"
    spec.write_text(report.spec.model_dump_json(), encoding="utf-8")
    assert main(["solve", str(log), "--spec", str(spec), "--out", str(again), "--quiet"]) == 0
    second = Report.model_validate_json(again.read_text(encoding="utf-8"))
    assert second.spec == report.spec
    assert [s.improvement.expected for s in second.solutions] == [
        s.improvement.expected for s in report.solutions
    ]
