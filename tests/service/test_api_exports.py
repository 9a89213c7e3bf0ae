"""The policy table as Parquet, and the table and report filtered by ξ and visits, and paged."""

from __future__ import annotations

import csv
import io
from typing import Any

import numpy as np
import pandas as pd
import pytest
from fastapi.testclient import TestClient

from tests.service.conftest import ESTIMATOR, GAMMA, chain_log, problem, upload, wait_job

XIS = [0.0, 1.0, 2.0]
# A fifth state value the chain never visits: its cell has no data.
GRID = {"dims": [{"name": "x", "kind": "discrete", "values": [0, 1, 2, 3, 4]}]}


@pytest.fixture(scope="module")
def policy_id(client: TestClient) -> str:
    dataset = upload(client, chain_log()).json()
    model = client.post(
        "/v1/models", json={"dataset_id": dataset["id"], "grid": GRID, "estimator": ESTIMATOR}
    )
    assert model.status_code == 201, model.text
    body = {"model_id": model.json()["id"], "xi": XIS, "gamma": GAMMA}
    accepted = client.post("/v1/policies", json={**body, "objective": "certain-optimal"}).json()
    assert wait_job(client, accepted["job_id"])["status"] == "succeeded"
    return str(accepted["id"])


@pytest.fixture(scope="module")
def everything(client: TestClient, policy_id: str) -> list[dict[str, Any]]:
    """Every row of the table, unfiltered: the reference the filters are checked against."""
    table = client.get(f"/v1/policies/{policy_id}/table").json()
    assert table["count"] == len(table["data"]) == len(XIS) * 5
    rows: list[dict[str, Any]] = table["data"]
    return rows


def _table(client: TestClient, policy_id: str, **params: Any) -> dict[str, Any]:
    response = client.get(f"/v1/policies/{policy_id}/table", params=params)
    assert response.status_code == 200, response.text
    body: dict[str, Any] = response.json()
    return body


def _plain(value: Any) -> Any:
    """A value read back from Parquet by pandas (numpy arrays, numpy scalars) as JSON has it."""
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value]
    return value.item() if isinstance(value, np.generic) else value


def test_the_parquet_table_reads_back_equal_to_the_json_table(
    client: TestClient, policy_id: str, everything: list[dict[str, Any]]
) -> None:
    response = client.get(f"/v1/policies/{policy_id}/table", params={"format": "parquet"})
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/vnd.apache.parquet"
    assert f'filename="{policy_id}.parquet"' in response.headers["content-disposition"]
    frame = pd.read_parquet(io.BytesIO(response.content))
    assert list(frame.columns) == list(everything[0])
    records = [{k: _plain(v) for k, v in r.items()} for r in frame.to_dict("records")]
    assert records == everything


def test_xi_keeps_one_solution_of_the_sweep(
    client: TestClient, policy_id: str, everything: list[dict[str, Any]]
) -> None:
    table = _table(client, policy_id, xi=1.0)
    expected = [r for r in everything if r["xi"] == 1.0]
    assert (table["data"], table["count"]) == (expected, 5)


def test_a_xi_outside_the_sweep_is_a_422_naming_the_sweep(
    client: TestClient, policy_id: str
) -> None:
    for path in ("table", ""):
        body = problem(client.get(f"/v1/policies/{policy_id}/{path}", params={"xi": 0.5}), 422)
        assert "[0.0, 1.0, 2.0]" in body["detail"]


@pytest.mark.parametrize("visited", [True, False])
def test_visited_keeps_the_cells_with_or_without_data(
    client: TestClient, policy_id: str, everything: list[dict[str, Any]], visited: bool
) -> None:
    table = _table(client, policy_id, visited=str(visited).lower())
    expected = [r for r in everything if (r["visits"] > 0) == visited]
    assert table["data"] == expected
    assert table["count"] == len(expected) == (12 if visited else 3)


def test_offset_and_limit_page_the_rows_across_solutions(
    client: TestClient, policy_id: str, everything: list[dict[str, Any]]
) -> None:
    table = _table(client, policy_id, offset=3, limit=4)
    assert (table["data"], table["count"]) == (everything[3:7], 15)
    assert {r["xi"] for r in table["data"]} == {0.0, 1.0}
    unvisited = [r for r in everything if r["visits"] == 0]
    page = _table(client, policy_id, visited="false", offset=1, limit=1)
    assert (page["data"], page["count"]) == (unvisited[1:2], 3)
    assert _table(client, policy_id, offset=15)["data"] == []
    for bad in ({"limit": 0}, {"limit": 501}, {"offset": -1}):
        problem(client.get(f"/v1/policies/{policy_id}/table", params=bad), 422)


def test_the_csv_and_parquet_hold_the_same_selected_rows(
    client: TestClient, policy_id: str, everything: list[dict[str, Any]]
) -> None:
    params = {"visited": "true", "xi": 2.0, "limit": 3}
    expected = [r for r in everything if r["xi"] == 2.0 and r["visits"] > 0][:3]
    text = client.get(f"/v1/policies/{policy_id}/table", params={**params, "format": "csv"}).text
    rows = list(csv.DictReader(io.StringIO(text)))
    assert [(float(r["xi"]), int(r["cell"])) for r in rows] == [
        (r["xi"], r["cell"]) for r in expected
    ]
    assert [float(r["q_u[1]"]) for r in rows] == [r["q_u"][1] for r in expected]
    parquet = client.get(
        f"/v1/policies/{policy_id}/table", params={**params, "format": "parquet"}
    ).content
    frame = pd.read_parquet(io.BytesIO(parquet))
    assert list(frame["cell"]) == [r["cell"] for r in expected]


def test_the_report_is_cut_to_the_rows_the_table_shows(
    client: TestClient, policy_id: str, everything: list[dict[str, Any]]
) -> None:
    whole = client.get(f"/v1/policies/{policy_id}").json()
    cut = client.get(f"/v1/policies/{policy_id}", params={"xi": 2.0, "visited": "false"}).json()
    (solution,) = cut["solutions"]
    assert solution["cells"] == [
        {k: v for k, v in r.items() if k != "xi"}
        for r in everything
        if r["xi"] == 2.0 and r["visits"] == 0
    ]
    # Everything but the cells is the whole report's.
    assert {k: v for k, v in solution.items() if k != "cells"} == {
        k: v for k, v in whole["solutions"][2].items() if k != "cells"
    }
    assert {k: v for k, v in cut.items() if k != "solutions"} == {
        k: v for k, v in whole.items() if k != "solutions"
    }
    paged = client.get(f"/v1/policies/{policy_id}", params={"offset": 4, "limit": 2}).json()
    assert [len(s["cells"]) for s in paged["solutions"]] == [1, 1, 0]
