"""Errors as ``application/problem+json`` (RFC 9457), and the one place that maps them.

Every error response carries ``type``, ``title``, ``status``, ``detail`` and ``instance``, plus
extension members: the structured ``fields`` of a :class:`core.errors.CoreError` (never
overwriting the five standard members), or ``errors`` for request validation. Each
:class:`~core.errors.CoreError` subclass has its status in :data:`CORE_STATUS`; an unexpected
exception is a 500 whose detail says nothing about internals (it is logged instead).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException

from core.errors import CoreError, EstimationError, LogReadError, SolverError, SpecError
from core.spec import format_validation_error
from service.http_contract import allowed_methods
from service.pydantic_text import error_message

__all__ = [
    "CORE_STATUS",
    "PROBLEM_JSON",
    "Conflict",
    "NotFound",
    "PayloadTooLarge",
    "ServiceError",
    "Unauthorized",
    "UnprocessableRequest",
    "install_handlers",
    "problem",
    "problem_from_exception",
    "validation_detail",
]

PROBLEM_JSON = "application/problem+json"
_TYPE_BASE = "urn:sigmaq:problem:"
_RESERVED = frozenset({"type", "title", "status", "detail", "instance"})

logger = logging.getLogger("sigmaq.service")

# One status per CoreError subclass, most specific first (the first isinstance match wins).
# Everything core rejects is a client error: the input (spec, log, data) cannot be used.
CORE_STATUS: tuple[tuple[type[CoreError], int, str, str], ...] = (
    (SpecError, 422, "invalid-spec", "Invalid specification"),
    (LogReadError, 422, "unreadable-log", "Unreadable log"),
    (EstimationError, 422, "estimation-failed", "Cannot estimate from these data"),
    (SolverError, 422, "solver-rejected", "Solver rejected the problem"),
    (CoreError, 422, "invalid-input", "Invalid input"),
)

_HTTP_TITLES = {
    400: ("bad-request", "Bad request"),
    401: ("unauthorized", "Unauthorized"),
    404: ("not-found", "Not found"),
    405: ("method-not-allowed", "Method not allowed"),
    409: ("conflict", "Conflict"),
    413: ("payload-too-large", "Payload too large"),
    415: ("unsupported-media-type", "Unsupported media type"),
    422: ("unprocessable-request", "Unprocessable request"),
}


class ServiceError(Exception):
    """An error of the HTTP layer with its problem members.

    Attributes:
        status: HTTP status code.
        slug: Last part of the problem ``type`` URI.
        title: Short, fixed summary of the problem type.
        detail: What happened and what to do, for a person.
        fields: Extension members (JSON-serialisable).
        headers: Extra response headers.
    """

    status = 400
    slug = "bad-request"
    title = "Bad request"

    def __init__(
        self, detail: str, *, headers: dict[str, str] | None = None, **fields: Any
    ) -> None:
        super().__init__(detail)
        self.detail = detail
        self.fields = fields
        self.headers = headers or {}


class NotFound(ServiceError):
    """An id in the path or body names nothing."""

    status = 404
    slug = "not-found"
    title = "Not found"


class Conflict(ServiceError):
    """The request is valid but the resource's state does not allow it (yet)."""

    status = 409
    slug = "conflict"
    title = "Conflict"


class PayloadTooLarge(ServiceError):
    """An upload exceeds the configured size limit."""

    status = 413
    slug = "payload-too-large"
    title = "Payload too large"


class Unauthorized(ServiceError):
    """No valid API key was given."""

    status = 401
    slug = "unauthorized"
    title = "Unauthorized"


class UnprocessableRequest(ServiceError):
    """The request is well-formed HTTP but its content cannot be used."""

    status = 422
    slug = "unprocessable-request"
    title = "Unprocessable request"


