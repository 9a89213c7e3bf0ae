"""No 422 shows pydantic's "Value error, " / "Assertion failed, " labels to the user.

Both paths of the request-validation mapping: a JSON body (its detail comes from core's spec
formatter, its ``errors`` list from pydantic) and a query parameter (detail and list from
pydantic), on a small app with the service's handlers, and one body error on the real app.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import pytest
from fastapi import FastAPI, Query
from fastapi.testclient import TestClient
from pydantic import AfterValidator, BaseModel, model_validator

from service.errors import install_handlers
from service.main import create_app
from service.pydantic_text import error_message

from .conftest import make_settings, problem

LABELS = ("Value error", "Assertion failed")


class Pair(BaseModel):
    low: float
    high: float

    @model_validator(mode="after")
    def _ordered(self) -> Pair:
        if self.low > self.high:
            msg = f"low {self.low!r} is above high {self.high!r}"
            raise ValueError(msg)
        return self


def _positive(value: int) -> int:
    if value <= 0:
        msg = f"limit must be positive, got {value}"
        raise ValueError(msg)
    return value


def small_app() -> FastAPI:
    app = FastAPI()
    install_handlers(app)

    @app.post("/pair")
    def pair(body: Pair) -> dict[str, float]:
        return {"low": body.low}

    @app.get("/items")
    def items(limit: Annotated[int, AfterValidator(_positive), Query()] = 1) -> dict[str, int]:
        return {"limit": limit}

    return app


def messages(body: dict[str, Any]) -> list[str]:
    return [body["detail"], *(e["msg"] for e in body["errors"])]


@pytest.fixture(scope="module")
def small() -> TestClient:
    return TestClient(small_app())


def test_a_body_validator_error_reads_as_the_validator_wrote_it(small: TestClient) -> None:
    body = problem(small.post("/pair", json={"low": 2, "high": 1}), 422)
    assert body["errors"][0]["msg"] == "low 2.0 is above high 1.0"
    assert "low 2.0 is above high 1.0" in body["detail"]
    assert not [m for m in messages(body) if any(label in m for label in LABELS)]


def test_a_query_validator_error_reads_as_the_validator_wrote_it(small: TestClient) -> None:
    body = problem(small.get("/items", params={"limit": -3}), 422)
    assert body["detail"] == "query.limit: limit must be positive, got -3"
    assert body["errors"][0]["msg"] == "limit must be positive, got -3"


def test_other_errors_keep_pydantics_wording(small: TestClient) -> None:
    body = problem(small.get("/items", params={"limit": "many"}), 422)
    assert body["errors"][0]["msg"] == (
        "Input should be a valid integer, unable to parse string as an integer"
    )


def test_the_message_helper_drops_both_labels_and_leaves_other_messages_alone() -> None:
    plain = {"type": "missing", "msg": "Field required", "loc": ("x",)}
    assert error_message(plain) == "Field required"
    labelled = {"type": "value_error", "msg": "Value error, x", "ctx": {"error": ValueError("x")}}
    assert error_message(labelled) == "x"
    failed = {"type": "assertion_error", "msg": "Assertion failed, y", "ctx": {"error": "y"}}
    assert error_message(failed) == "y"


def test_the_service_answers_a_two_kinds_of_state_body_without_the_label(tmp_path: Path) -> None:
    with TestClient(create_app(make_settings(tmp_path))) as client:
        response = client.post(
            "/v1/policies/po_0123456789abcdef/act", json={"state": [1], "states": [[1]]}
        )
    body = problem(response, 422)
    wanted = "give exactly one of 'state' (one vector) or 'states' (a list of vectors)"
    assert [e["msg"] for e in body["errors"]] == [wanted]
    assert wanted in body["detail"]
