"""Build the FastAPI app: ``create_app(settings)``.

Start-up (in :func:`create_app`, so that the app is consistent before it serves anything):
create or upgrade the schema, then fail the jobs that no live process runs any more, and their
artifacts. On SQLite (one server, behind the data directory's lock) that is every job a previous
process left ``queued`` or ``running`` (reason "interrupted by a restart"; see
:meth:`service.store.Store.recover`), and temp files and artifact directories without a row are
deleted. On PostgreSQL other nodes may be running: only the jobs whose lease ran out are failed
(and a node restarting under the same ``node_id`` fails its own earlier ones), and the shared
data directory is left alone. The lease heartbeat (:class:`service.leases.LeaseKeeper`, on
PostgreSQL) and the executor start and stop with the app's lifespan.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool

from service.act_fast_path import ActFastPath
from service.artifacts import remove_orphans
from service.auth import require_api_key
from service.browser_guard import BrowserGuardMiddleware
from service.docs import install_docs
from service.errors import install_handlers, problem
from service.executor import make_executor
from service.http_contract import document_json_bodies
from service.inline_parse import InlineParser
from service.job_context import WorkerContext
from service.leases import LeaseKeeper, expire_and_discard, new_node_id
from service.leftovers import discard_interrupted
from service.limits import BodyLimitMiddleware
from service.metrics import Metrics, MetricsMiddleware
from service.operation_ids import camel_case_operation_id
from service.routes import datasets, health, jobs, models, policies, registrations
from service.schemas import problem_response
from service.settings import Settings
from service.store import Store

__all__ = ["INTERRUPTED", "create_app"]

logger = logging.getLogger("sigmaq.service")

# 503: the work was lost to the server going away, not to anything in the request; the same
# request succeeds when resubmitted.
INTERRUPTED = problem(
    503,
    "job-interrupted",
    "Job interrupted",
    "interrupted by a restart; resubmit the request to run it again",
)

# Small uploads parsed at once (service/inline_parse.py): each may cost about twice the record
# cap, so two keep a burst of uploads within the 1 GB per-worker budget (bench/bombs.py).
_INLINE_PARSES = 2
# How long start-up waits for the parse workers (spawn + imports: ~2 s idle, ~30 s at load 20).
_WORKER_START_SECONDS = 120.0

_DESCRIPTION = (
    "Certain-optimal policies from recorded plant logs: upload a log (CSV or MCAP), fit a "
    "gridded model with its uncertainty, and solve for the policy that maximises Q − ξσQ. "
    "Errors are application/problem+json (RFC 9457). With API keys configured, every "
    "endpoint but /healthz needs 'Authorization: Bearer <key>' or 'X-API-Key: <key>'."
)

_GUARD_RESPONSES: dict[int | str, dict[str, object]] = {
    403: problem_response(
        "Host name not allowed (a service without keys answers loopback names only), or a "
        "state-changing request from a foreign Origin."
    ),
}
_SECURED_RESPONSES: dict[int | str, dict[str, object]] = {
    **_GUARD_RESPONSES,
    401: problem_response("Missing or invalid API key."),
    422: problem_response(
        "Invalid request or specification: a value breaks the schema, or a rule between "
        "fields (for example duplicate action values, or a grid that does not match the "
        "log's state keys)."
    ),
}


def create_app(settings: Settings) -> FastAPI:
    """The SigmaQ app for ``settings``, with its store recovered and its executor ready."""
    node_id = settings.node_id or new_node_id()
    store = Store(settings.database, node_id=node_id, lease_seconds=settings.lease_seconds)
    store.initialize()
    if store.is_sqlite:
        failed = store.recover(INTERRUPTED)
    else:
        failed = store.recover(INTERRUPTED, owner_node=node_id)
    if failed:
        logger.warning("marked %d interrupted job(s) as failed: %s", len(failed), failed)
        discard_interrupted(store, settings.artifacts, failed)
    keeper: LeaseKeeper | None = None
    if store.is_sqlite:
        remove_orphans(settings.artifacts, store.all_ids())
    else:
        # A live node's uploads in progress look like orphans: leave the shared store alone.
        expire_and_discard(store, settings.artifacts)
        keeper = LeaseKeeper(store, settings.artifacts, settings.heartbeat_seconds)
    context = WorkerContext(
        db_path=settings.database,
        data_dir=settings.data_dir,
        chunk_rows=settings.chunk_rows,
        max_cells=settings.max_cells,
        ingest_memory_bytes=settings.ingest_memory_bytes,
        ingest_seconds=settings.ingest_seconds,
        keep_failed_uploads=settings.keep_failed_uploads,
        artifacts_url=settings.artifacts_url,
    )
    metrics = Metrics(store)
    executor = make_executor(
        context, settings.executor, settings.workers, metrics.observe_job, settings.dask_scheduler
    )
    inline_parser = InlineParser(
        context, "thread" if settings.executor == "thread" else "process", _INLINE_PARSES
    )

    @asynccontextmanager
    async def lifespan(running: FastAPI) -> AsyncIterator[None]:
        # Before the first request: an upload sent right after a start is parsed at once.
        await run_in_threadpool(inline_parser.wait_started, _WORKER_START_SECONDS)
        if keeper is not None:
            keeper.start()
        yield
        running.state.executor.shutdown()
        running.state.inline_parser.shutdown()
        if keeper is not None:
            keeper.stop()

    # Decision: with API keys configured, the OpenAPI document needs a key like every other
    # endpoint but /healthz, and the interactive pages (/docs, /redoc) are off: a browser
    # page cannot send the key. The document is in the repository (openapi/openapi.json).
    open_docs = not settings.api_keys
    app = FastAPI(
        title="SigmaQ",
        version="0.1.0",
        description=_DESCRIPTION,
        lifespan=lifespan,
        openapi_url="/openapi.json" if open_docs else None,
        docs_url=None,  # install_docs serves them without a CDN
        redoc_url=None,
        generate_unique_id_function=camel_case_operation_id,
    )
    if open_docs:
        install_docs(app)
    app.state.settings = settings
    app.state.store = store
    app.state.executor = executor
    app.state.metrics = metrics
    app.state.inline_parser = inline_parser
    app.state.context = context
    install_handlers(app)
    # Added first, so innermost: metrics and the body cap see its requests too.
    app.add_middleware(ActFastPath, store=store, settings=settings)
    app.add_middleware(BodyLimitMiddleware)
    app.add_middleware(BrowserGuardMiddleware, settings=settings)
    app.add_middleware(MetricsMiddleware, metrics=app.state.metrics)
    app.include_router(health.router, responses=_GUARD_RESPONSES)
    secured = [Depends(require_api_key)]
    routers = (datasets.router, registrations.router, models.router, policies.router, jobs.router)
    for router in routers:
        document_json_bodies(router)
        app.include_router(router, dependencies=secured, responses=_SECURED_RESPONSES)
    if not open_docs:

        @app.get("/openapi.json", include_in_schema=False, dependencies=secured)
        def openapi_document() -> JSONResponse:
            """The OpenAPI document (needs a key when keys are configured)."""
            return JSONResponse(app.openapi())

    return app
