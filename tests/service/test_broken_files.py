"""Every file of the broken-file corpus: 422 over HTTP and exit 2 in the CLI, naming the place."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.cli import main
from service.main import create_app
from tests.broken_files import CASE_NAMES, Case, build
from tests.service.conftest import make_settings, problem

_MIB = 1024 * 1024
PIPELINE: dict[str, Any] = {
    "grid": {"dims": [{"name": "x", "kind": "discrete"}]},
    "estimator": {"transitions": {"kind": "dirichlet", "alpha": 1.0}},
    "solve": {"xi": 0.0, "gamma": 0.9},
}


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Case]:
    return {case.name: case for case in build(tmp_path_factory.mktemp("corpus"))}


@pytest.fixture(scope="module")
def hostile_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    # Every corpus file is parsed inline (the 10 MB long-line file too), in the request.
    settings = make_settings(tmp_path_factory.mktemp("data"), inline_bytes=16 * _MIB)
    with TestClient(create_app(settings)) as client:
        yield client


NAMES = CASE_NAMES


def _post(client: TestClient, case: Case, spec: dict[str, Any] | None = None) -> Any:
    return client.post(
        "/v1/datasets",
        files={"file": (case.filename, case.content, "application/octet-stream")},
        data={"spec": json.dumps(spec or case.spec)},
    )


@pytest.mark.parametrize("name", NAMES)
def test_a_broken_upload_is_422_naming_the_place(
    hostile_client: TestClient, corpus: dict[str, Case], name: str
) -> None:
    case = corpus[name]
    body = problem(_post(hostile_client, case), 422)
    assert body["type"] == "urn:sigmaq:problem:unreadable-log"
    assert re.fullmatch(case.pattern("the uploaded log"), body["detail"]), body["detail"]
    assert body["file"] == "the uploaded log"
    # nothing was stored
    assert hostile_client.get("/v1/datasets").json()["data"] == []


@pytest.mark.parametrize("name", NAMES)
def test_a_broken_log_exits_2_in_the_cli_naming_the_place(
    tmp_path: Path, corpus: dict[str, Case], name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    case = corpus[name]
    log = tmp_path / case.filename
    log.write_bytes(case.content)
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"log": case.spec, **PIPELINE}))
    code = main(["solve", str(log), "--spec", str(spec), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    prefix = "sigmaq: error: "
    assert lines[0].startswith(prefix)
    assert re.fullmatch(case.pattern(str(log)), lines[0][len(prefix) :]), lines[0]


@pytest.fixture
def cap_client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(make_settings(tmp_path / "data"))) as client:
        yield client


def test_a_record_size_limit_above_the_servers_cap_is_refused(
    cap_client: TestClient, corpus: dict[str, Case]
) -> None:
    case = corpus["unknown-topic"]
    spec = {**case.spec, "topic": "/step", "record_size_limit": 65 * _MIB}
    body = problem(_post(cap_client, case, spec), 422)
    assert body["detail"] == (
        f"log.record_size_limit = {65 * _MIB} bytes exceeds this server's limit of {64 * _MIB} "
        "bytes (SIGMAQ_MAX_RECORD_BYTES); ask for at most that, or leave it unset"
    )


def test_an_unset_record_size_limit_becomes_the_servers_cap(
    cap_client: TestClient, corpus: dict[str, Case]
) -> None:
    case = corpus["unknown-topic"]
    created = _post(cap_client, case, {**case.spec, "topic": "/step"})
    assert created.status_code == 201, created.text
    dataset = created.json()
    assert dataset["spec"]["record_size_limit"] == 64 * _MIB
    lowered = _post(cap_client, case, {**case.spec, "topic": "/step", "record_size_limit": 4096})
    assert lowered.json()["spec"]["record_size_limit"] == 4096
