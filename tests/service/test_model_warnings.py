"""The model summary's warnings are the report's coverage warnings, word for word."""

from __future__ import annotations

import io

import pandas as pd
from fastapi.testclient import TestClient

from core.warning_codes import warning_message
from tests.service.conftest import ESTIMATOR, GAMMA, chain_log, upload, wait_job

# State 4 is on the grid but never in the log: one cell without data, bordering state 3.
_GRID = {"dims": [{"name": "x", "kind": "discrete", "values": [0, 1, 2, 3, 4]}]}


def test_the_model_summary_warns_with_the_reports_coverage_messages(client: TestClient) -> None:
    log = chain_log(episodes=3, steps=20)
    visited = pd.read_csv(io.StringIO(log))["x"].nunique()
    dataset = upload(client, log).json()
    response = client.post(
        "/v1/models", json={"dataset_id": dataset["id"], "grid": _GRID, "estimator": ESTIMATOR}
    )
    assert response.status_code == 201, response.text
    model = response.json()
    summary = model["summary"]
    untried = summary["coverage"]["pairs_untried"]
    assert summary["warnings"][0] == warning_message(
        "unvisited",
        f"{5 - visited} of 5 cells have no data and {untried} (cell, action) pairs were never "
        "tried in visited cells; 1 unvisited cells border the data",
    )
    accepted = client.post(
        "/v1/policies", json={"model_id": model["id"], "gamma": GAMMA, "xi": 0.0}
    ).json()
    assert wait_job(client, accepted["job_id"])["status"] == "succeeded"
    report = client.get(f"/v1/policies/{accepted['id']}").json()
    coverage = [w["message"] for w in report["warnings"] if w["code"] in ("unvisited", "clipped")]
    assert summary["warnings"] == coverage
