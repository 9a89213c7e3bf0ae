"""Every 4xx path answers application/problem+json with a message a person can act on."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.main import create_app
from tests.service.conftest import (
    ESTIMATOR,
    GRID,
    LOG_SPEC,
    chain_log,
    make_settings,
    problem,
    upload,
    wait_job,
)

UNKNOWN = "ds_0123456789abcdef"


@pytest.fixture(scope="module")
def model_id(client: TestClient) -> str:
    ds = upload(client, chain_log(episodes=3, steps=10)).json()
    md = client.post(
        "/v1/models", json={"dataset_id": ds["id"], "grid": GRID, "estimator": ESTIMATOR}
    )
    assert md.status_code == 201, md.text
    model_id: str = md.json()["id"]
    return model_id


@pytest.fixture(scope="module")
def policy_id(client: TestClient, model_id: str) -> str:
    accepted = client.post(
        "/v1/policies", json={"model_id": model_id, "gamma": 0.9, "xi": 0.0}
    ).json()
    assert wait_job(client, accepted["job_id"])["status"] == "succeeded"
    policy_id: str = accepted["id"]
    return policy_id


@pytest.mark.parametrize(
    ("path", "detail"),
    [
        (f"/v1/datasets/{UNKNOWN}", f"no dataset with id {UNKNOWN!r}; GET /v1/datasets lists them"),
        (
            f"/v1/datasets/{UNKNOWN}/preview",
            f"no dataset with id {UNKNOWN!r}; GET /v1/datasets lists them",
        ),
        ("/v1/models/md_nope", "no model with id 'md_nope'; GET /v1/models lists them"),
        ("/v1/policies/po_nope", "no policy with id 'po_nope'; GET /v1/policies lists them"),
        ("/v1/policies/po_nope/table", "no policy with id 'po_nope'; GET /v1/policies lists them"),
        ("/v1/jobs/jb_nope", "no job with id 'jb_nope'"),
    ],
)
def test_unknown_ids_are_404(client: TestClient, path: str, detail: str) -> None:
    body = problem(client.get(path), 404)
    assert body["detail"] == detail
    assert body["instance"] == path
    assert body["title"] == "Not found"


def test_an_unknown_path_is_a_404_problem(client: TestClient) -> None:
    body = problem(client.get("/v2/things"), 404)
    assert body["detail"] == "no endpoint at '/v2/things'; the API lives under /v1 (see /docs)"


def test_a_wrong_method_is_a_405_problem(client: TestClient) -> None:
    response = client.put("/v1/datasets")
    body = problem(response, 405)
    assert body["detail"] == "PUT is not allowed on '/v1/datasets'; allowed: GET, POST"
    assert response.headers["allow"] == "GET, POST"


def test_an_invalid_log_spec_is_422_listing_every_problem(client: TestClient) -> None:
    spec = {"format": "csv", "state": [], "action": "a", "reward": "r", "colour": "red"}
    body = problem(upload(client, chain_log(), spec), 422)
    assert body["title"] == "Invalid specification"
    assert body["problems"] == [
        "state: must have at least 1 item, got []",
        "colour: unknown key; allowed keys: " + ", ".join(sorted(_log_fields())),
    ]
    assert body["detail"] == "invalid log spec: " + "; ".join(body["problems"])


def _log_fields() -> list[str]:
    from core.spec import LogSpec

    return list(LogSpec.model_fields)


def test_a_spec_that_is_not_json_is_422(client: TestClient) -> None:
    body = problem(upload(client, chain_log(), "{format: csv"), 422)
    assert body["detail"] == (
        "Cannot parse the 'spec' part as JSON: Expecting property name enclosed in double "
        "quotes at line 1, column 2"
    )


def test_a_log_missing_a_column_is_422_with_its_fields_and_no_server_path(
    client: TestClient, data_dir: Path
) -> None:
    body = problem(upload(client, chain_log(), dict(LOG_SPEC, reward="profit")), 422)
    assert body["title"] == "Unreadable log"
    assert body["detail"] == (
        "Cannot read the uploaded log: columns ['profit'] not found; the file has "
        "['episode', 't', 'x', 'a', 'r']"
    )
    assert (body["file"], body["missing"]) == ("the uploaded log", ["profit"])
    assert str(data_dir) not in json.dumps(body)


@pytest.mark.parametrize(
    ("content", "detail", "fields"),
    [
        (
            b"episode,t,x,a,r\n0,0,zero,1,1\n",
            "Cannot read the uploaded log: row 1, column 'x': expected a number, found 'zero'",
            {"row": 1, "column": "x", "expected": "a number", "found": "'zero'"},
        ),
        (b"", "Cannot read the uploaded log: the file is empty (expected a header line)", {}),
    ],
)
def test_a_malformed_file_is_422(
    client: TestClient, content: bytes, detail: str, fields: dict[str, Any]
) -> None:
    body = problem(upload(client, content), 422)
    assert body["detail"] == detail
    assert {k: body[k] for k in fields} == fields


@pytest.mark.parametrize(
    ("form", "detail"),
    [
        (
            {"data": {"spec": "{}"}},
            "the form has no 'file' part; send the log as a file part named 'file'",
        ),
        (
            {"files": {"file": ("a.csv", b"x", "text/csv")}},
            "the form has no 'spec' part; send the log spec (JSON) as a part named 'spec'",
        ),
    ],
)
def test_an_upload_missing_a_part_is_422(
    client: TestClient, form: dict[str, Any], detail: str
) -> None:
    if "files" not in form:
        form = {**form, "files": {"other": ("a.txt", b"x", "text/plain")}}
    body = problem(client.post("/v1/datasets", **form), 422)
    assert body["detail"] == detail


def test_an_upload_that_is_not_multipart_is_415(client: TestClient) -> None:
    body = problem(client.post("/v1/datasets", json={"file": "x"}), 415)
    assert body["detail"] == (
        "expected a multipart/form-data body with parts 'file' and 'spec', got 'application/json'"
    )


def test_failed_uploads_leave_no_dataset_behind(client: TestClient, data_dir: Path) -> None:
    before = client.get("/v1/datasets").json()["count"]
    upload(client, chain_log(), dict(LOG_SPEC, reward="profit"))
    upload(client, chain_log(), "not json")
    assert client.get("/v1/datasets").json()["count"] == before
    names = {p.name for p in (data_dir / "datasets").iterdir()}
    ids = {d["id"] for d in client.get("/v1/datasets", params={"limit": 500}).json()["data"]}
    assert names == ids


def test_an_oversize_upload_is_413_and_leaves_no_file(tmp_path: Path) -> None:
    with TestClient(create_app(make_settings(tmp_path, max_upload_bytes=1000))) as c:
        body = problem(upload(c, chain_log()), 413)
        assert body["detail"] == (
            "the uploaded file is larger than the limit of 1000 bytes; split the log or ask "
            "the operator to raise SIGMAQ_MAX_UPLOAD_BYTES"
        )
        assert body["limit"] == 1000
        assert list((tmp_path / "datasets").iterdir()) == []
        assert c.get("/v1/datasets").json()["count"] == 0
        small = chain_log(episodes=1, steps=5)
        assert len(small.encode()) < 1000
        assert upload(c, small).status_code == 201


@pytest.mark.parametrize(
    ("grid", "detail"),
    [
        (
            {"dims": [{"name": "x", "kind": "uniform", "bins": 0}]},
            "grid.dims[0].bins: must be ≥ 1, got 0",
        ),
        (
            {"dims": [{"name": "y", "kind": "uniform", "bins": 3}]},
            "grid dimensions ['y'] are not state keys of the log ['x']; "
            "state keys ['x'] have no grid dimension",
        ),
        (
            {"dims": [{"name": "x", "kind": "uniform", "bins": 5000}]},
            "the grid has 5000 cells (5000), more than the limit of 1000; use fewer bins",
        ),
    ],
)
def test_bad_grids_are_422(tmp_path: Path, grid: dict[str, Any], detail: str) -> None:
    with TestClient(create_app(make_settings(tmp_path, max_cells=1000))) as c:
        ds = upload(c, chain_log(episodes=2, steps=5)).json()
        body = problem(c.post("/v1/models", json={"dataset_id": ds["id"], "grid": grid}), 422)
        assert body["detail"] == detail


def test_a_model_of_an_unknown_dataset_is_404(client: TestClient) -> None:
    body = problem(client.post("/v1/models", json={"dataset_id": UNKNOWN, "grid": GRID}), 404)
    assert body["detail"] == f"no dataset with id {UNKNOWN!r}; GET /v1/datasets lists them"


@pytest.mark.parametrize(
    ("solve", "detail"),
    [
        ({"gamma": 1.0, "xi": 1.0}, "gamma: must be < 1.0, got 1.0"),
        ({"gamma": 0.0, "xi": 1.0}, "gamma: must be > 0.0, got 0.0"),
        (
            {"gamma": 0.9, "xi": "high"},
            "xi: must be a number or a non-empty list of numbers, got 'high'",
        ),
        (
            {"gamma": 0.9, "xi": 1.0, "method": "exact"},
            "method: must be 'full', 'diagonal' or 'diagonal-qm', got 'exact'",
        ),
    ],
)
def test_invalid_solves_are_422(
    client: TestClient, model_id: str, solve: dict[str, Any], detail: str
) -> None:
    body = problem(client.post("/v1/policies", json={"model_id": model_id, **solve}), 422)
    assert body["detail"] == detail
    assert body["problems"] == [detail]
    assert body["errors"][0]["loc"][0] == "body"


def test_a_non_finite_xi_is_422(client: TestClient, model_id: str) -> None:
    raw = f'{{"model_id": "{model_id}", "gamma": 0.9, "xi": NaN}}'
    response = client.post(
        "/v1/policies", content=raw, headers={"content-type": "application/json"}
    )
    body = problem(response, 422)
    assert body["detail"] == "xi: must be finite, got nan"


def test_a_policy_of_an_unknown_model_is_404(client: TestClient) -> None:
    body = problem(
        client.post("/v1/policies", json={"model_id": "md_x", "gamma": 0.9, "xi": 0}), 404
    )
    assert body["detail"] == "no model with id 'md_x'; GET /v1/models lists them"


@pytest.mark.parametrize(
    ("payload", "detail"),
    [
        (
            {},
            "(top level): give exactly one of 'state' (one vector) or 'states' (a list of vectors)",
        ),
        (
            {"state": [1.0], "states": [[1.0]]},
            "(top level): give exactly one of 'state' (one vector) or 'states' (a list of vectors)",
        ),
        (
            {"states": [[1.0], [1.0, 2.0]]},
            "each state must have 1 values (one per state key ['x']), got lengths [1, 2]",
        ),
        ('{"state": [Infinity]}', "state[0]: must be a finite number, got inf"),
        (
            {"state": [1.0], "xi": 3.0},
            "the report has no solution for ξ = 3.0; it has [0.0]",
        ),
    ],
)
def test_bad_act_requests_are_422(
    client: TestClient, policy_id: str, payload: dict[str, Any] | str, detail: str
) -> None:
    path = f"/v1/policies/{policy_id}/act"
    if isinstance(payload, str):
        response = client.post(path, content=payload, headers={"content-type": "application/json"})
    else:
        response = client.post(path, json=payload)
    body = problem(response, 422)
    assert body["detail"] == detail


def test_a_problem_never_overwrites_its_standard_members() -> None:
    from service.errors import problem as make

    body = make(400, "x", "X", "d", instance="/i", fields={"status": 999, "extra": 1})
    assert body == {
        "type": "urn:sigmaq:problem:x",
        "title": "X",
        "status": 400,
        "detail": "d",
        "instance": "/i",
        "extra": 1,
    }


@pytest.mark.parametrize("declare_length", [True, False])
def test_an_oversize_json_body_is_413(client: TestClient, declare_length: bool) -> None:
    from service.limits import JSON_BODY_LIMIT

    payload = b'{"state": [' + b"1.0, " * (JSON_BODY_LIMIT // 5) + b"1.0]}"

    def chunks() -> Any:
        for i in range(0, len(payload), 1 << 20):
            yield payload[i : i + (1 << 20)]

    content: Any = payload if declare_length else chunks()
    response = client.post(
        "/v1/policies/po_x/act", content=content, headers={"content-type": "application/json"}
    )
    body = problem(response, 413)
    assert body["detail"] == (
        f"the request body is larger than {JSON_BODY_LIMIT} bytes; send fewer states per "
        "request (log files go to POST /v1/datasets, which has its own limit)"
    )


def test_start_states_of_the_wrong_width_are_422(client: TestClient, model_id: str) -> None:
    start = {"kind": "states", "states": [[1.0, 2.0]]}
    body = problem(
        client.post(
            "/v1/policies", json={"model_id": model_id, "gamma": 0.9, "xi": 0, "start": start}
        ),
        422,
    )
    assert body["detail"] == (
        "start.states must have 1 values each (one per state key ['x']), got 2"
    )


def test_acting_on_a_sweep_needs_a_xi(client: TestClient, model_id: str) -> None:
    accepted = client.post(
        "/v1/policies", json={"model_id": model_id, "gamma": 0.9, "xi": [0.0, 1.0]}
    ).json()
    assert wait_job(client, accepted["job_id"])["status"] == "succeeded"
    body = problem(client.post(f"/v1/policies/{accepted['id']}/act", json={"state": [1]}), 422)
    assert body["detail"] == "the report holds several ξ [0.0, 1.0]; choose one"
