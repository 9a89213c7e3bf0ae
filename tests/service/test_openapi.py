import json
from pathlib import Path
from typing import Any

import pytest

import service.act_schemas
import service.schemas
from service.openapi import generate

SPEC = Path(__file__).resolve().parents[2] / "openapi" / "openapi.json"


@pytest.fixture(scope="module")
def current() -> str:
    return generate()


@pytest.fixture(scope="module")
def doc(current: str) -> dict[str, Any]:
    parsed: dict[str, Any] = json.loads(current)
    return parsed


def test_the_committed_openapi_document_matches_the_app(current: str) -> None:
    assert SPEC.exists(), (
        "openapi/openapi.json is missing; run: sigmaq openapi --out openapi/openapi.json"
    )
    assert SPEC.read_text(encoding="utf-8") == current, (
        "openapi/openapi.json is out of date; run: sigmaq openapi --out openapi/openapi.json"
    )


def test_every_operation_and_property_is_documented(doc: dict[str, Any]) -> None:
    for path, item in doc["paths"].items():
        for method, op in item.items():
            assert op.get("description") or op.get("summary"), f"{method} {path}"
    for name, schema in doc["components"]["schemas"].items():
        for prop, body in schema.get("properties", {}).items():
            assert "description" in body or "$ref" in body or "allOf" in body, f"{name}.{prop}"


def test_every_error_response_is_documented_as_problem_json(doc: dict[str, Any]) -> None:
    problem = {"application/problem+json": {"schema": {"$ref": "#/components/schemas/Problem"}}}
    seen = 0
    for path, item in doc["paths"].items():
        for method, op in item.items():
            for status, response in op["responses"].items():
                if int(status) >= 400:
                    assert response["content"] == problem, f"{method} {path} {status}"
                    seen += 1
    assert seen > 20
    assert "HTTPValidationError" not in doc["components"]["schemas"]


def test_the_document_is_sorted_indented_and_ends_with_a_newline(current: str) -> None:
    assert (
        current
        == json.dumps(json.loads(current), sort_keys=True, indent=2, ensure_ascii=False) + "\n"
    )


_SCHEMA_MODULES = (service.schemas, service.act_schemas)


def _own_fields() -> list[tuple[str, str, Any]]:
    import inspect

    from pydantic import BaseModel

    out = []
    for module in _SCHEMA_MODULES:
        for name in module.__all__:
            cls = getattr(module, name)
            if inspect.isclass(cls) and issubclass(cls, BaseModel):
                own = inspect.get_annotations(cls)
                out += [(name, f, cls.model_fields[f]) for f in own if f in cls.model_fields]
    return out


def test_every_service_schema_field_has_a_description_and_an_example() -> None:
    def nested(annotation: Any) -> bool:
        text = str(annotation)
        return any(f"{m.__name__}.{n}" in text for m in _SCHEMA_MODULES for n in m.__all__)

    fields = _own_fields()
    assert len(fields) > 80
    for cls, name, info in fields:
        assert info.description, f"{cls}.{name}"
        assert info.examples or nested(info.annotation), f"{cls}.{name}"
