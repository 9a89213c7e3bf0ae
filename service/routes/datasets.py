"""``/v1/datasets``: upload, append parts to, list, get, preview and delete logs."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response, status

from service import catalog
from service.convert import dataset_public
from service.dataset_download import TableFormat, dataset_table
from service.deps import ExecutorDep, PageDep, SettingsDep, StoreDep
from service.etags import IfNoneMatchDep, with_etag
from service.filters import ResourceStatusDep
from service.ingest import accept_dataset
from service.locations import ACCEPTED_HEADERS, CREATED_HEADERS, job_location, resource_location
from service.parts import accept_part
from service.policy_exports import PARQUET_MEDIA_TYPE
from service.preview import preview_table
from service.schemas import DatasetPublic, DatasetsPublic, Preview, problem_response

router = APIRouter(prefix="/v1/datasets", tags=["datasets"])

_NOT_FOUND: dict[int | str, dict[str, Any]] = {404: problem_response("No dataset with this id.")}

_UPLOAD_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file", "spec"],
                    "properties": {
                        "file": {
                            "type": "string",
                            "format": "binary",
                            "description": "The log, CSV, MCAP or Parquet (as spec.format says).",
                        },
                        "spec": {
                            "type": "string",
                            "description": "The LogSpec as JSON text (schema LogSpec).",
                            "example": '{"format": "csv", "state": ["level"], '
                            '"action": "valve", "reward": "reward"}',
                        },
                    },
                }
            }
        },
    }
}


_PART_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {
                            "type": "string",
                            "format": "binary",
                            "description": "The part's log, in the dataset's format.",
                        },
                        "spec": {
                            "type": "string",
                            "description": "Optional: the dataset's LogSpec as JSON text; a "
                            "different spec is refused (422).",
                        },
                    },
                }
            }
        },
    }
}


@router.post(
    "",
    response_model=DatasetPublic,
    status_code=status.HTTP_201_CREATED,
    openapi_extra=_UPLOAD_BODY,
    responses={
        201: {"headers": CREATED_HEADERS},
        202: {
            "model": DatasetPublic,
            "description": "Large upload stored; parsing as a job.",
            "headers": ACCEPTED_HEADERS,
        },
        400: problem_response("Malformed multipart body."),
        413: problem_response("The file exceeds the upload limit."),
        415: problem_response("The body is not multipart/form-data."),
    },
)
async def create_dataset(
    request: Request,
    response: Response,
    store: StoreDep,
    settings: SettingsDep,
    executor: ExecutorDep,
) -> DatasetPublic:
    """Upload a log (multipart parts 'file' and 'spec') and parse it into a dataset."""
    row = await accept_dataset(
        request,
        store=store,
        settings=settings,
        executor=executor,
        parser=request.app.state.inline_parser,
    )
    resource_location(response, row)
    return dataset_public(row)


@router.post(
    "/{dataset_id}/parts",
    response_model=DatasetPublic,
    status_code=status.HTTP_202_ACCEPTED,
    openapi_extra=_PART_BODY,
    responses={
        **_NOT_FOUND,
        202: {"headers": ACCEPTED_HEADERS},
        400: problem_response("Malformed multipart body."),
        409: problem_response("The dataset is not ready, or was registered from a glob."),
        413: problem_response("The file exceeds the upload limit."),
        415: problem_response("The body is not multipart/form-data."),
    },
)
async def append_dataset_part(
    dataset_id: str,
    request: Request,
    response: Response,
    store: StoreDep,
    settings: SettingsDep,
    executor: ExecutorDep,
) -> DatasetPublic:
    """Append a log file to a dataset as its next part (parsed as a job, with its spec)."""
    part = await accept_part(request, dataset_id, store=store, settings=settings, executor=executor)
    job_location(response, part.job_id, "queued")
    row = catalog.require(store, "dataset", dataset_id)
    # The new part as accepted, even if its job has already moved on.
    parts = [part if p.number == part.number else p for p in store.list_parts(dataset_id)]
    return dataset_public(row, parts)


@router.get("", response_model=DatasetsPublic)
def list_datasets(
    store: StoreDep, page: PageDep, status: ResourceStatusDep = None
) -> DatasetsPublic:
    """List datasets, oldest first."""
    rows, count = store.list_resources(
        "dataset", offset=page.offset, limit=page.limit, status=status
    )
    data = [dataset_public(r, store.list_parts(r.id)) for r in rows]
    return DatasetsPublic(data=data, count=count)


@router.get("/{dataset_id}", response_model=DatasetPublic, responses=_NOT_FOUND)
def get_dataset(dataset_id: str, store: StoreDep) -> DatasetPublic:
    """Get a dataset with its summary (rows, episodes, columns, time range, warnings), parts."""
    row = catalog.require(store, "dataset", dataset_id)
    return dataset_public(row, store.list_parts(dataset_id))


@router.get(
    "/{dataset_id}/preview",
    response_model=Preview,
    responses={
        **_NOT_FOUND,
        409: problem_response("The dataset is not parsed (yet)."),
    },
)
def preview_dataset(
    dataset_id: str,
    store: StoreDep,
    settings: SettingsDep,
    rows: Annotated[int, Query(ge=1, le=1000, description="Rows to show.", examples=[20])] = 20,
) -> Preview:
    """Show the first rows of the dataset's canonical table (its first upload's, part 0)."""
    catalog.require_ready(store, "dataset", dataset_id, purpose="to preview it")
    return preview_table(settings.artifacts, dataset_id, rows)


@router.get(
    "/{dataset_id}/table",
    response_class=Response,
    responses=with_etag(
        {
            **_NOT_FOUND,
            200: {
                "description": "The table: Parquet (the canonical file) or CSV (same columns).",
                "content": {
                    PARQUET_MEDIA_TYPE: {"schema": {"type": "string", "format": "binary"}},
                    "text/csv": {"schema": {"type": "string"}},
                },
            },
            409: problem_response("The dataset is not parsed (yet)."),
        }
    ),
)
def get_dataset_table(
    dataset_id: str,
    store: StoreDep,
    settings: SettingsDep,
    format: Annotated[
        TableFormat, Query(description="'parquet' (default) or 'csv'.", examples=["parquet"])
    ] = "parquet",
    if_none_match: IfNoneMatchDep = None,
) -> Response:
    """Download the dataset's canonical transition table (part 0's; one row per logged step)."""
    catalog.require_ready(store, "dataset", dataset_id, purpose="to download it")
    return dataset_table(settings.artifacts, dataset_id, format, if_none_match)


@router.delete(
    "/{dataset_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    responses={
        **_NOT_FOUND,
        409: problem_response("Models use it (repeat with ?cascade=true)."),
    },
)
def delete_dataset(
    dataset_id: str,
    store: StoreDep,
    settings: SettingsDep,
    executor: ExecutorDep,
    cascade: Annotated[
        bool, Query(description="Also delete the models and policies made from it.")
    ] = False,
) -> Response:
    """Delete a dataset (with ?cascade=true also its models and their policies)."""
    catalog.delete_resource(
        store, executor, settings.artifacts, "dataset", dataset_id, cascade=cascade
    )
    return Response(status_code=status.HTTP_204_NO_CONTENT)
