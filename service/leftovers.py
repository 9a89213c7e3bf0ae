"""What a failed or cancelled job leaves in the data directory (docs/decisions.md, "Leftovers").

A failed resource is never served: only its row and the job's error stay, so that the client
can read why it failed. Its artifacts go:

* a dataset whose parse failed or was cancelled loses its upload (``source``) and any partial
  table, unless ``SIGMAQ_KEEP_FAILED_UPLOADS`` keeps the upload for diagnosis; an appended
  part that failed loses the same from its own directory, and the dataset keeps the rest;
* a model or a policy loses its directory (a report written just before a cancellation or a
  late failure is not a result anyone asked for).

A job *interrupted by a restart* is different: its input was acknowledged and is intact, and
the failure says nothing about it. Restart recovery removes the model and policy artifacts of
the interrupted jobs but keeps an interrupted dataset's upload (the crash tests pin this).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from service.artifacts import SOURCE, part_dir, resource_dir
from service.resources import TARGET_KIND
from service.store import JobRow, Store

__all__ = ["discard_failed", "discard_interrupted"]


def discard_failed(data_dir: Path, job: JobRow, *, keep_upload: bool) -> None:
    """Remove the artifacts of the target of a job that failed or was cancelled.

    A failed ``append`` job loses only its part's directory: the dataset keeps its other parts.
    """
    kind = TARGET_KIND[job.kind]
    if job.kind == "append":
        directory = part_dir(data_dir, job.target_id, job.id)
    else:
        directory = resource_dir(data_dir, kind, job.target_id)
    if kind == "dataset" and keep_upload:
        for entry in directory.iterdir() if directory.is_dir() else ():
            if entry.name != SOURCE:
                _remove(entry)
        return
    shutil.rmtree(directory, ignore_errors=True)


def discard_interrupted(store: Store, data_dir: Path, job_ids: list[str]) -> None:
    """Remove the model and policy artifacts of jobs that restart recovery failed."""
    for job_id in job_ids:
        job = store.get_job(job_id)
        if job is not None and TARGET_KIND[job.kind] != "dataset":
            shutil.rmtree(resource_dir(data_dir, TARGET_KIND[job.kind], job.target_id), True)


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)
