"""The whole flow through the real app: upload → model → policy → report, table, act."""

from __future__ import annotations

import csv
import io
import itertools
import math
from typing import Any

import numpy as np
import pandas as pd
import pytest
from fastapi.testclient import TestClient
from scipy.stats import norm

from tests.service.conftest import (
    ESTIMATOR,
    GAMMA,
    GRID,
    LOG_SPEC,
    N_STATES,
    chain_log,
    upload,
    value_iteration,
    wait_job,
)

LOG = chain_log()


@pytest.fixture(scope="module")
def dataset(client: TestClient) -> dict[str, Any]:
    response = upload(client, LOG)
    assert response.status_code == 201, response.text
    body: dict[str, Any] = response.json()
    return body


@pytest.fixture(scope="module")
def model(client: TestClient, dataset: dict[str, Any]) -> dict[str, Any]:
    response = client.post(
        "/v1/models", json={"dataset_id": dataset["id"], "grid": GRID, "estimator": ESTIMATOR}
    )
    assert response.status_code == 201, response.text
    body: dict[str, Any] = response.json()
    return body


def _solve(client: TestClient, model_id: str, **solve: Any) -> str:
    # These flows check the paper's certain-optimal solve against value iteration; the
    # default objective "improvement" has its own tests.
    body = {"model_id": model_id, "gamma": GAMMA, "xi": 0.0, "objective": "certain-optimal"}
    body.update(solve)
    response = client.post("/v1/policies", json=body)
    assert response.status_code == 202, response.text
    accepted = response.json()
    assert accepted["status"] == "processing"
    job = wait_job(client, accepted["job_id"])
    assert job["status"] == "succeeded", job
    assert job["progress"] == 1.0
    policy_id: str = accepted["id"]
    return policy_id


def test_upload_returns_the_summary_of_the_log(dataset: dict[str, Any]) -> None:
    assert dataset["id"].startswith("ds_")
    assert dataset["status"] == "ready"
    assert dataset["job_id"] is None
    assert dataset["size_bytes"] == len(LOG.encode())
    summary = dataset["summary"]
    assert summary["rows"] == 12 * 40
    assert summary["episodes"] == 12
    assert summary["transitions"] == 12 * 39
    assert summary["time_range"] == {"start": 0.0, "end": 19.5}
    assert summary["columns"] == [
        "episode",
        "step",
        "time",
        "s.x",
        "action",
        "reward",
        "ns.x",
        "terminated",
        "truncated",
    ]
    assert "path" not in summary["stats"]


def test_the_dataset_is_listed_fetched_and_previewed(
    client: TestClient, dataset: dict[str, Any]
) -> None:
    assert client.get(f"/v1/datasets/{dataset['id']}").json() == dataset
    listed = client.get("/v1/datasets").json()
    assert dataset in listed["data"]
    preview = client.get(f"/v1/datasets/{dataset['id']}/preview", params={"rows": 3}).json()
    first = next(csv.DictReader(io.StringIO(LOG)))
    assert preview["count"] == 3
    assert preview["total_rows"] == 12 * 40
    row = dict(zip(preview["columns"], preview["rows"][0], strict=True))
    assert (row["episode"], row["step"], row["time"]) == (0, 0, 0.0)
    assert row["s.x"] == float(first["x"])
    assert row["reward"] == pytest.approx(float(first["r"]))


def test_the_model_reports_cells_edges_and_coverage(model: dict[str, Any]) -> None:
    assert model["id"].startswith("md_")
    summary = model["summary"]
    assert (summary["cells"], summary["actions"]) == (4, 2)
    assert summary["edges"] == {"x": [0.0, 1.0, 2.0, 3.0]}
    cov = summary["coverage"]
    assert cov["visited_cells"] == 4
    assert cov["transitions"] == 12 * 39
    assert sum(cov["per_action"]) == 12 * 39


def test_the_expectation_optimal_report_matches_plainvalue_iteration(
    client: TestClient, model: dict[str, Any]
) -> None:
    policy_id = _solve(client, model["id"], xi=0.0, policy="deterministic")
    report = client.get(f"/v1/policies/{policy_id}").json()
    (solution,) = report["solutions"]
    q = np.array([c["q"] for c in solution["cells"]])
    np.testing.assert_allclose(q, value_iteration(LOG, GAMMA), rtol=1e-6, atol=1e-8)
    assert [c["action"] for c in solution["cells"]] == [1, 1, 1, 1]
    assert report["spec"]["solve"]["gamma"] == GAMMA


