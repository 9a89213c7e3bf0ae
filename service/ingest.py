"""Accepting an upload: stream it to disk, validate the spec, parse now or as a job.

A small upload is parsed before the request answers, by :class:`~service.inline_parse.InlineParser`
(worker processes with the ingest limits); a larger one by an ``ingest`` job.
"""

from __future__ import annotations

from pydantic import ValidationError
from starlette.requests import Request

from core.errors import SpecError
from core.spec import LogSpec, format_validation_error, parse_document
from service import catalog
from service.artifacts import SOURCE, resource_key
from service.documents import DatasetRequest
from service.errors import UnprocessableRequest
from service.executor import JobExecutor
from service.inline_parse import InlineParser
from service.settings import Settings
from service.store import ResourceRow, Store, new_id
from service.upload import Upload, receive_upload

__all__ = ["accept_dataset", "capped_spec", "log_spec"]


def capped_spec(spec: LogSpec, cap: int) -> LogSpec:
    """``spec`` with its record size limit at most the server's ``cap`` (MCAP logs only).

    The limit bounds what one record or decompressed chunk may cost the server, so a client may
    lower it but not raise it; left unset, it becomes the cap.
    """
    limit = getattr(spec, "record_size_limit", None)
    if spec.format != "mcap" or limit is None:
        return spec
    if "record_size_limit" not in spec.model_fields_set:
        return spec.model_copy(update={"record_size_limit": min(limit, cap)})
    if limit > cap:
        msg = (
            f"log.record_size_limit = {limit} bytes exceeds this server's limit of {cap} bytes "
            "(SIGMAQ_MAX_RECORD_BYTES); ask for at most that, or leave it unset"
        )
        raise SpecError(msg, field="record_size_limit", limit=cap, found=limit)
    return spec


def log_spec(upload: Upload, cap: int) -> LogSpec:
    """The upload's log spec (its 'spec' part), validated and capped (:func:`capped_spec`).

    Raises:
        UnprocessableRequest: The form has no 'file' or no 'spec' part.
        SpecError: The spec is not valid.
    """
    if not upload.has_file:
        msg = "the form has no 'file' part; send the log as a file part named 'file'"
        raise UnprocessableRequest(msg)
    text = upload.fields.get("spec")
    if text is None:
        msg = "the form has no 'spec' part; send the log spec (JSON) as a part named 'spec'"
        raise UnprocessableRequest(msg)
    data = parse_document(text, syntax="json", source="the 'spec' part")
    try:
        spec = LogSpec.model_validate(data)
    except ValidationError as err:
        problems = format_validation_error(err, LogSpec)
        msg = "invalid log spec: " + "; ".join(problems)
        raise SpecError(msg, problems=problems) from None
    return capped_spec(spec, cap)


async def accept_dataset(
    request: Request,
    *,
    store: Store,
    settings: Settings,
    executor: JobExecutor,
    parser: InlineParser,
) -> ResourceRow:
    """Store an uploaded log as a new dataset and parse it (inline when small, else a job).

    The upload streams into a local temp file (the upload limits apply there) and is published
    in the artifact store as ``source`` once complete; the row is inserted only after that
    (and, when parsed inline, after the canonical table is in place). Any failure removes the
    dataset's artifacts.

    Returns:
        The new row: ``ready`` with its summary, or ``processing`` with a queued job.
    """
    dataset_id = new_id("dataset")
    artifacts = settings.artifacts
    try:
        async with artifacts.writing_async(resource_key("dataset", dataset_id, SOURCE)) as tmp:
            upload = await receive_upload(request, tmp, limit=settings.max_upload_bytes)
            spec = log_spec(upload, settings.max_record_bytes)
        document = DatasetRequest(spec=spec, size_bytes=upload.size)
        if upload.size <= settings.inline_bytes:
            summary = await parser.parse(dataset_id, document)
            return catalog.create_ready(
                store,
                "dataset",
                dataset_id,
                parent_id=None,
                request=document.stored(),
                summary=summary,
            )
    except BaseException:
        artifacts.delete(resource_key("dataset", dataset_id))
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
