"""A size cap on request bodies other than uploads, answered as problem+json (413).

Uploads (``POST /v1/datasets``) stream to disk under their own limit (:mod:`service.upload`);
every other body is JSON that FastAPI reads into memory, so it gets a fixed cap. Starlette's
own body-limit middleware answers in plain text, outside the app's error handlers, hence this.
"""

from __future__ import annotations

from starlette.exceptions import HTTPException
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.errors import PROBLEM_JSON, problem

__all__ = ["JSON_BODY_LIMIT", "BodyLimitMiddleware", "declared_length"]

JSON_BODY_LIMIT = 16 * 1024 * 1024
"""Largest non-upload request body, in bytes (a request for 10⁵ states in ``act`` is ~4 MB)."""


def _detail(limit: int) -> str:
    return (
        f"the request body is larger than {limit} bytes; send fewer states per request "
        "(log files go to POST /v1/datasets, which has its own limit)"
    )


class _TooLarge(HTTPException):
    """Raised from ``receive``: FastAPI passes HTTP exceptions on to the app's handlers."""

    def __init__(self, limit: int) -> None:
        super().__init__(status_code=413, detail=_detail(limit))


class BodyLimitMiddleware:
    """Refuse bodies over ``limit`` bytes, except on the upload endpoint."""

    def __init__(self, app: ASGIApp, limit: int = JSON_BODY_LIMIT) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass the request on, counting its body bytes; answer 413 once past the limit."""
        upload = scope["type"] == "http" and scope["path"].rstrip("/") == "/v1/datasets"
        if scope["type"] != "http" or upload:
            await self.app(scope, receive, send)
            return
        declared = declared_length(scope)
        if declared is not None and declared > self.limit:
            await self._refuse(scope, send)
            return
        if declared is not None:
            # The HTTP server frames the body by Content-Length (uvicorn's h11 and httptools
            # parsers deliver exactly that many bytes), so a declared body within the limit
            # stays within it: no counting wrapper around receive and send.
            await self.app(scope, receive, send)
            return
        seen = 0
        started = False

        async def counted() -> Message:
            nonlocal seen
            message = await receive()
            seen += len(message.get("body", b""))
            if seen > self.limit:
                raise _TooLarge(self.limit)
            return message

        async def tracked(message: Message) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, counted, tracked)
        except _TooLarge:
            if started:
                raise
            await self._refuse(scope, send)

    async def _refuse(self, scope: Scope, send: Send) -> None:
        body = problem(
            413,
            "payload-too-large",
            "Payload too large",
            _detail(self.limit),
            instance=scope["path"],
        )
        response = JSONResponse(body, status_code=413, media_type=PROBLEM_JSON)
        await response(scope, _no_body, send)


def declared_length(scope: Scope) -> int | None:
    """The body length the request's headers fix, None when they fix none.

    None without a Content-Length (a chunked body), with one that is not a number, and with
    a Transfer-Encoding beside it: HTTP/1.1 then frames the body by the encoding, not by
    the length.
    """
    length: int | None = None
    for key, value in scope.get("headers", ()):
        if key == b"transfer-encoding":
            return None
        if key == b"content-length":
            if not value.isdigit():
                return None
            length = int(value)
    return length


async def _no_body() -> Message:
    return {"type": "http.request", "body": b"", "more_body": False}
