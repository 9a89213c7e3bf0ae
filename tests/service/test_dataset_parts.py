"""POST /v1/datasets/{id}/parts: parts appended to a dataset, and the models fitted on them."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from service.artifact_store import ArtifactStore
from service.main import create_app
from service.tasks import load_model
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
from tests.service.test_registered_datasets import ready, register, split_by_episode

COUNT_ARRAYS = ("counts.indptr", "counts.indices", "counts.count", "episodes.start_cell")


@pytest.fixture
def data_dir(tmp_path: Path) -> Path:
    return tmp_path / "data"


@pytest.fixture
def client(data_dir: Path, tmp_path: Path) -> Iterator[TestClient]:
    shared = tmp_path / "shared"
    shared.mkdir()
    settings = make_settings(data_dir, partition_roots=[shared])
    with TestClient(create_app(settings)) as c:
        yield c


def append(
    client: TestClient, dataset_id: str, content: str, spec: dict[str, Any] | None = None
) -> Any:
    data = {} if spec is None else {"spec": json.dumps(spec)}
    return client.post(
        f"/v1/datasets/{dataset_id}/parts",
        files={"file": ("shift.csv", content.encode(), "text/csv")},
        data=data,
    )


def appended(client: TestClient, dataset_id: str, content: str) -> dict[str, Any]:
    """Append a part, wait for its parse; the dataset afterwards."""
    response = append(client, dataset_id, content)
    assert response.status_code == 202, response.text
    job_id = response.json()["parts"]["data"][-1]["job_id"]
    assert response.headers["Location"] == f"/v1/jobs/{job_id}"
    assert response.headers["Retry-After"] == "1"
    job = wait_job(client, job_id)
    assert (job["kind"], job["target_id"], job["status"]) == ("append", dataset_id, "succeeded")
    body: dict[str, Any] = client.get(f"/v1/datasets/{dataset_id}").json()
    return body


def fit(client: TestClient, dataset_id: str) -> dict[str, Any]:
    body = {"dataset_id": dataset_id, "grid": GRID, "estimator": ESTIMATOR}
    response = client.post("/v1/models", json=body)
    assert response.status_code in (201, 202), response.text
    model: dict[str, Any] = response.json()
    if model["job_id"] is not None:
        assert wait_job(client, model["job_id"])["status"] == "succeeded"
    fitted: dict[str, Any] = client.get(f"/v1/models/{model['id']}").json()
    return fitted


def same_counts(data_dir: Path, a: str, b: str) -> None:
    one, other = (
        load_model(ArtifactStore(None, data_dir), a).to_arrays(),
        load_model(ArtifactStore(None, data_dir), b).to_arrays(),
    )
    for name in COUNT_ARRAYS:
        np.testing.assert_array_equal(one[name], other[name], err_msg=name)
    # Reward sums are float sums taken in another order (docs/decisions.md, partitioned logs).
    for name in ("counts.reward_sum", "counts.reward_m2"):
        np.testing.assert_allclose(one[name], other[name], rtol=1e-12, atol=1e-12, err_msg=name)


def test_parts_appended_fit_like_one_upload_and_earlier_models_keep_their_parts(
    client: TestClient, data_dir: Path
) -> None:
    log = chain_log()
    first, second, third = split_by_episode(log, [5, 9])
    dataset = ready(client, upload(client, first))
    assert dataset["parts"]["count"] == 1
    before = fit(client, dataset["id"])
    assert before["parts"] == [0]
    appended(client, dataset["id"], second)
    after = appended(client, dataset["id"], third)
    parts = after["parts"]
    assert [p["number"] for p in parts["data"]] == [0, 1, 2]
    assert [p["status"] for p in parts["data"]] == ["ready"] * 3
    assert [p["episodes"] for p in parts["data"]] == [5, 4, 3]
    single = ready(client, upload(client, log))
    assert parts["rows"] == single["summary"]["rows"]
    refit = fit(client, dataset["id"])
    assert refit["parts"] == [0, 1, 2]
    whole = fit(client, single["id"])
    assert refit["summary"]["coverage"] == whole["summary"]["coverage"]
    same_counts(data_dir, refit["id"], whole["id"])
    # The model made before the appends still holds part 0's counts only: nothing changed.
    alone = fit(client, ready(client, upload(client, first))["id"])
    same_counts(data_dir, before["id"], alone["id"])
    assert client.get(f"/v1/models/{before['id']}").json()["parts"] == [0]


def test_a_part_that_fails_to_parse_is_failed_and_the_dataset_keeps_its_good_parts(
    client: TestClient, data_dir: Path
) -> None:
    first, second = split_by_episode(chain_log(), [6])
    dataset = ready(client, upload(client, first))
    bad = append(client, dataset["id"], "episode,t,x,a,r\n0,0.0,1,zero,1.0\n")
    assert bad.status_code == 202, bad.text
    job = wait_job(client, bad.json()["parts"]["data"][1]["job_id"])
    assert job["status"] == "failed"
    assert "row 1" in job["error"]["detail"]
    assert str(data_dir) not in json.dumps(job["error"])
    good = appended(client, dataset["id"], second)
    statuses = [(p["number"], p["status"]) for p in good["parts"]["data"]]
    assert statuses == [(0, "ready"), (1, "failed"), (2, "ready")]
    assert good["parts"]["data"][1]["error"]["detail"] == job["error"]["detail"]
    assert good["parts"]["ready"] == 2
    assert good["status"] == "ready"
    # The failed part's directory is gone; the good part's is not.
    part_dirs = (data_dir / "datasets" / dataset["id"] / "parts").iterdir()
    kept = {p.name: (p / "source").exists() for p in part_dirs}
    assert kept == {good["parts"]["data"][2]["job_id"]: True}
    model = fit(client, dataset["id"])
    assert model["parts"] == [0, 2]
    whole = fit(client, ready(client, upload(client, first + second.split("\n", 1)[1]))["id"])
    same_counts(data_dir, model["id"], whole["id"])


def test_appending_is_refused_where_it_cannot_work(client: TestClient, tmp_path: Path) -> None:
    missing = append(client, "ds_0123456789abcdef", chain_log(episodes=1))
    assert "GET /v1/datasets lists them" in problem(missing, 404)["detail"]
    shared = tmp_path / "shared"
    (shared / "a.csv").write_text(chain_log(episodes=2))
    registered = ready(client, register(client, f"{shared}/*.csv"))
    assert registered["parts"] is None
    body = problem(append(client, registered["id"], chain_log(episodes=1)), 409)
    assert "file list is fixed" in body["detail"]
    dataset = ready(client, upload(client, chain_log(episodes=2)))
    other = dict(LOG_SPEC, reward="x")
    body = problem(append(client, dataset["id"], chain_log(episodes=1), other), 422)
    assert "differs from it" in body["detail"]
    # The dataset's own spec may be sent along.
    assert append(client, dataset["id"], chain_log(episodes=1), LOG_SPEC).status_code == 202
    no_file = client.post(f"/v1/datasets/{dataset['id']}/parts", data={"x": "1"}, files={})
    assert no_file.status_code in (415, 422), no_file.text


def test_deleting_a_dataset_deletes_its_parts(client: TestClient, data_dir: Path) -> None:
    first, second = split_by_episode(chain_log(), [6])
    dataset = ready(client, upload(client, first))
    appended(client, dataset["id"], second)
    assert client.delete(f"/v1/datasets/{dataset['id']}").status_code == 204
    assert not (data_dir / "datasets" / dataset["id"]).exists()
    assert client.get(f"/v1/datasets/{dataset['id']}").status_code == 404


def test_a_part_directory_without_a_row_is_removed_at_start_up(tmp_path: Path) -> None:
    data_dir = tmp_path / "data"
    first, second = split_by_episode(chain_log(), [6])
    with TestClient(create_app(make_settings(data_dir))) as c:
        dataset = ready(c, upload(c, first))
        kept = appended(c, dataset["id"], second)["parts"]["data"][1]["job_id"]
    parts = data_dir / "datasets" / dataset["id"] / "parts"
    # What a crash between an append's upload and its row leaves.
    (parts / "jb_00000000000000ff").mkdir()
    (parts / "jb_00000000000000ff" / "source").write_text(second)
    with TestClient(create_app(make_settings(data_dir))) as c:
        assert [
            p["status"] for p in c.get(f"/v1/datasets/{dataset['id']}").json()["parts"]["data"]
        ] == [
            "ready",
            "ready",
        ]
    assert [p.name for p in parts.iterdir()] == [kept]
