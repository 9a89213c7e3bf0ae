"""Registering a partitioned dataset: log files already on shared storage, named by a glob.

The server admin allows folders (``SIGMAQ_PARTITION_ROOTS``); a client names files under one
of them by an absolute glob (``/shared/plant/2026-*/unit-*.parquet``). The files are matched
once, when the dataset is created, sorted by path (the partition order, which numbers the
episodes: :mod:`core.partitions`), and stored in the dataset's request, so the dataset does not
change when files are added later. Every matched file must resolve, symlinks followed, inside an
allowed root. Parsing always runs as a job; the registered files are read, never copied
or deleted.
"""

from __future__ import annotations

import glob
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from core.spec import LogSpec
from service import catalog
from service.documents import DatasetRequest
from service.errors import ServiceError, UnprocessableRequest
from service.executor import JobExecutor
from service.ingest import capped_spec
from service.settings import Settings
from service.store import ResourceRow, Store, new_id

__all__ = ["MAX_PARTITIONS", "Forbidden", "RegisterRequest", "register_dataset"]

MAX_PARTITIONS = 10_000
"""Most files one registered dataset may have."""


class Forbidden(ServiceError):
    """The server does not allow what the request names (registration off, a path outside)."""

    status = 403
    slug = "forbidden"
    title = "Forbidden"


class RegisterRequest(BaseModel):
    """A partitioned dataset of files on the server's shared storage."""

    model_config = ConfigDict(extra="forbid")

    spec: LogSpec = Field(description="How every partition is read (one spec for all).")
    glob: str = Field(
        min_length=1,
        max_length=4096,
        description=(
            "Absolute glob of the partitions under an allowed root (SIGMAQ_PARTITION_ROOTS); "
            "'**' matches folders recursively. Files are ordered by path."
        ),
        examples=["/shared/plant/2026-12-*/unit-*.parquet"],
    )


def _inside(path: Path, roots: list[Path]) -> bool:
    return any(path == root or root in path.parents for root in roots)


def _match(pattern: str, roots: list[Path]) -> list[Path]:
    """The files of ``pattern``, sorted, every one inside a root.

    Raises:
        Forbidden: Registration is off, or the glob or a file it matches is outside the roots.
        UnprocessableRequest: The glob is relative, matches nothing or too many files.
    """
    if not roots:
        msg = (
            "registering files on shared storage is off on this server; the operator enables it "
            "with SIGMAQ_PARTITION_ROOTS"
        )
        raise Forbidden(msg)
    if not Path(pattern).is_absolute() or ".." in Path(pattern).parts:
        msg = f"the glob must be an absolute path without '..' parts, got {pattern!r}"
        raise UnprocessableRequest(msg)
    resolved = [root.resolve() for root in roots]
    allowed = ", ".join(str(r) for r in resolved)
    if not _inside(Path(pattern), resolved):
        msg = f"the glob {pattern!r} is outside the folders this server allows ({allowed})"
        raise Forbidden(msg)
    found = sorted(Path(p) for p in glob.iglob(pattern, recursive=True) if Path(p).is_file())
    if not found:
        msg = f"the glob {pattern!r} matches no file"
        raise UnprocessableRequest(msg)
    if len(found) > MAX_PARTITIONS:
        msg = f"the glob {pattern!r} matches {len(found)} files, more than {MAX_PARTITIONS}"
        raise UnprocessableRequest(msg)
    outside = [p for p in found if not _inside(p.resolve(), resolved)]
    if outside:
        msg = f"{str(outside[0])!r} resolves outside the folders this server allows ({allowed})"
        raise Forbidden(msg)
    return found


def register_dataset(
    body: RegisterRequest, *, store: Store, settings: Settings, executor: JobExecutor
) -> ResourceRow:
    """Create a dataset from the files the glob matches and queue their parse as a job.

    Returns:
        The new row, ``processing`` with a queued ingest job.

    Raises:
        Forbidden: Registration is off, or a file is outside the allowed roots.
        UnprocessableRequest: The glob is not absolute, or matches no file or too many.
    """
    files = _match(body.glob, settings.partition_roots)
    stats = [f.stat() for f in files]
    document = DatasetRequest(
        spec=capped_spec(body.spec, settings.max_record_bytes),
        size_bytes=sum(s.st_size for s in stats),
        paths=[str(f) for f in files],
        stamps=[(s.st_size, s.st_mtime_ns) for s in stats],
    )
    dataset_id = new_id("dataset")
    return catalog.create_with_job(
        store,
        executor,
        "dataset",
        dataset_id,
        job_kind="ingest",
        parent_id=None,
        request=document.stored(),
    )
