"""Appending parts to a dataset (``POST /v1/datasets/{id}/parts``), and where parts live.

A part is another log file of the same recording format, read with the dataset's spec; the
first upload is part 0, and each appended part gets the next number (:mod:`service.store.parts`).
Parts are append-only: nothing fitted changes when one is added, because a model records the
parts it was fitted on (``ModelRequest.parts``) and reads only those; a new model uses every part
ready when it is accepted. By the file-boundary rule of :mod:`core.partitions` each part is a
recording of its own: no episode continues from one part into the next.

Appends to one dataset may run at once (each part is parsed by its own ``append`` job, and
parts are independent); a part whose parse fails is ``failed`` with the reason and the dataset
keeps its good parts. A registered dataset (a glob on shared storage) cannot be appended to:
its file list was fixed when it was registered (409).

Layout: ``datasets/<ds_id>/parts/<job_id>/source`` (the upload, byte for byte) and
``…/table.parquet`` (its canonical table), named by the job that parses the part.
"""

from __future__ import annotations

from sqlalchemy.exc import IntegrityError
from starlette.requests import Request

from service import catalog
from service.artifacts import SOURCE, part_key
from service.documents import DatasetRequest
from service.errors import Conflict, NotFound, UnprocessableRequest
from service.executor import JobExecutor
from service.ingest import log_spec
from service.settings import Settings
from service.store import PartRow, Store
from service.upload import Upload, receive_upload

__all__ = ["accept_part"]


def _appendable(store: Store, dataset_id: str) -> DatasetRequest:
    dataset = catalog.require_ready(store, "dataset", dataset_id, purpose="to append a part to it")
    document = DatasetRequest.read(dataset.request)
    if document.paths is not None:
        msg = (
            f"dataset {dataset_id!r} was registered from files on shared storage; its file list "
            "is fixed, so parts cannot be appended to it; register a new glob with "
            "POST /v1/partitioned-datasets"
        )
        raise Conflict(msg, resource_id=dataset_id)
    return document


async def accept_part(
    request: Request,
    dataset_id: str,
    *,
    store: Store,
    settings: Settings,
    executor: JobExecutor,
) -> PartRow:
    """Store an uploaded file as the next part of a ready dataset and queue its parse.

    The form is the upload's: a ``file`` part, and a ``spec`` part that may be left out (the
    dataset's spec is used; one that is sent must be that spec). The file streams into the
    part's folder; the part's row and job are inserted only once it is complete, and any
    failure before that removes the directory.

    Returns:
        The new part, ``processing``, as inserted with its queued ``append`` job.

    Raises:
        NotFound: No such dataset (or it was deleted during the upload).
        Conflict: The dataset is not ready, or was registered from a glob.
        UnprocessableRequest: No file part, or a spec other than the dataset's.
    """
    document = _appendable(store, dataset_id)
    job = catalog.queued_job("append", dataset_id)
    artifacts = settings.artifacts
    folder = part_key(dataset_id, job.id)
    try:
        async with artifacts.writing_async(f"{folder}/{SOURCE}") as tmp:
            upload = await receive_upload(request, tmp, limit=settings.max_upload_bytes)
            _check_form(upload, document, settings.max_record_bytes)
        part = store.insert_part(job, upload.size)
    except IntegrityError:
        artifacts.delete(folder)
        msg = f"dataset {dataset_id!r} was deleted while the part was uploaded"
        raise NotFound(msg, resource_id=dataset_id) from None
    except BaseException:
        artifacts.delete(folder)
        raise
    catalog.submit(store, executor, job.id)
    return part


def _check_form(upload: Upload, document: DatasetRequest, cap: int) -> None:
    if "spec" not in upload.fields:
        if not upload.has_file:
            msg = "the form has no 'file' part; send the part's log as a file part named 'file'"
            raise UnprocessableRequest(msg)
        return
    if log_spec(upload, cap) != document.spec:
        msg = (
            "a part is read with its dataset's spec, and the 'spec' part differs from it; leave "
            "the 'spec' part out, or upload the file as a new dataset"
        )
        raise UnprocessableRequest(msg)