def test_the_policy_table_is_json_and_csv_with_the_same_rows(
    client: TestClient, model: dict[str, Any]
) -> None:
    policy_id = _solve(client, model["id"], xi=1.0)
    report = client.get(f"/v1/policies/{policy_id}").json()
    table = client.get(f"/v1/policies/{policy_id}/table").json()
    assert table["count"] == N_STATES
    cells = report["solutions"][0]["cells"]
    assert [{k: v for k, v in r.items() if k != "xi"} for r in table["data"]] == cells
    assert {r["xi"] for r in table["data"]} == {1.0}
    response = client.get(f"/v1/policies/{policy_id}/table", params={"format": "csv"})
    assert response.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(response.text)))
    assert [int(r["cell"]) for r in rows] == [0, 1, 2, 3]
    for r, c in zip(rows, cells, strict=True):
        assert float(r["p[0]"]) == c["probs"][0]
        assert float(r["q_u[1]"]) == c["q_u"][1]


def test_act_gives_the_report_entries_of_each_state_cell(
    client: TestClient, model: dict[str, Any]
) -> None:
    policy_id = _solve(client, model["id"], xi=1.0)
    cells = client.get(f"/v1/policies/{policy_id}").json()["solutions"][0]["cells"]
    one = client.post(f"/v1/policies/{policy_id}/act", json={"state": [2.0]}).json()
    assert one["count"] == 1
    (got,) = one["data"]
    assert (got["state"], got["cell"], got["clipped"]) == ([2.0], 2, False)
    assert (got["q"], got["sigma_q"], got["q_u"]) == (
        cells[2]["q"],
        cells[2]["sigma_q"],
        cells[2]["q_u"],
    )
    assert got["probs"] == cells[2]["probs"]
    assert got["action"] == int(np.argmax(cells[2]["probs"]))
    for q, s, qu in zip(got["q"], got["sigma_q"], got["q_u"], strict=True):
        assert qu == pytest.approx(q - 1.0 * s)
    many = client.post(
        f"/v1/policies/{policy_id}/act", json={"states": [[0.0], [3.0], [1.0]]}
    ).json()
    assert [d["cell"] for d in many["data"]] == [0, 3, 1]


def test_a_xi_sweep_gives_the_percentile_performance_curve(
    client: TestClient, model: dict[str, Any]
) -> None:
    xis = [0.0, 0.5, 1.0, 2.0]
    policy_id = _solve(client, model["id"], xi=xis)
    report = client.get(f"/v1/policies/{policy_id}").json()
    curve = report["curve"]
    assert [p["xi"] for p in curve] == xis
    for p in curve:
        assert p["confidence"] == pytest.approx(norm.cdf(p["xi"]))
        assert p["guaranteed"] == pytest.approx(p["expected"] - p["xi"] * p["sigma"])
    guaranteed = [p["guaranteed"] for p in curve]
    # Asking for more confidence can only lower the guaranteed value.
    assert all(a >= b - 1e-9 for a, b in itertools.pairwise(guaranteed))
    assert all(math.isfinite(g) for g in guaranteed)
    table = client.get(f"/v1/policies/{policy_id}/table").json()
    assert table["count"] == len(xis) * N_STATES
    acted = client.post(f"/v1/policies/{policy_id}/act", json={"state": [1.0], "xi": 2.0}).json()[
        "data"
    ][0]
    assert acted["q_u"] == report["solutions"][3]["cells"][1]["q_u"]


def test_the_policy_resource_lists_its_request(client: TestClient, model: dict[str, Any]) -> None:
    policy_id = _solve(client, model["id"], xi=0.5, method="diagonal")
    status = client.get(f"/v1/policies/{policy_id}/status").json()
    assert (status["status"], status["model_id"]) == ("ready", model["id"])
    assert status["solve"]["method"] == "diagonal"
    listed = client.get("/v1/policies").json()
    assert policy_id in [p["id"] for p in listed["data"]]
    spec = client.get(f"/v1/datasets/{model['dataset_id']}").json()["spec"]
    assert {k: spec[k] for k in LOG_SPEC} == LOG_SPEC


