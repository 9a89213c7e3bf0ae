"""POST /v1/partitioned-datasets: a partitioned dataset of files on shared storage."""

from __future__ import annotations

import json
from collections.abc import Iterator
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


def split_by_episode(text: str, cuts: list[int]) -> list[str]:
    """The CSV in parts, part i starting at episode ``cuts[i - 1]`` (header repeated)."""
    header, *rows = text.splitlines()
    parts: list[list[str]] = [[]]
    bounds = set(cuts)
    last = None
    for row in rows:
        episode = int(row.split(",")[0])
        if episode != last and episode in bounds:
            parts.append([])
        last = episode
        parts[-1].append(row)
    return ["\n".join([header, *p]) + "\n" for p in parts]


@pytest.fixture
def shared(tmp_path: Path) -> Path:
    root = tmp_path / "shared"
    (root / "plant").mkdir(parents=True)
    return root


@pytest.fixture
def client(tmp_path: Path, shared: Path) -> Iterator[TestClient]:
    settings = make_settings(tmp_path / "data", partition_roots=[shared])
    with TestClient(create_app(settings)) as c:
        yield c


def register(client: TestClient, pattern: str, spec: dict[str, Any] | None = None) -> Any:
    return client.post("/v1/partitioned-datasets", json={"spec": spec or LOG_SPEC, "glob": pattern})


def ready(client: TestClient, response: Any) -> dict[str, Any]:
    assert response.status_code in (201, 202), response.text
    body: dict[str, Any] = response.json()
    if body["job_id"] is not None:
        assert response.headers["Location"] == f"/v1/jobs/{body['job_id']}"
        job = wait_job(client, body["job_id"])
        assert job["status"] == "succeeded", job
    data: dict[str, Any] = client.get(f"/v1/datasets/{body['id']}").json()
    return data


def model_counts(client: TestClient, dataset_id: str) -> dict[str, Any]:
    response = client.post(
        "/v1/models", json={"dataset_id": dataset_id, "grid": GRID, "estimator": ESTIMATOR}
    )
    body = ready_model(client, response)
    coverage: dict[str, Any] = body["summary"]["coverage"]
    return coverage


def ready_model(client: TestClient, response: Any) -> dict[str, Any]:
    assert response.status_code in (201, 202), response.text
    body: dict[str, Any] = response.json()
    if body["job_id"] is not None:
        assert wait_job(client, body["job_id"])["status"] == "succeeded"
    data: dict[str, Any] = client.get(f"/v1/models/{body['id']}").json()
    return data


def test_a_registered_folder_equals_the_single_upload(client: TestClient, shared: Path) -> None:
    log = chain_log()
    # Names sort in partition order; the episodes 0..11 are cut at 3, 4 and 9.
    for i, part in enumerate(split_by_episode(log, [3, 4, 9])):
        (shared / "plant" / f"shift-{i:02d}.csv").write_text(part)
    (shared / "plant" / "notes.txt").write_text("not a log")
    registered = ready(client, register(client, f"{shared}/plant/shift-*.csv"))
    single = ready(client, upload(client, log))
    for key in ("rows", "transitions", "episodes", "columns", "dropped_rows"):
        assert registered["summary"][key] == single["summary"][key], key
    assert registered["summary"]["episodes"] == 12
    first = client.get(f"/v1/datasets/{registered['id']}/preview?rows=1000").json()
    whole = client.get(f"/v1/datasets/{single['id']}/preview?rows=1000").json()
    assert first["rows"] == whole["rows"]
    assert model_counts(client, registered["id"]) == model_counts(client, single["id"])
    # Deleting the dataset leaves the registered files alone.
    assert client.delete(f"/v1/datasets/{registered['id']}?cascade=true").status_code == 204
    assert len(list((shared / "plant").glob("shift-*.csv"))) == 4


def test_a_bad_partition_fails_the_job_naming_its_file(client: TestClient, shared: Path) -> None:
    (shared / "plant" / "a.csv").write_text(split_by_episode(chain_log(), [6])[0])
    (shared / "plant" / "b.csv").write_text("episode,t,x,a,r\n0,0.0,1,zero,1.0\n")
    response = register(client, f"{shared}/plant/*.csv")
    job = wait_job(client, response.json()["job_id"])
    assert job["status"] == "failed"
    assert str(shared / "plant" / "b.csv") in json.dumps(job["error"])
    assert "row 1" in job["error"]["detail"]


def test_globs_outside_the_roots_are_refused(
    client: TestClient, shared: Path, tmp_path: Path
) -> None:
    outside = tmp_path / "private"
    outside.mkdir()
    (outside / "secret.csv").write_text(chain_log(episodes=1))
    problem(register(client, f"{outside}/*.csv"), 403)
    problem(register(client, f"{shared}/../private/*.csv"), 422)
    problem(register(client, "plant/*.csv"), 422)
    # A symlink inside the root that points outside it.
    (shared / "plant" / "link.csv").symlink_to(outside / "secret.csv")
    body = problem(register(client, f"{shared}/plant/*.csv"), 403)
    assert "resolves outside" in body["detail"]
    assert "matches no file" in problem(register(client, f"{shared}/none-*.csv"), 422)["detail"]


def test_registration_is_off_without_roots(tmp_path: Path) -> None:
    with TestClient(create_app(make_settings(tmp_path / "data"))) as c:
        body = problem(register(c, f"{tmp_path}/*.csv"), 403)
    assert "SIGMAQ_PARTITION_ROOTS" in body["detail"]


def test_a_registered_file_changed_since_registration_fails_the_fit(
    client: TestClient, shared: Path
) -> None:
    log = chain_log()
    paths = []
    for i, part in enumerate(split_by_episode(log, [6])):
        paths.append(shared / "plant" / f"shift-{i}.csv")
        paths[-1].write_text(part)
    registered = ready(client, register(client, f"{shared}/plant/shift-*.csv"))
    assert model_counts(client, registered["id"])["transitions"] > 0
    paths[1].write_text(split_by_episode(log, [6])[1] + "11,99.0,0,1,0.5\n")
    body = {"dataset_id": registered["id"], "grid": GRID, "estimator": ESTIMATOR}
    # A small dataset is fitted within the request, so the refusal is the answer.
    error = problem(client.post("/v1/models", json=body), 409)
    assert error["detail"] == (
        f"the registered file {str(paths[1])!r} was changed since the dataset was registered, "
        "so its summary no longer describes it; register the files again for a new dataset"
    )
