"""The paper's Table 1 example through a deployed service: upload → model → policy → table → act.

The same checks run against a ``docker run`` container and a ``docker compose`` service. The
expected policy is the paper's Table 1 row ξ = 1, and the suggested action is worked out here
from the returned probabilities, never taken from an earlier output of the service.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
JOB_TIMEOUT_S = 120.0
# Table 1 of the paper, row ξ = 1: π(1,a1), π(1,a2), π(2,a1), π(2,a2); reproducible to about
# 0.02 at γ = 0.975 (the same tolerance as tests/service/test_e2e.py).
TABLE1_XI1 = (0.61, 0.39, 0.78, 0.22)
TABLE1_TOL = 0.03
STATES = [[1.0], [2.0]]


@dataclass(frozen=True)
class Table1:
    """The ids the flow created and what the service answered at the end of it.

    Attributes:
        dataset_id: The uploaded Table 1 log.
        model_id: Its fitted model.
        policy_id: The solved policy at ξ = 1.
        table: The policy table's rows (JSON), one per cell.
        act: The ``act`` answers for ``STATES``.
    """

    dataset_id: str
    model_id: str
    policy_id: str
    table: list[dict[str, Any]]
    act: list[dict[str, Any]]


def _ok(response: httpx.Response, *codes: int) -> dict[str, Any]:
    assert response.status_code in (codes or (200,)), response.text
    body: dict[str, Any] = response.json()
    return body


def _wait_job(client: httpx.Client, job_id: str) -> None:
    deadline = time.monotonic() + JOB_TIMEOUT_S
    while True:
        job = _ok(client.get(f"/v1/jobs/{job_id}"))
        if job["status"] not in ("queued", "running"):
            assert job["status"] == "succeeded", job
            return
        if time.monotonic() > deadline:
            pytest.fail(f"job {job_id} still {job['status']} after {JOB_TIMEOUT_S} s: {job}")
        time.sleep(0.1)


def _created(client: httpx.Client, created: dict[str, Any], path: str) -> dict[str, Any]:
    if created.get("job_id") is not None:
        _wait_job(client, created["job_id"])
    return _ok(client.get(f"{path}/{created['id']}"))


def run_table1(client: httpx.Client, other: httpx.Client | None = None) -> Table1:
    """Upload the Table 1 log, fit, solve at ξ = 1 (polling the job), read the table and act.

    The upload, the reads and ``act`` go through ``client``; the fit and the solve through
    ``other`` when given (a second API node of the same deployment).
    """
    second = client if other is None else other
    spec = json.loads((EXAMPLES / "table1.json").read_text())
    log = EXAMPLES / "table1.csv"
    with log.open("rb") as fh:
        response = client.post(
            "/v1/datasets",
            files={"file": (log.name, fh, "text/csv")},
            data={"spec": json.dumps(spec["log"])},
        )
    dataset = _created(client, _ok(response, 201, 202), "/v1/datasets")
    assert dataset["summary"]["transitions"] == 10
    response = second.post(
        "/v1/models",
        json={"dataset_id": dataset["id"], "grid": spec["grid"], "estimator": spec["estimator"]},
    )
    model = _created(second, _ok(response, 201, 202), "/v1/models")
    assert (model["summary"]["cells"], model["summary"]["actions"]) == (2, 2)
    response = second.post("/v1/policies", json={"model_id": model["id"], **spec["solve"]})
    accepted = _ok(response, 202)
    _wait_job(second, accepted["job_id"])
    return read_table1(client, dataset["id"], model["id"], accepted["id"])


def read_table1(client: httpx.Client, dataset_id: str, model_id: str, policy_id: str) -> Table1:
    """Read the policy table and ``act`` on ``STATES``, checking both against Table 1."""
    assert _ok(client.get(f"/v1/datasets/{dataset_id}"))["status"] == "ready"
    assert _ok(client.get(f"/v1/models/{model_id}"))["status"] == "ready"
    rows = _ok(client.get(f"/v1/policies/{policy_id}/table"))["data"]
    rows = sorted(rows, key=lambda row: row["cell"])
    assert [row["xi"] for row in rows] == [1.0, 1.0]
    found = (*rows[0]["probs"], *rows[1]["probs"])
    assert found == pytest.approx(TABLE1_XI1, abs=TABLE1_TOL)
    acted = _ok(client.post(f"/v1/policies/{policy_id}/act", json={"states": STATES}))["data"]
    assert [result["state"] for result in acted] == STATES
    for result, row in zip(acted, rows, strict=True):
        assert result["cell"] == row["cell"]
        assert result["probs"] == pytest.approx(row["probs"], abs=1e-12)
        probs = result["probs"]
        # Highest π, lowest index on ties, worked out here.
        assert result["action"] == max(range(len(probs)), key=lambda a: (probs[a], -a))
    return Table1(dataset_id, model_id, policy_id, rows, acted)
