"""End to end over real HTTP: ``sigmaq serve`` in its own process, driven with httpx.

upload → model → policy → job → report → table (JSON and CSV) → act, on the paper's Table 1
example (the two-state MDP of section 8.1, ``examples/table1.*``). The boiler example is left
out: its policy job takes 1.5 s with DUIPI and 4.6 s with the full matrix (1080 cells,
measured through a real server), long for this suite; the crash tests run a 1600-cell,
two-dimensional grid through the same API.
The numbers are checked against the paper's Table 1 and against independent computations
(Φ by ``math.erf``, argmax by hand), never against an earlier output of the service.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.service._server import REPO_ROOT, Server, running_server

EXAMPLES = REPO_ROOT / "examples"
JOB_TIMEOUT_S = 60.0
# The policy columns of Table 1 are reproducible to about 0.02 at γ = 0.975 (docs/decisions.md#d13).
TABLE1_TOL = 0.03
# Table 1 of the paper: ξ → (π(1,1), π(1,2), π(2,1), π(2,2)); row "71" is ξ = −1 (OCR) and the
# missing π(1,1) of row −3 is 1 − π(1,2).
TABLE1 = {
    0.0: (1.0, 0.0, 1.0, 0.0),
    1.0: (0.61, 0.39, 0.78, 0.22),
    -3.0: (0.0, 1.0, 1.0, 0.0),
}


def phi(x: float) -> float:
    """Standard normal CDF, computed independently of the service."""
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


def load_example(name: str) -> dict[str, Any]:
    spec: dict[str, Any] = json.loads((EXAMPLES / f"{name}.json").read_text())
    return spec


def upload(client: httpx.Client, name: str, log_spec: dict[str, Any]) -> dict[str, Any]:
    path = EXAMPLES / f"{name}.csv"
    with path.open("rb") as fh:
        response = client.post(
            "/v1/datasets",
            files={"file": (path.name, fh, "text/csv")},
            data={"spec": json.dumps(log_spec)},
        )
    assert response.status_code in (201, 202), response.text
    body: dict[str, Any] = response.json()
    return body


def wait_job(client: httpx.Client, job_id: str) -> dict[str, Any]:
    deadline = time.monotonic() + JOB_TIMEOUT_S
    while True:
        job: dict[str, Any] = client.get(f"/v1/jobs/{job_id}").json()
        if job["status"] not in ("queued", "running"):
            return job
        if time.monotonic() > deadline:
            pytest.fail(f"job {job_id} still {job['status']} after {JOB_TIMEOUT_S} s: {job}")
        time.sleep(0.05)


def wait_ready(client: httpx.Client, created: dict[str, Any], path: str) -> dict[str, Any]:
    """Wait for the job of a created resource (if it has one); return the resource."""
    if created.get("job_id") is not None:
        job = wait_job(client, created["job_id"])
        assert job["status"] == "succeeded", job
    response = client.get(path)
    assert response.status_code == 200, response.text
    body: dict[str, Any] = response.json()
    return body


def solve(
    client: httpx.Client, name: str, **solve_overrides: Any
) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any], str]:
    """Run the whole flow for an example; return (dataset, model, job, policy id)."""
    spec = load_example(name)
    created = upload(client, name, spec["log"])
    dataset = wait_ready(client, created, f"/v1/datasets/{created['id']}")
    response = client.post(
        "/v1/models",
        json={"dataset_id": dataset["id"], "grid": spec["grid"], "estimator": spec["estimator"]},
    )
    assert response.status_code in (201, 202), response.text
    model = wait_ready(client, response.json(), f"/v1/models/{response.json()['id']}")
    response = client.post(
        "/v1/policies", json={"model_id": model["id"], **spec["solve"], **solve_overrides}
    )
    assert response.status_code == 202, response.text
    accepted = response.json()
    assert set(accepted) >= {"id", "job_id"}
    job = wait_job(client, accepted["job_id"])
    return dataset, model, job, accepted["id"]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    root = tmp_path_factory.mktemp("e2e")
    # One job worker: the machine has 2 cores, shared with the test runner itself.
    env = {"SIGMAQ_WORKERS": "1"}
    with running_server(root / "data", log_path=root / "server.log", env=env) as srv:
        yield srv


@pytest.fixture(scope="module")
def client(server: Server) -> Iterator[httpx.Client]:
    with server.client() as c:
        yield c


@pytest.fixture(scope="module")
def table1(client: httpx.Client) -> dict[str, Any]:
    dataset, model, job, policy_id = solve(client, "table1", xi=sorted(TABLE1))
    return {"dataset": dataset, "model": model, "job": job, "policy_id": policy_id}


@pytest.fixture(scope="module")
def table1_report(client: httpx.Client, table1: dict[str, Any]) -> dict[str, Any]:
    response = client.get(f"/v1/policies/{table1['policy_id']}")
    assert response.status_code == 200, response.text
    report: dict[str, Any] = response.json()
    return report


def test_healthz_answers_without_an_api_key(server: Server) -> None:
    response = httpx.get(f"{server.base_url}/healthz", timeout=5.0)
    assert response.status_code == 200
    assert response.json()["status"] == "ok"


def test_the_api_refuses_a_request_without_the_key(server: Server) -> None:
    response = httpx.get(f"{server.base_url}/v1/datasets", timeout=5.0)
    assert response.status_code == 401
    assert response.headers["content-type"].startswith("application/problem+json")


def test_the_table1_upload_holds_the_ten_transitions_of_the_paper(table1: dict[str, Any]) -> None:
    summary = table1["dataset"]["summary"]
    assert table1["dataset"]["status"] == "ready"
    assert summary["rows"] == 10
    assert summary["transitions"] == 10


def test_the_table1_model_has_two_cells_two_actions_and_the_paper_counts(
    table1: dict[str, Any],
) -> None:
    summary = table1["model"]["summary"]
    assert (summary["cells"], summary["actions"]) == (2, 2)
    # (1,a1): 3, (2,a1): 2 → a1 5; (1,a2): 2, (2,a2): 3 → a2 5 (eqs. 32–34).
    assert summary["coverage"]["per_action"] == [5, 5]


def test_the_solve_job_succeeds_with_full_progress(table1: dict[str, Any]) -> None:
    job = table1["job"]
    assert job["status"] == "succeeded", job
    assert job["progress"] == 1.0
    assert job["error"] is None


def test_the_report_has_one_solution_per_xi_with_confidence_phi_xi(
    table1_report: dict[str, Any],
) -> None:
    solutions = table1_report["solutions"]
    assert [s["xi"] for s in solutions] == sorted(TABLE1)
    for solution in solutions:
        assert solution["confidence"] == pytest.approx(phi(solution["xi"]), abs=1e-12)
        assert solution["summary"]["xi"] == solution["xi"]
        assert solution["summary"]["confidence"] == pytest.approx(phi(solution["xi"]), abs=1e-12)
        assert solution["convergence"]["converged"] is True


def test_the_policies_reproduce_table_1_of_the_paper(table1_report: dict[str, Any]) -> None:
    for solution in table1_report["solutions"]:
        cells = sorted(solution["cells"], key=lambda c: c["cell"])
        found = (*cells[0]["probs"], *cells[1]["probs"])
        expected = TABLE1[solution["xi"]]
        assert found == pytest.approx(expected, abs=TABLE1_TOL), solution["xi"]


def test_every_cell_has_probabilities_summing_to_one_and_q_u_equal_to_q_minus_xi_sigma(
    table1_report: dict[str, Any],
) -> None:
    for solution in table1_report["solutions"]:
        xi = solution["xi"]
        for cell in solution["cells"]:
            assert math.fsum(cell["probs"]) == pytest.approx(1.0, abs=1e-9)
            assert all(p >= 0.0 for p in cell["probs"])
            assert all(s >= 0.0 for s in cell["sigma_q"])
            expected = [q - xi * s for q, s in zip(cell["q"], cell["sigma_q"], strict=True)]
            assert cell["q_u"] == pytest.approx(expected, rel=1e-12, abs=1e-9)


def test_the_guaranteed_start_value_is_expected_minus_xi_sigma(
    table1_report: dict[str, Any],
) -> None:
    for solution in table1_report["solutions"]:
        solved = solution["summary"]["solved"]
        expected = solved["expected"] - solution["xi"] * solved["sigma"]
        assert solved["guaranteed"] == pytest.approx(expected, rel=1e-12)


def test_the_csv_table_has_the_rows_and_numbers_of_the_json_table(
    client: httpx.Client, table1: dict[str, Any]
) -> None:
    path = f"/v1/policies/{table1['policy_id']}/table"
    as_json = client.get(path)
    as_csv = client.get(path, params={"format": "csv"})
    assert as_json.status_code == 200, as_json.text
    assert as_csv.status_code == 200, as_csv.text
    assert as_csv.headers["content-type"].startswith("text/csv")
    rows = as_json.json()["data"]
    records = list(csv.DictReader(io.StringIO(as_csv.text)))
    assert len(records) == len(rows) == 2 * len(TABLE1)
    for row, record in zip(rows, records, strict=True):
        assert float(record["xi"]) == row["xi"]
        assert int(record["cell"]) == row["cell"]
        probs = [float(v) for k, v in record.items() if k.startswith("p[")]
        assert probs == pytest.approx(row["probs"], abs=1e-12)
        assert math.fsum(probs) == pytest.approx(1.0, abs=1e-9)


def test_act_suggests_the_most_probable_action_with_the_cells_numbers(
    client: httpx.Client, table1: dict[str, Any], table1_report: dict[str, Any]
) -> None:
    solution = next(s for s in table1_report["solutions"] if s["xi"] == 1.0)
    by_cell = {c["cell"]: c for c in solution["cells"]}
    response = client.post(
        f"/v1/policies/{table1['policy_id']}/act", json={"states": [[1.0], [2.0]], "xi": 1.0}
    )
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["count"] == 2
    for state, result in zip([[1.0], [2.0]], body["data"], strict=True):
        assert result["state"] == state
        cell = by_cell[result["cell"]]
        assert cell["bounds"][0][0] <= state[0] <= cell["bounds"][0][1]
        assert result["clipped"] is False
        probs = result["probs"]
        assert probs == pytest.approx(cell["probs"], abs=1e-12)
        # Highest π, lowest index on ties, computed here by hand.
        best = max(range(len(probs)), key=lambda a: (probs[a], -a))
        assert result["action"] == best
        assert result["action_value"] == table1_report["actions"][best]["value"]
        assert result["q_u"] == pytest.approx(cell["q_u"], abs=1e-12)


def test_act_with_one_state_answers_one_result(
    client: httpx.Client, table1: dict[str, Any]
) -> None:
    response = client.post(
        f"/v1/policies/{table1['policy_id']}/act", json={"state": [1.0], "xi": 0.0}
    )
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["count"] == 1
    # ξ = 0 is the expectation-optimal policy: action 1 (index 0) in state 1 (Table 1).
    assert body["data"][0]["probs"] == pytest.approx([1.0, 0.0], abs=TABLE1_TOL)
    assert body["data"][0]["action"] == 0


def test_the_server_writes_no_temp_files_into_its_data_dir(
    server: Server, table1: dict[str, Any]
) -> None:
    leftovers = [p for p in Path(server.data_dir).rglob(".tmp-*")]
    assert leftovers == []


def test_metrics_count_the_act_requests_and_the_succeeded_jobs(
    client: httpx.Client, table1: dict[str, Any]
) -> None:
    path = f"/v1/policies/{table1['policy_id']}/act"
    for _ in range(3):
        assert client.post(path, json={"state": [2.0], "xi": 0.0}).status_code == 200
    response = client.get("/metrics")
    assert response.status_code == 200
    samples = {}
    for line in response.text.splitlines():
        if line and not line.startswith("#"):
            name, _, value = line.rpartition(" ")
            samples[name] = float(value)
    act_ok = [
        value
        for name, value in samples.items()
        if name.startswith("sigmaq_http_requests_total{")
        and 'method="POST"' in name
        and "/act" in name
        and 'status="200"' in name
    ]
    assert len(act_ok) == 1
    assert act_ok[0] >= 3
    assert samples['sigmaq_jobs{status="succeeded"}'] >= 1


def test_a_cascading_delete_removes_the_resources_and_their_files(
    server: Server, client: httpx.Client
) -> None:
    dataset, model, job, policy_id = solve(client, "table1", xi=0.0)
    assert job["status"] == "succeeded"
    dirs = [
        server.data_dir / "datasets" / dataset["id"],
        server.data_dir / "models" / model["id"],
        server.data_dir / "policies" / policy_id,
    ]
    assert all(d.is_dir() and any(d.iterdir()) for d in dirs)
    refused = client.delete(f"/v1/datasets/{dataset['id']}")
    assert refused.status_code == 409
    assert model["id"] in refused.json()["detail"]
    assert all(d.is_dir() for d in dirs)
    assert (
        client.delete(f"/v1/datasets/{dataset['id']}", params={"cascade": "true"}).status_code
        == 204
    )
    assert client.get(f"/v1/datasets/{dataset['id']}").status_code == 404
    assert client.get(f"/v1/models/{model['id']}").status_code == 404
    assert client.get(f"/v1/policies/{policy_id}").status_code == 404
    assert [d for d in dirs if d.exists()] == []
