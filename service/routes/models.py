"""``/v1/models``: fit, list, get and delete gridded models of datasets."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response, status

from service import catalog
from service.convert import model_public
from service.coverage import model_coverage
from service.deps import ExecutorDep, PageDep, SettingsDep, StoreDep
from service.filters import ResourceStatusDep
from service.fitting import accept_model
from service.locations import ACCEPTED_HEADERS, CREATED_HEADERS, resource_location
from service.schemas import CellsCoverage, ModelCreate, ModelPublic, ModelsPublic, problem_response

router = APIRouter(prefix="/v1/models", tags=["models"])

_NOT_FOUND: dict[int | str, dict[str, Any]] = {
    404: problem_response("No model (or dataset) with this id.")
}


@router.post(
    "",
    response_model=ModelPublic,
    status_code=status.HTTP_201_CREATED,
    responses={
        **_NOT_FOUND,
        201: {"headers": CREATED_HEADERS},
        202: {
            "model": ModelPublic,
            "description": "Large dataset; the fit runs as a job.",
            "headers": ACCEPTED_HEADERS,
        },
        409: problem_response("The dataset is not parsed (yet)."),
    },
)
async def create_model(
    body: ModelCreate,
    request: Request,
    response: Response,
    store: StoreDep,
    settings: SettingsDep,
    executor: ExecutorDep,
) -> ModelPublic:
    """Discretise a dataset on a grid and fit the estimator (a job for large datasets)."""
    row = await accept_model(
        body, store=store, settings=settings, executor=executor, context=request.app.state.context
    )
    resource_location(response, row)
    return model_public(row)


@router.get("", response_model=ModelsPublic)
def list_models(store: StoreDep, page: PageDep, status: ResourceStatusDep = None) -> ModelsPublic:
    """List models, oldest first."""
    rows, count = store.list_resources("model", offset=page.offset, limit=page.limit, status=status)
    return ModelsPublic(data=[model_public(r) for r in rows], count=count)


@router.get("/{model_id}", response_model=ModelPublic, responses=_NOT_FOUND)
def get_model(model_id: str, store: StoreDep) -> ModelPublic:
    """Get a model with its cell count, resolved edges, coverage and warnings."""
    return model_public(catalog.require(store, "model", model_id))


@router.get(
    "/{model_id}/coverage",
    response_model=CellsCoverage,
    responses={**_NOT_FOUND, 409: problem_response("The model is not fitted (yet).")},
)
def get_model_coverage(
    model_id: str, store: StoreDep, settings: SettingsDep, page: PageDep
) -> CellsCoverage:
    """List the grid's cells with their observations per action, in cell-id order."""
    return model_coverage(store, settings.artifacts, model_id, page)


@router.delete(
    "/{model_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    responses={
        **_NOT_FOUND,
        409: problem_response("Policies use it (repeat with ?cascade=true)."),
    },
)
def delete_model(
    model_id: str,
    store: StoreDep,
    settings: SettingsDep,
    executor: ExecutorDep,
    cascade: Annotated[bool, Query(description="Also delete the policies made from it.")] = False,
) -> Response:
    """Delete a model (with ?cascade=true also its policies)."""
    catalog.delete_resource(store, executor, settings.artifacts, "model", model_id, cascade=cascade)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
