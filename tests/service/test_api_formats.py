"""CSV and MCAP uploads of the same log give the same dataset and the same model."""

from __future__ import annotations

import csv
import io
import itertools
import json
from typing import Any

import pytest
from fastapi.testclient import TestClient
from mcap.writer import Writer

from tests.service.conftest import ESTIMATOR, GRID, chain_log

LOG = chain_log(episodes=4, steps=15)
CSV_SPEC = {
    "format": "csv",
    "state": ["x"],
    "action": "a",
    "reward": "r",
    "episode": "episode",
    "time": "t",
}
MCAP_SPEC = {
    "format": "mcap",
    "topic": "/step",
    "state": ["x"],
    "action": "a",
    "reward": "r",
    "episode": "episode",
    "time": "t",
}


def _mcap(log: str) -> bytes:
    out = io.BytesIO()
    writer = Writer(out)
    writer.start()
    schema = {
        "type": "object",
        "properties": {k: {"type": "number"} for k in ("episode", "t", "x", "a", "r")},
    }
    schema_id = writer.register_schema(
        name="Step", encoding="jsonschema", data=json.dumps(schema).encode()
    )
    channel = writer.register_channel(topic="/step", message_encoding="json", schema_id=schema_id)
    for k, row in enumerate(csv.DictReader(io.StringIO(log))):
        message = {key: float(value) for key, value in row.items()}
        stamp = 1_000_000 * k
        writer.add_message(
            channel_id=channel,
            log_time=stamp,
            publish_time=stamp,
            data=json.dumps(message).encode(),
        )
    writer.finish()
    return out.getvalue()


def _upload(client: TestClient, fmt: str) -> Any:
    body, spec = (LOG.encode(), CSV_SPEC) if fmt == "csv" else (_mcap(LOG), MCAP_SPEC)
    return client.post(
        "/v1/datasets",
        files={"file": ("log", body, "application/octet-stream")},
        data={"spec": json.dumps(spec)},
    )


@pytest.mark.parametrize("fmt", ["csv", "mcap"])
def test_both_formats_give_the_same_summary_and_model(client: TestClient, fmt: str) -> None:
    response = _upload(client, fmt)
    assert response.status_code == 201, response.text
    summary = response.json()["summary"]
    assert (summary["rows"], summary["episodes"], summary["transitions"]) == (60, 4, 56)
    assert summary["time_range"] == {"start": 0.0, "end": 7.0}
    model = client.post(
        "/v1/models",
        json={"dataset_id": response.json()["id"], "grid": GRID, "estimator": ESTIMATOR},
    ).json()["summary"]
    rows = list(csv.DictReader(io.StringIO(LOG)))
    per_action = [0, 0]
    for row, nxt in itertools.pairwise(rows):
        if row["episode"] == nxt["episode"]:
            per_action[int(row["a"])] += 1
    assert model["coverage"]["per_action"] == per_action


def test_an_mcap_upload_read_as_csv_is_a_readable_error(client: TestClient) -> None:
    response = client.post(
        "/v1/datasets",
        files={"file": ("log", _mcap(LOG), "application/octet-stream")},
        data={"spec": json.dumps(CSV_SPEC)},
    )
    assert response.status_code == 422
    assert response.json()["title"] == "Unreadable log"