def problem(
    status: int,
    slug: str,
    title: str,
    detail: str,
    *,
    instance: str | None = None,
    fields: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The problem object (RFC 9457 members first, then the extension members)."""
    body: dict[str, Any] = {
        "type": _TYPE_BASE + slug,
        "title": title,
        "status": status,
        "detail": detail,
    }
    if instance is not None:
        body["instance"] = instance
    for key, value in (fields or {}).items():
        if key not in _RESERVED:
            body[key] = value
    return body


def problem_from_exception(exc: BaseException, *, instance: str | None = None) -> dict[str, Any]:
    """The problem object for any exception (workers store it as a failed job's error)."""
    if isinstance(exc, ServiceError):
        return problem(
            exc.status, exc.slug, exc.title, exc.detail, instance=instance, fields=exc.fields
        )
    if isinstance(exc, CoreError):
        for cls, status, slug, title in CORE_STATUS:
            if isinstance(exc, cls):
                return problem(
                    status, slug, title, exc.message, instance=instance, fields=exc.fields
                )
    # Anything else, a pydantic ValidationError included, is a bug on the server side: request
    # bodies are validated by FastAPI (RequestValidationError) and specs become SpecError.
    return problem(
        500,
        "internal-error",
        "Internal error",
        "an unexpected error occurred; it has been logged, please report it",
        instance=instance,
    )


def _location(loc: tuple[Any, ...] | list[Any]) -> str:
    return ".".join(str(part) for part in loc) or "(root)"


def validation_detail(errors: Any) -> str:
    """One sentence per pydantic error: ``location: message``, joined by ``; ``."""
    return "; ".join(f"{_location(e['loc'])}: {error_message(e)}" for e in errors)


def _clean_errors(errors: Any) -> list[dict[str, Any]]:
    # pydantic's ``ctx``/``input`` may hold exceptions or bytes; keep what is JSON-safe.
    return [{"loc": list(e["loc"]), "msg": error_message(e), "type": e["type"]} for e in errors]


def _response(body: dict[str, Any], headers: Mapping[str, str] | None = None) -> JSONResponse:
    return JSONResponse(body, status_code=body["status"], media_type=PROBLEM_JSON, headers=headers)


async def _service_error(request: Request, exc: Exception) -> JSONResponse:
    headers = exc.headers if isinstance(exc, ServiceError) else None
    return _response(problem_from_exception(exc, instance=request.url.path), headers)


def _body_problems(request: Request, exc: RequestValidationError) -> list[str] | None:
    """The errors of a JSON body in the words of :func:`core.spec.format_validation_error`.

    The CLI reports spec errors with that formatter; validating the body again with the
    route's body model gives the API the same messages (``xi: must be finite, got nan``)
    instead of pydantic's per-union-member ones. None when the errors are not all in a JSON
    model body (query parameters, missing body): those keep pydantic's wording.
    """
    errors = exc.errors()
    if not errors or any(tuple(e["loc"])[:1] != ("body",) for e in errors):
        return None
    field = getattr(request.scope.get("route"), "body_field", None)
    model = getattr(getattr(field, "field_info", None), "annotation", None)
    if not (isinstance(model, type) and issubclass(model, BaseModel)):
        return None
    try:
        model.model_validate(exc.body)
    except ValidationError as err:
        return format_validation_error(err, model)
    return None


async def _validation_error(request: Request, exc: Exception) -> JSONResponse:
    errors = exc.errors() if isinstance(exc, RequestValidationError) else []
    if any(e["type"] == "json_invalid" for e in errors):
        # Not JSON at all is a malformed request (400); JSON that breaks the schema or a rule
        # between fields is a 422.
        ctx = next(e.get("ctx", {}) for e in errors if e["type"] == "json_invalid")
        detail = f"the body is not valid JSON: {ctx.get('error', 'JSON decode error')}"
        return _response(
            problem(400, "malformed-json", "Malformed JSON", detail, instance=request.url.path)
        )
    lines = _body_problems(request, exc) if isinstance(exc, RequestValidationError) else None
    detail = "; ".join(lines) if lines else validation_detail(errors)
    fields: dict[str, Any] = {"errors": _clean_errors(errors)}
    if lines:
        fields["problems"] = lines
    body = problem(
        422,
        "unprocessable-request",
        "Unprocessable request",
        detail,
        instance=request.url.path,
        fields=fields,
    )
    return _response(body)


async def _http_error(request: Request, exc: Exception) -> JSONResponse:
    status = exc.status_code if isinstance(exc, StarletteHTTPException) else 500
    slug, title = _HTTP_TITLES.get(status, ("http-error", "HTTP error"))
    detail = str(exc.detail) if isinstance(exc, StarletteHTTPException) else title
    if status == 404 and detail == "Not Found":
        detail = f"no endpoint at {request.url.path!r}; the API lives under /v1 (see /docs)"
    headers = dict(exc.headers or {}) if isinstance(exc, StarletteHTTPException) else {}
    if status == 405:
        methods = allowed_methods(request.app, request.url.path)
        headers["Allow"] = ", ".join(methods)
        detail = f"{request.method} is not allowed on {request.url.path!r}; allowed: " + (
            ", ".join(methods)
        )
    return _response(problem(status, slug, title, detail, instance=request.url.path), headers)


async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    logger.exception("unhandled error in %s %s", request.method, request.url.path)
    return _response(problem_from_exception(exc, instance=request.url.path))


def install_handlers(app: FastAPI) -> None:
    """Register the problem+json handlers on ``app`` (the only error mapping of the API)."""
    app.add_exception_handler(ServiceError, _service_error)
    app.add_exception_handler(CoreError, _service_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(Exception, _unexpected)
