"""The fast entrance of ``POST /v1/policies/{id}/act``: an ASGI middleware before FastAPI.

The route itself is in :mod:`service.routes.policies`; this module only takes the requests it
can answer the same way, faster.
"""

from __future__ import annotations

import json

from fastapi import Request, Response
from fastapi.routing import APIRoute
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service import solving
from service.act_schemas import ActRequest
from service.auth import authenticate
from service.limits import declared_length
from service.routes.policies import act_on_states, act_response, router
from service.settings import Settings
from service.store import Store

__all__ = ["ActFastPath"]

_ACT_ROUTE = next(
    r for r in router.routes if isinstance(r, APIRoute) and r.endpoint is act_on_states
)


class ActFastPath:
    """ASGI middleware that answers successful ``act`` requests itself.

    Plant tooling calls act in a tight loop, and FastAPI's routing through included routers,
    its dependency resolution and its request wrappers cost more than the lookup itself
    (figures: bench/README.md, "Service benchmarks"). It runs the route's steps with the
    same functions:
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
            actions = solving.policy_actions(
                self.store, self.settings.artifacts, policy_id, request
            )
        except Exception:
            # Whatever failed, the route fails the same way and answers it (see above).
            return None
        return act_response(actions)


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
