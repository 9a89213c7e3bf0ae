"""API-key authentication: ``Authorization: Bearer <key>`` or ``X-API-Key: <key>``.

With no keys configured every request passes (the settings then allow loopback binds only).
Keys are compared in constant time.
"""

from __future__ import annotations

import secrets
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer

from service.errors import Unauthorized
from service.settings import Settings

__all__ = ["authenticate", "require_api_key"]

# auto_error=False: a missing key is reported by require_api_key as problem+json, and only
# when keys are configured; the schemes are declared so that OpenAPI documents both headers.
_bearer = HTTPBearer(auto_error=False, description="An API key as a bearer token.")
_header = APIKeyHeader(name="X-API-Key", auto_error=False, description="An API key.")


async def require_api_key(
    request: Request,
    bearer: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    header: Annotated[str | None, Depends(_header)],
) -> None:
    """Reject the request unless it carries one of the configured API keys.

    Async although it awaits nothing: FastAPI runs a sync dependency in its thread pool, a
    hop that costs more than the check itself on every request.

    Raises:
        Unauthorized: Keys are configured and none of the given ones matches.
    """
    settings: Settings = request.app.state.settings
    if not settings.api_keys:
        return
    given = [key for key in (bearer.credentials if bearer else None, header) if key]
    if not given:
        msg = "this endpoint needs an API key: send 'Authorization: Bearer <key>' or 'X-API-Key'"
        raise Unauthorized(msg, headers={"WWW-Authenticate": "Bearer"})
    for key in given:
        for accepted in settings.api_keys:
            if secrets.compare_digest(key.encode(), accepted.get_secret_value().encode()):
                return
    msg = "the API key is not valid; check SIGMAQ_API_KEYS on the server"
    raise Unauthorized(msg, headers={"WWW-Authenticate": "Bearer"})


async def authenticate(request: Request) -> None:
    """The check of :func:`require_api_key` for a caller outside dependency injection.

    The same two schemes read the headers and the same function decides, so a request
    passes here exactly when it passes as a route dependency.

    Raises:
        Unauthorized: Keys are configured and none of the given ones matches.
    """
    await require_api_key(request, await _bearer(request), await _header(request))
