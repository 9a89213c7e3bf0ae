"""``GET /v1/datasets/{id}/table``: the canonical Parquet byte for byte, or the same as CSV."""

from __future__ import annotations

import io
from typing import Any

import pandas as pd
import pytest
from fastapi.testclient import TestClient

from service.artifacts import TABLE, resource_key
from service.dataset_download import CSV_BATCH_ROWS
from tests.service.conftest import chain_log, problem, upload


@pytest.fixture(scope="module")
def dataset(client: TestClient) -> dict[str, Any]:
    body: dict[str, Any] = upload(client, chain_log()).json()
    return body


def _stored(client: TestClient, dataset_id: str) -> bytes:
    data_dir = client.app.state.settings.data_dir  # type: ignore[attr-defined]
    return (data_dir / resource_key("dataset", dataset_id, TABLE)).read_bytes()


def test_the_parquet_download_is_the_ingested_file(
    client: TestClient, dataset: dict[str, Any]
) -> None:
    response = client.get(f"/v1/datasets/{dataset['id']}/table")
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/vnd.apache.parquet"
    assert f'filename="{dataset["id"]}.parquet"' in response.headers["content-disposition"]
    assert response.content == _stored(client, dataset["id"])
    frame = pd.read_parquet(io.BytesIO(response.content))
    assert list(frame.columns) == dataset["summary"]["columns"]
    assert len(frame) == dataset["summary"]["rows"]
    # The log's own values: chain_log writes the state x and the action a of every step.
    log = pd.read_csv(io.StringIO(chain_log()))
    assert frame["s.x"].tolist() == log["x"].astype(float).tolist()
    assert frame["action"].tolist() == log["a"].astype(float).tolist()


def test_the_csv_download_holds_the_same_table(client: TestClient, dataset: dict[str, Any]) -> None:
    response = client.get(f"/v1/datasets/{dataset['id']}/table", params={"format": "csv"})
    assert response.status_code == 200
    assert response.headers["content-type"] == "text/csv; charset=utf-8"
    assert f'filename="{dataset["id"]}.csv"' in response.headers["content-disposition"]
    got = pd.read_csv(io.StringIO(response.text))
    expected = pd.read_parquet(io.BytesIO(_stored(client, dataset["id"])))
    assert list(got.columns) == list(expected.columns)
    pd.testing.assert_frame_equal(got, expected, check_dtype=False)


def test_a_table_longer_than_a_batch_streams_with_one_header(client: TestClient) -> None:
    episodes = CSV_BATCH_ROWS // 400 + 2  # 400 steps each: more rows than one batch
    dataset = upload(client, chain_log(episodes=episodes, steps=400)).json()
    text = client.get(f"/v1/datasets/{dataset['id']}/table", params={"format": "csv"}).text
    lines = text.splitlines()
    assert len(lines) == dataset["summary"]["rows"] + 1 > CSV_BATCH_ROWS + 1
    assert sum(line.startswith('"episode"') for line in lines) == 1


def test_an_unknown_dataset_or_format_is_refused(
    client: TestClient, dataset: dict[str, Any]
) -> None:
    problem(client.get("/v1/datasets/ds_0000000000000000/table"), 404)
    problem(client.get(f"/v1/datasets/{dataset['id']}/table", params={"format": "xlsx"}), 422)
