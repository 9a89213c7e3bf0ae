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

__all__ = ["JSON_BODY_LIMIT", "BodyLimitMiddleware"]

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
        headers = dict(scope.get("headers", []))
        declared = headers.get(b"content-length", b"")
        if declared.isdigit() and int(declared) > self.limit:
            await self._refuse(scope, send)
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


async def _no_body() -> Message:
    return {"type": "http.request", "body": b"", "more_body": False}
