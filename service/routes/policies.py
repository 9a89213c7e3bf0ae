"""``/v1/policies``: solve a model, then read the report, the policy table and actions.

``act`` has two entrances: the route below, and :class:`ActFastPath`, which answers the
requests that succeed without FastAPI's routing and dependency injection and hands every
other request to the route.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request, Response, status
from fastapi.responses import HTMLResponse
from fastapi.routing import APIRoute
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from core.report import Report
from service import catalog, solving
from service.auth import authenticate
from service.convert import policy_public
from service.deps import ExecutorDep, PageDep, SettingsDep, StoreDep
from service.limits import declared_length
from service.schemas import (
    ActionsPublic,
    ActRequest,
    PoliciesPublic,
    PolicyAccepted,
    PolicyCreate,
    PolicyPublic,
    PolicyTable,
    problem_response,
)
from service.settings import Settings
from service.store import Store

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
        404: problem_response("No model with this id."),
        409: problem_response("The model is not fitted (yet)."),
    },
)
def create_policy(body: PolicyCreate, store: StoreDep, executor: ExecutorDep) -> PolicyAccepted:
    """Queue a solve for a certain-optimal policy (a list of ξ gives the Fig. 2 curve)."""
    row = solving.accept_policy(body, store=store, executor=executor)
    return PolicyAccepted(id=row.id, job_id=row.job_id or "", status=row.status)


@router.get("", response_model=PoliciesPublic)
def list_policies(store: StoreDep, page: PageDep) -> PoliciesPublic:
    """List policies (their requests and states), oldest first."""
    rows, count = store.list_resources("policy", offset=page.offset, limit=page.limit)
    return PoliciesPublic(data=[policy_public(r) for r in rows], count=count)


@router.get("/{policy_id}", response_model=Report, responses=_NOT_READY)
def get_policy(policy_id: str, store: StoreDep, settings: SettingsDep) -> Response:
    """Get the policy's report (the same Report that 'sigmaq solve' writes)."""
    body = solving.report_bytes(store, settings.data_dir, policy_id)
    return Response(body, media_type="application/json")


@router.get(
    "/{policy_id}/report.html",
    response_class=HTMLResponse,
    responses={**_NOT_READY, 200: {"content": {"text/html": {}}}},
)
def get_policy_report_html(policy_id: str, store: StoreDep, settings: SettingsDep) -> HTMLResponse:
    """Get the policy's report as one self-contained HTML page (inline SVG plots, no CDN)."""
    return HTMLResponse(solving.report_html(store, settings.data_dir, policy_id))


@router.get("/{policy_id}/status", response_model=PolicyPublic, responses=_NOT_FOUND)
def get_policy_status(policy_id: str, store: StoreDep) -> PolicyPublic:
    """Get the policy's request, state and job, ready or not."""
    return policy_public(catalog.require(store, "policy", policy_id))


@router.get(
    "/{policy_id}/table",
    response_model=PolicyTable,
    responses={**_NOT_READY, 200: {"content": {"text/csv": {}}}},
)
def get_policy_table(
    policy_id: str,
    store: StoreDep,
    settings: SettingsDep,
    format: Annotated[
        Literal["json", "csv"], Query(description="'json' (default) or 'csv'.")
    ] = "json",
) -> Response | PolicyTable:
    """Get the policy table, one row per (ξ, cell), as JSON or CSV."""
    if format == "csv":
        text = solving.policy_csv(store, settings.data_dir, policy_id)
        return Response(text, media_type="text/csv; charset=utf-8")
    return solving.policy_json(store, settings.data_dir, policy_id)


@router.post("/{policy_id}/act", response_model=ActionsPublic, responses=_NOT_READY)
async def act_on_states(
    policy_id: str, body: ActRequest, store: StoreDep, settings: SettingsDep
) -> Response:
    """Look states up in the policy: cell, π, suggested action, Q, σQ and Q − ξσQ."""
    # Async on purpose: plant tooling calls act in a tight loop, and a sync handler costs a
    # thread-pool hop per request. The work is a cached array lookup plus one indexed SQLite
    # read, short enough to run on the event loop. Most calls never get here: ActFastPath
    # answers the successful ones, and this route answers the rest (with their errors).
    return _act_response(solving.policy_actions(store, settings.data_dir, policy_id, body))


