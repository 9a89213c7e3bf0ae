"""What a failed or cancelled job leaves in the artifact store (docs/decisions.md, "Leftovers").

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

from service.artifact_store import ArtifactStore
from service.artifacts import SOURCE, part_key, resource_key
from service.resources import TARGET_KIND
from service.store import JobRow, Store

__all__ = ["discard_failed", "discard_interrupted"]


def discard_failed(artifacts: ArtifactStore, job: JobRow, *, keep_upload: bool) -> None:
    """Remove the artifacts of the target of a job that failed or was cancelled.

    A failed ``append`` job loses only its part's folder: the dataset keeps its other parts.
    """
    kind = TARGET_KIND[job.kind]
    if job.kind == "append":
        folder = part_key(job.target_id, job.id)
    else:
        folder = resource_key(kind, job.target_id)
    if kind == "dataset" and keep_upload:
        for name in artifacts.names(folder):
            if name != SOURCE:
                artifacts.delete(f"{folder}/{name}")
        return
    artifacts.delete(folder)


def discard_interrupted(store: Store, artifacts: ArtifactStore, job_ids: list[str]) -> None:
    """Remove the model and policy artifacts of jobs that restart recovery failed."""
    for job_id in job_ids:
        job = store.get_job(job_id)
        if job is not None and TARGET_KIND[job.kind] != "dataset":
            artifacts.delete(resource_key(TARGET_KIND[job.kind], job.target_id))
