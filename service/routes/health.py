"""``/healthz`` (open) and ``/metrics`` (Prometheus text; needs a key when keys are set)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Request, Response
from prometheus_client import CONTENT_TYPE_LATEST

from service.auth import require_api_key
from service.deps import StoreDep
from service.metrics import Metrics
from service.schemas import Health, problem_response

router = APIRouter(tags=["operations"])


@router.get("/healthz", response_model=Health, operation_id="getHealth")
async def healthz(store: StoreDep) -> Health:
    """Report that the service is up and its database answers."""
    # Async: a one-row SQLite read is cheaper on the event loop than a thread-pool hop.
    return Health(status="ok", schema_version=store.schema_version())


@router.get(
    "/metrics",
    operation_id="getMetrics",
    response_class=Response,
    responses={
        200: {"content": {CONTENT_TYPE_LATEST: {}}, "description": "Prometheus text."},
        401: problem_response("Missing or invalid API key."),
    },
)
def metrics(request: Request, _: Annotated[None, Depends(require_api_key)]) -> Response:
    """Expose request counts, latencies, jobs by status and the queue length."""
    registry: Metrics = request.app.state.metrics
    return Response(registry.render(), media_type=CONTENT_TYPE_LATEST)