def _act_response(actions: ActionsPublic) -> Response:
    # The model is serialised once, here: returning a Response skips FastAPI's second
    # validation against response_model.
    return Response(actions.model_dump_json(), media_type="application/json")


@router.delete("/{policy_id}", status_code=status.HTTP_204_NO_CONTENT, responses=_NOT_FOUND)
def delete_policy(
    policy_id: str, store: StoreDep, settings: SettingsDep, executor: ExecutorDep
) -> Response:
    """Delete a policy (its solve is cancelled if still running)."""
    catalog.delete_resource(store, executor, settings.data_dir, "policy", policy_id, cascade=False)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


_ACT_ROUTE = next(
    r for r in router.routes if isinstance(r, APIRoute) and r.endpoint is act_on_states
)


class ActFastPath:
    """ASGI middleware that answers successful ``act`` requests itself.

    Plant tooling calls act in a tight loop, and FastAPI's routing through included routers,
    its dependency resolution and its request wrappers cost more than the lookup itself:
    measured in process (ASGI calls, no HTTP), an act call takes ~255 µs through the route
    and ~100 µs through this entrance. It runs the route's steps with the same functions:
    the route's path pattern and parameter convertor, :func:`authenticate` (what the
    route's ``require_api_key`` dependency runs), ``json.loads`` and :class:`ActRequest`
    validation in Python mode (what FastAPI does with a JSON body),
    :func:`solving.policy_actions` and :func:`_act_response`.

    Decision: it answers only what succeeds. A request it does not take (another route,
    another method, a body not framed by Content-Length, a content type other than exactly
    ``application/json``) goes to the app untouched, and one that fails at any step goes to
    the app with its body replayed, so the route answers it and every error keeps its one
    implementation (problem+json, 401, 404, 409, 422; a 500 is logged there). A failing
    request is thus looked up twice; errors are the rare case of a control loop.
    """

    def __init__(self, app: ASGIApp, *, store: Store, settings: Settings) -> None:
        self.app = app
        self.store = store
        self.settings = settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Answer a successful act request; pass everything else on to ``app``."""
        policy_id = _act_target(scope)
        if policy_id is None:
            await self.app(scope, receive, send)
            return
        received: list[Message] = []
        while True:
            message = await receive()
            received.append(message)
            if message["type"] != "http.request" or not message.get("more_body", False):
                break
        response = None
        if message["type"] == "http.request":
            body = b"".join(m.get("body", b"") for m in received)
            response = await self._answer(scope, policy_id, body)
        if response is None:

            async def replay() -> Message:
                return received.pop(0) if received else await receive()

            await self.app(scope, replay, send)
            return
        # What routing would have set: the metrics label the request by this template.
        scope["route"] = _ACT_ROUTE
        await response(scope, receive, send)

    async def _answer(self, scope: Scope, policy_id: str, body: bytes) -> Response | None:
        """The route's answer if every step succeeds, else None."""
        try:
            await authenticate(Request(scope))
            request = ActRequest.model_validate(json.loads(body))
            actions = solving.policy_actions(self.store, self.settings.data_dir, policy_id, request)
        except Exception:
            # Whatever failed, the route fails the same way and answers it (see above).
            return None
        return _act_response(actions)


def _act_target(scope: Scope) -> str | None:
    """The policy id of a POST to the act route that this entrance takes, else None."""
    if scope["type"] != "http" or scope["method"] != "POST" or scope.get("root_path"):
        return None
    match = _ACT_ROUTE.path_regex.match(scope["path"])
    if match is None or declared_length(scope) is None:
        return None
    types = [v for k, v in scope["headers"] if k == b"content-type"]
    if types != [b"application/json"]:
        return None
    return str(_ACT_ROUTE.param_convertors["policy_id"].convert(match["policy_id"]))
