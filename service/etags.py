"""Entity tags on the immutable representations (reports, policy tables, dataset tables).

A solved policy's report and a parsed dataset's table never change and ids are never
reused, so a client that has a representation can ask again with ``If-None-Match`` and get
``304 Not Modified`` without the body. The tag of a body made in memory is a hash of its
bytes (so two queries that select the same rows share it); the tag of a file sent from disk
is a hash of what identifies it (id, size, modification time), so that the file is not read.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from typing import Annotated, Any

from fastapi import Header, Response, status

__all__ = [
    "IfNoneMatchDep",
    "etag_of",
    "matches",
    "not_modified",
    "tagged",
    "with_etag",
]

IfNoneMatchDep = Annotated[
    str | None,
    Header(
        description=(
            "Entity tags of representations the client has (or '*'); a match answers 304 "
            "without a body."
        ),
        examples=['"9f86d081884c7d659a2feaa0c55ad015"'],
    ),
]

_ETAG_HEADER = {
    "description": "Entity tag of this representation (send it back in If-None-Match).",
    "schema": {"type": "string"},
}


def with_etag(responses: dict[int | str, dict[str, Any]]) -> dict[int | str, dict[str, Any]]:
    """``responses`` (OpenAPI entries of a route) plus the ETag header on 200 and the 304."""
    ok = responses.get(200, {})
    return {
        **responses,
        200: {**ok, "headers": {**ok.get("headers", {}), "ETag": _ETAG_HEADER}},
        304: {"description": "Not modified: If-None-Match names this representation's tag."},
    }


def etag_of(data: bytes) -> str:
    """A strong entity tag for ``data``: 32 hex digits of its SHA-256, quoted."""
    return f'"{hashlib.sha256(data).hexdigest()[:32]}"'


def matches(if_none_match: str | None, etag: str) -> bool:
    """Whether an ``If-None-Match`` value names ``etag`` (weak comparison, RFC 9110 §13.1.2)."""
    if if_none_match is None:
        return False
    if if_none_match.strip() == "*":
        return True
    opaque = etag.removeprefix("W/")
    return any(t.strip().removeprefix("W/") == opaque for t in if_none_match.split(","))


def not_modified(etag: str) -> Response:
    """The 304 answer for ``etag``."""
    return Response(status_code=status.HTTP_304_NOT_MODIFIED, headers={"ETag": etag})


def tagged(
    body: bytes,
    media_type: str,
    if_none_match: str | None,
    headers: Mapping[str, str] | None = None,
) -> Response:
    """``body`` with its ETag, or a 304 when ``If-None-Match`` names that tag."""
    etag = etag_of(body)
    if matches(if_none_match, etag):
        return not_modified(etag)
    return Response(body, media_type=media_type, headers={**(headers or {}), "ETag": etag})
