"""Two details of the HTTP contract FastAPI leaves out: 405's ``Allow`` and JSON-body errors.

* A 405 names in ``Allow`` every method the path supports. Starlette names the methods of the
  first route that matches the path only, and the API has one route per method
  (``GET /v1/datasets`` and ``POST /v1/datasets``), so its ``Allow`` was wrong.
* Every operation with a JSON body documents the 400 for a body that is not JSON and the 413
  for one over :data:`~service.limits.JSON_BODY_LIMIT`, which the app's handlers answer.
"""

from __future__ import annotations

import functools
import re
from typing import Any

from fastapi import APIRouter, FastAPI
from fastapi.routing import APIRoute
from starlette.routing import Route

from service.schemas import problem_response

__all__ = ["allowed_methods", "document_json_bodies"]

_JSON_BODY_RESPONSES: dict[int | str, dict[str, Any]] = {
    400: problem_response("The body is not valid JSON."),
    413: problem_response("The body exceeds 16 MiB."),
}


def allowed_methods(app: FastAPI, path: str) -> list[str]:
    """The methods ``app`` answers at ``path``, sorted.

    From the OpenAPI document's path templates, plus the routes outside it (``/docs``, the
    document itself): FastAPI keeps included routers out of ``app.routes``.
    """
    methods: set[str] = set()
    for template, item in app.openapi().get("paths", {}).items():
        if _template(template).fullmatch(path):
            methods |= {method.upper() for method in item}
    for route in app.routes:
        if isinstance(route, Route) and route.path_regex.fullmatch(path) and route.methods:
            methods |= route.methods
    return sorted(methods)


@functools.cache
def _template(template: str) -> re.Pattern[str]:
    parts = re.split(r"(\{[^}]+\})", template)
    return re.compile("".join("[^/]+" if p.startswith("{") else re.escape(p) for p in parts))


def document_json_bodies(router: APIRouter) -> None:
    """Add the 400 and 413 responses to every route of ``router`` that takes a JSON body."""
    for route in router.routes:
        if isinstance(route, APIRoute) and route.body_field is not None:
            for status, response in _JSON_BODY_RESPONSES.items():
                route.responses.setdefault(status, response)
