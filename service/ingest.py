"""Accepting an upload: stream it to disk, validate the spec, parse now or as a job."""

from __future__ import annotations

import shutil

from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request

from core.errors import SpecError
from core.spec import LogSpec, format_validation_error, parse_document
from service import catalog
from service.artifacts import SOURCE, resource_dir
from service.atomic import atomic_path
from service.documents import DatasetRequest
from service.errors import UnprocessableRequest
from service.executor import JobExecutor
from service.job_context import WorkerContext
from service.settings import Settings
from service.store import ResourceRow, Store, new_id
from service.tasks import ingest_dataset
from service.upload import Upload, receive_upload

__all__ = ["accept_dataset"]


def _log_spec(upload: Upload) -> LogSpec:
    if not upload.has_file:
        msg = "the form has no 'file' part; send the log as a file part named 'file'"
        raise UnprocessableRequest(msg)
    text = upload.fields.get("spec")
    if text is None:
        msg = "the form has no 'spec' part; send the log spec (JSON) as a part named 'spec'"
        raise UnprocessableRequest(msg)
    data = parse_document(text, syntax="json", source="the 'spec' part")
    try:
        return LogSpec.model_validate(data)
    except ValidationError as err:
        problems = format_validation_error(err, LogSpec)
        msg = "invalid log spec: " + "; ".join(problems)
        raise SpecError(msg, problems=problems) from None


async def accept_dataset(
    request: Request,
    *,
    store: Store,
    settings: Settings,
    executor: JobExecutor,
    context: WorkerContext,
) -> ResourceRow:
    """Store an uploaded log as a new dataset and parse it (inline when small, else a job).

    The upload streams into a temp file in the dataset's directory and is published as
    ``source`` once complete; the row is inserted only after that (and, when parsed inline,
    after the canonical table is in place). Any failure removes the directory.

    Returns:
        The new row: ``ready`` with its summary, or ``processing`` with a queued job.
    """
    dataset_id = new_id("dataset")
    directory = resource_dir(settings.data_dir, "dataset", dataset_id)
    directory.mkdir(parents=True)
    try:
        with atomic_path(directory / SOURCE) as tmp:
            upload = await receive_upload(request, tmp, limit=settings.max_upload_bytes)
            spec = _log_spec(upload)
        document = DatasetRequest(spec=spec, size_bytes=upload.size)
        if upload.size <= settings.inline_bytes:
            summary = await run_in_threadpool(ingest_dataset, context, dataset_id, document, None)
            return catalog.create_ready(
                store,
                "dataset",
                dataset_id,
                parent_id=None,
                request=document.stored(),
                summary=summary,
            )
    except BaseException:
        shutil.rmtree(directory, ignore_errors=True)
        raise
    return catalog.create_with_job(
        store,
        executor,
        "dataset",
        dataset_id,
        job_kind="ingest",
        parent_id=None,
        request=document.stored(),
    )
