"""Query filters of the read endpoints: ``?status=`` on the lists."""

from __future__ import annotations

from typing import Annotated

from fastapi import Query

from service.resources import JobStatus, ResourceStatus

__all__ = ["JobStatusDep", "ResourceStatusDep"]

ResourceStatusDep = Annotated[
    ResourceStatus | None,
    Query(description="Only resources with this status.", examples=["ready"]),
]
JobStatusDep = Annotated[
    JobStatus | None, Query(description="Only jobs with this status.", examples=["running"])
]
