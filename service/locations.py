"""``Location`` (and ``Retry-After``) on the 201 and 202 answers, and their OpenAPI entries.

A 201 points at the resource it created. A 202 points at its job, the status monitor the
client polls (RFC 9110 §15.3.3), and says when to look again: the same ``Retry-After`` the
409 of a resource still in the making sends.
"""

from __future__ import annotations

from typing import Any

from fastapi import Response, status

from service.catalog import RETRY_AFTER
from service.resources import KINDS
from service.store import TERMINAL, ResourceRow

__all__ = [
    "ACCEPTED_HEADERS",
    "CREATED_HEADERS",
    "RETRY_AFTER_HEADER",
    "job_location",
    "resource_location",
]

_LOCATION = {
    "description": "The URL of the created resource.",
    "schema": {"type": "string", "examples": ["/v1/datasets/ds_3f9a0c2e1b7d4a65"]},
}
_JOB_LOCATION = {
    "description": "The URL of the job to poll (GET /v1/jobs/{job_id}).",
    "schema": {"type": "string", "examples": ["/v1/jobs/jb_5e0c1d2f3a4b5c6d"]},
}
RETRY_AFTER_HEADER: dict[str, Any] = {
    "description": "Seconds to wait before asking again (while the job has not ended).",
    "schema": {"type": "integer", "examples": [1]},
}

CREATED_HEADERS: dict[str, Any] = {"Location": _LOCATION}
"""The ``headers`` of a documented 201 response."""

ACCEPTED_HEADERS: dict[str, Any] = {"Location": _JOB_LOCATION, "Retry-After": RETRY_AFTER_HEADER}
"""The ``headers`` of a documented 202 response."""


def resource_location(response: Response, row: ResourceRow) -> None:
    """Set the 201 (``row`` is ready) or 202 (its job runs) status and headers of ``response``."""
    if row.status == "processing" and row.job_id is not None:
        response.status_code = status.HTTP_202_ACCEPTED
        job_location(response, row.job_id, "queued")
        return
    response.status_code = status.HTTP_201_CREATED
    response.headers["Location"] = f"/v1/{KINDS[row.kind].plural}/{row.id}"


def job_location(response: Response, job_id: str, job_status: str) -> None:
    """The headers of a 202 about job ``job_id`` (``Retry-After`` only if it has not ended)."""
    response.headers["Location"] = f"/v1/jobs/{job_id}"
    if job_status not in TERMINAL:
        response.headers.update(RETRY_AFTER)
