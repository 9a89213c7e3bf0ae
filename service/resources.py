"""The resource kinds, in one table: id prefix, collection name and the job that makes each.

The literals of kinds and statuses are defined here too, and the store and the API schemas
both use them.

Every module that needs to know something per kind (ids in the store, artifact directories,
URLs in messages, which job produces which resource) reads it from :data:`KINDS`, so a new
kind of resource is one entry here (plus its routes and schemas).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = [
    "JOB_PREFIX",
    "KINDS",
    "TARGET_KIND",
    "JobKind",
    "JobStatus",
    "Kind",
    "ResourceKind",
    "ResourceStatus",
]

Kind = Literal["dataset", "model", "policy"]
JobKind = Literal["ingest", "fit", "solve", "append"]
ResourceStatus = Literal["processing", "ready", "failed"]
JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]


@dataclass(frozen=True)
class ResourceKind:
    """What SigmaQ knows about one kind of resource.

    Attributes:
        name: The kind, as stored and as the API names it (``"dataset"``).
        prefix: Its ids' prefix (``"ds"`` in ``ds_3f9a0c2e1b7d4a65``).
        plural: The collection: the URL segment (``/v1/datasets``) and the artifact directory.
        job: The kind of job that produces its artifacts.
    """

    name: Kind
    prefix: str
    plural: str
    job: JobKind


KINDS: dict[Kind, ResourceKind] = {
    k.name: k
    for k in (
        ResourceKind("dataset", "ds", "datasets", "ingest"),
        ResourceKind("model", "md", "models", "fit"),
        ResourceKind("policy", "po", "policies", "solve"),
    )
}

JOB_PREFIX = "jb"
"""The prefix of job ids."""

TARGET_KIND: dict[str, Kind] = {**{k.job: k.name for k in KINDS.values()}, "append": "dataset"}
"""The kind of resource each kind of job produces (an ``append`` job: a part of a dataset)."""
