"""``/v1/policies``: solve a model, then read the report, the policy table and actions.

``act`` has two entrances: the route below, and :class:`service.act_fast_path.ActFastPath`,
which answers the requests that succeed without FastAPI's routing and dependency injection and
hands every other request to the route.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Response, status
from fastapi.responses import HTMLResponse

from core.report import Report
from service import catalog, solving
from service.act_schemas import ActionsPublic, ActRequest
from service.convert import policy_public
from service.deps import ExecutorDep, PageDep, SettingsDep, StoreDep
from service.etags import IfNoneMatchDep, tagged, with_etag
from service.filters import CellFilterDep, ResourceStatusDep
from service.locations import ACCEPTED_HEADERS, job_location
from service.policy_exports import PARQUET_MEDIA_TYPE, select, table_csv, table_json, table_parquet
from service.schemas import (
    PoliciesPublic,
    PolicyAccepted,
    PolicyCreate,
    PolicyPublic,
    PolicyTable,
    problem_response,
)

router = APIRouter(prefix="/v1/policies", tags=["policies"])

_NOT_FOUND: dict[int | str, dict[str, Any]] = {404: problem_response("No policy with this id.")}
_NOT_READY: dict[int | str, dict[str, Any]] = {
    **_NOT_FOUND,
    409: problem_response(
        "Not solved yet (the answer has Retry-After and the job id; poll GET /v1/jobs/{id}),"
        " or the solve failed (the problem holds the job's error)."
    ),
}


@router.post(
    "",
    response_model=PolicyAccepted,
    status_code=status.HTTP_202_ACCEPTED,
    responses={
        202: {"headers": ACCEPTED_HEADERS},
        404: problem_response("No model with this id."),
        409: problem_response("The model is not fitted (yet)."),
    },
)
def create_policy(
    body: PolicyCreate, response: Response, store: StoreDep, executor: ExecutorDep
) -> PolicyAccepted:
    """Queue a solve for a certain-optimal policy (a list of ξ gives the Fig. 2 curve)."""
    row = solving.accept_policy(body, store=store, executor=executor)
    job_location(response, row.job_id or "", "queued")
    return PolicyAccepted(id=row.id, job_id=row.job_id or "", status=row.status)


@router.get("", response_model=PoliciesPublic)
def list_policies(
    store: StoreDep, page: PageDep, status: ResourceStatusDep = None
) -> PoliciesPublic:
    """List policies (their requests and states), oldest first."""
    rows, count = store.list_resources(
        "policy", offset=page.offset, limit=page.limit, status=status
    )
    return PoliciesPublic(data=[policy_public(r) for r in rows], count=count)


@router.get(
    "/{policy_id}",
    response_model=Report,
    responses=with_etag(_NOT_READY),
    operation_id="getPolicyReport",
)
def get_policy(
    policy_id: str,
    store: StoreDep,
    settings: SettingsDep,
    cells: CellFilterDep,
    if_none_match: IfNoneMatchDep = None,
) -> Response:
    """Get the policy's report (the same Report that 'sigmaq solve' writes).

    With ?xi=, ?visited=, ?offset= or ?limit=, each solution's cells are cut to the rows the
    table would show for the same query.
    """
    if cells.is_everything:
        body = solving.report_bytes(store, settings.artifacts, policy_id)
    else:
        report = solving.ready_report(store, settings.artifacts, policy_id)
        body = select(report, cells)[0].model_dump_json().encode()
    return tagged(body, "application/json", if_none_match)


@router.get(
    "/{policy_id}/report.html",
    response_class=HTMLResponse,
    responses=with_etag({**_NOT_READY, 200: {"content": {"text/html": {}}}}),
)
def get_policy_report_html(
    policy_id: str, store: StoreDep, settings: SettingsDep, if_none_match: IfNoneMatchDep = None
) -> Response:
    """Get the policy's report as one self-contained HTML page (inline SVG plots, no CDN)."""
    page = solving.report_html(store, settings.artifacts, policy_id).encode()
    return tagged(page, "text/html; charset=utf-8", if_none_match)


@router.get("/{policy_id}/status", response_model=PolicyPublic, responses=_NOT_FOUND)
def get_policy_status(policy_id: str, store: StoreDep) -> PolicyPublic:
    """Get the policy's request, state and job, ready or not."""
    return policy_public(catalog.require(store, "policy", policy_id))


@router.get(
    "/{policy_id}/table",
    response_model=PolicyTable,
    responses=with_etag(
        {
            **_NOT_READY,
            200: {
                "content": {
                    "text/csv": {},
                    PARQUET_MEDIA_TYPE: {"schema": {"type": "string", "format": "binary"}},
                }
            },
        }
    ),
)
def get_policy_table(
    policy_id: str,
    store: StoreDep,
    settings: SettingsDep,
    cells: CellFilterDep,
    format: Annotated[
        Literal["json", "csv", "parquet"],
        Query(description="'json' (default), 'csv' or 'parquet'."),
    ] = "json",
    if_none_match: IfNoneMatchDep = None,
) -> Response:
    """Get the policy table, one row per (ξ, cell), as JSON, CSV or Parquet.

    ?xi= keeps one solution of a sweep and ?visited= the cells with (or without) data; ?offset=
    and ?limit= page the rows (without a limit, every row). 'count' is the number of rows
    that match, before paging.
    """
    report = solving.ready_report(store, settings.artifacts, policy_id)
    if format == "csv":
        text = table_csv(report, cells).encode()
        return tagged(text, "text/csv; charset=utf-8", if_none_match)
    if format == "parquet":
        disposition = {"Content-Disposition": f'attachment; filename="{policy_id}.parquet"'}
        body = table_parquet(report, cells)
        return tagged(body, PARQUET_MEDIA_TYPE, if_none_match, disposition)
    rows = table_json(report, cells).model_dump_json().encode()
    return tagged(rows, "application/json", if_none_match)


@router.post(
    "/{policy_id}/act",
    response_model=ActionsPublic,
    responses=_NOT_READY,
    operation_id="actOnPolicy",
)
async def act_on_states(
    policy_id: str, body: ActRequest, store: StoreDep, settings: SettingsDep
) -> Response:
    """Look states up in the policy: cell, π, suggested action, Q, σQ and Q − ξσQ."""
    # Async on purpose: plant tooling calls act in a tight loop, and a sync handler costs a
    # thread-pool hop per request. The work is a cached array lookup plus one indexed SQLite
    # read, short enough to run on the event loop. Most calls never get here: ActFastPath
    # answers the successful ones, and this route answers the rest (with their errors).
    return act_response(solving.policy_actions(store, settings.artifacts, policy_id, body))


def act_response(actions: ActionsPublic) -> Response:
    """The act answer as a JSON response (both act entrances use it)."""
    # The model is serialised once, here: returning a Response skips FastAPI's second
    # validation against response_model.
    return Response(actions.model_dump_json(), media_type="application/json")


@router.delete("/{policy_id}", status_code=status.HTTP_204_NO_CONTENT, responses=_NOT_FOUND)
def delete_policy(
    policy_id: str, store: StoreDep, settings: SettingsDep, executor: ExecutorDep
) -> Response:
    """Delete a policy (its solve is cancelled if still running)."""
    catalog.delete_resource(store, executor, settings.artifacts, "policy", policy_id, cascade=False)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
