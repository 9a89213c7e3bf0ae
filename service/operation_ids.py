"""OpenAPI ``operationId``s a generated client can use as method names: ``listDatasets``.

FastAPI's default joins the handler name, the path and the method
(``list_datasets_v1_datasets_get``), which a client generator turns into unreadable method
names. Here an operation is named after its handler in camelCase; the few handlers whose
Python name reads badly as an operation name (``healthz``) set ``operation_id`` themselves.
The names are part of the API contract: tests/service/test_operation_ids.py lists them all.
"""

from __future__ import annotations

from fastapi.routing import APIRoute

__all__ = ["camel_case_operation_id"]


def camel_case_operation_id(route: APIRoute) -> str:
    """``route``'s handler name in camelCase (``get_model_coverage`` → ``getModelCoverage``)."""
    first, *rest = route.name.split("_")
    return first + "".join(word.capitalize() for word in rest)