def test_the_coverage_pages_count_each_cell_and_action_of_the_log(
    client: TestClient, model: dict[str, Any]
) -> None:
    df = pd.read_csv(io.StringIO(LOG))
    has_successor = df["episode"].eq(df["episode"].shift(-1))
    expected = df[has_successor].groupby(["x", "a"]).size()
    first = client.get(f"/v1/models/{model['id']}/coverage", params={"limit": 3}).json()
    rest = client.get(f"/v1/models/{model['id']}/coverage", params={"offset": 3}).json()
    assert (first["count"], len(first["data"]), len(rest["data"])) == (4, 3, 1)
    for cell in first["data"] + rest["data"]:
        x = cell["cell"]
        assert cell["index"] == [x]
        assert cell["bounds"] == [[float(x), float(x)]]
        assert cell["action_visits"] == [int(expected.get((x, a), 0)) for a in (0, 1)]
        assert cell["visits"] == sum(cell["action_visits"])


def test_the_default_solve_improves_on_todays_operation_and_act_says_where_it_defers(
    client: TestClient, dataset: dict[str, Any]
) -> None:
    # A grid value the log never visits: its cell has no data.
    grid = {"dims": [{"name": "x", "kind": "discrete", "values": [0, 1, 2, 3, 4]}]}
    model = client.post("/v1/models", json={"dataset_id": dataset["id"], "grid": grid})
    assert model.status_code == 201, model.text
    accepted = client.post(
        "/v1/policies", json={"model_id": model.json()["id"], "gamma": GAMMA, "xi": 1.0}
    )
    assert accepted.status_code == 202, accepted.text
    policy_id = accepted.json()["id"]
    assert wait_job(client, accepted.json()["job_id"])["status"] == "succeeded"
    report = client.get(f"/v1/policies/{policy_id}").json()
    assert report["version"] == 2
    assert report["spec"]["solve"]["objective"] == "improvement"
    imp = report["solutions"][0]["improvement"]
    assert imp["method"] == "sigmaq"
    assert imp["verdict"] in ("deploy", "not-better", "collect-more-data")
    assert imp["validated"] in ("validated", "not-validated", "contradicted")
    assert imp["guaranteed"] <= imp["expected"]
    cells = report["solutions"][0]["cells"]
    assert cells[4]["visits"] == 0
    assert cells[4]["deferred"] is True

    table = client.get(f"/v1/policies/{policy_id}/table").json()["data"]
    assert [(r["visits"], r["deferred"]) for r in table] == [
        (c["visits"], c["deferred"]) for c in cells
    ]
    acted = client.post(f"/v1/policies/{policy_id}/act", json={"states": [[1.0], [4.0]]})
    assert acted.status_code == 200, acted.text
    seen, empty = acted.json()["data"]
    assert (seen["visits"], seen["supported"]) == (cells[1]["visits"], True)
    assert (empty["visits"], empty["supported"], empty["deferred"]) == (0, False, True)
    assert empty["probs"] == cells[4]["probs"]
    refused = client.post(
        f"/v1/policies/{policy_id}/act", json={"states": [[1.0], [4.0]], "fallback": "refuse"}
    )
    assert refused.status_code == 422
    assert "no data in this cell: defer to the operator" in refused.json()["detail"]


def test_a_report_of_an_earlier_version_is_a_409_for_act_not_a_500(
    client: TestClient, data_dir: Any, model: dict[str, Any]
) -> None:
    import json

    policy_id = _solve(client, model["id"])
    path = data_dir / "policies" / policy_id / "report.json"
    old = json.loads(path.read_text())
    for sol in old["solutions"]:
        sol.pop("improvement", None)
        sol["summary"]["guaranteed_gain"] = 0.0  # what a version-1 report held
    path.write_text(json.dumps(old))
    assert client.get(f"/v1/policies/{policy_id}").status_code == 200  # served as written
    response = client.post(f"/v1/policies/{policy_id}/act", json={"state": [0]})
    assert response.status_code == 409, response.text
    assert "earlier SigmaQ version" in response.json()["detail"]
