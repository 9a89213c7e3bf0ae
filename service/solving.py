"""Policies: submit a solve, and read its report, table and suggested actions."""

from __future__ import annotations

import functools

from core.errors import SpecError
from core.grid import Grid
from core.pipeline import PolicyLookup
from core.report import Report
from core.serving import Suggestion
from core.spec import StatesStart
from service import catalog
from service.act_schemas import ActionsPublic, ActRequest, ActResult
from service.artifact_store import ArtifactStore
from service.documents import ModelRequest, PolicyRequest
from service.errors import Conflict
from service.executor import JobExecutor
from service.schemas import PolicyCreate
from service.store import ResourceRow, Store, new_id
from service.tasks import load_grid, load_report, load_report_bytes

__all__ = [
    "accept_policy",
    "policy_actions",
    "ready_report",
    "report_bytes",
    "report_html",
]


def accept_policy(body: PolicyCreate, *, store: Store, executor: JobExecutor) -> ResourceRow:
    """Create a policy of a ready model and queue its solve (always a job)."""
    model = catalog.require_ready(store, "model", body.model_id, purpose="to solve it")
    solve = body.solve_spec()
    start = solve.start
    log = ModelRequest.read(model.request).log
    if isinstance(start, StatesStart):
        problem = start.width_problem(log.state, location="start")
        if problem is not None:
            raise SpecError(problem)
    return catalog.create_with_job(
        store,
        executor,
        "policy",
        new_id("policy"),
        job_kind="solve",
        parent_id=model.id,
        request=PolicyRequest(model_id=model.id, solve=solve).stored(),
    )


# Reports and grids never change once written and ids are never reused, so parsed copies can
# be kept; a few suffice for clients that call act in a loop on the same policy.
@functools.lru_cache(maxsize=8)
def _report(artifacts: ArtifactStore, policy_id: str) -> Report:
    return load_report(artifacts, policy_id)


@functools.lru_cache(maxsize=8)
def _grid(artifacts: ArtifactStore, model_id: str) -> Grid:
    return load_grid(artifacts, model_id)


@functools.lru_cache(maxsize=32)
def _lookup(
    artifacts: ArtifactStore, policy_id: str, model_id: str, xi: float | None
) -> PolicyLookup:
    # The arrays of one solution: act then costs a grid lookup, not a walk over the cells.
    return PolicyLookup.from_report(
        _report(artifacts, policy_id), _grid(artifacts, model_id), xi=xi
    )


def _ready(store: Store, policy_id: str) -> ResourceRow:
    """The policy if solved; 409 while its job runs (with Retry-After) or after it failed."""
    row = catalog.require(store, "policy", policy_id)
    if row.status == "processing":
        job = store.get_job(row.job_id or "")
        state = "waiting" if job is None else f"{job.status}, {100 * job.progress:.0f} % done"
        msg = (
            f"policy {policy_id!r} is not solved yet (job {row.job_id} {state}); poll "
            f"GET /v1/jobs/{row.job_id} and retry when it has succeeded"
        )
        raise Conflict(msg, job_id=row.job_id, headers=catalog.RETRY_AFTER)
    if row.status == "failed":
        reason = (row.error or {}).get("detail", "unknown reason")
        msg = f"policy {policy_id!r} has no report: its solve failed ({reason})"
        raise Conflict(msg, job_id=row.job_id, error=row.error)
    return row


def report_bytes(store: Store, artifacts: ArtifactStore, policy_id: str) -> bytes:
    """The stored report JSON of a solved policy."""
    _ready(store, policy_id)
    return load_report_bytes(artifacts, policy_id)


@functools.lru_cache(maxsize=4)
def _html(artifacts: ArtifactStore, policy_id: str) -> str:
    # Drawing the plots takes a good part of a second and the report never changes.
    from service.report_html import render_report

    return render_report(_report(artifacts, policy_id), source=f"policy {policy_id}")


def report_html(store: Store, artifacts: ArtifactStore, policy_id: str) -> str:
    """The HTML review page of a solved policy (:func:`service.report_html.render_report`)."""
    _ready(store, policy_id)
    return _html(artifacts, policy_id)


def ready_report(store: Store, artifacts: ArtifactStore, policy_id: str) -> Report:
    """The parsed report of a solved policy (for the table and the filtered report)."""
    _ready(store, policy_id)
    return _report(artifacts, policy_id)


def policy_actions(
    store: Store, artifacts: ArtifactStore, policy_id: str, body: ActRequest
) -> ActionsPublic:
    """What the policy suggests for each state of the request."""
    row = _ready(store, policy_id)
    model_id = PolicyRequest.read(row.request).model_id
    lookup = _lookup(artifacts, policy_id, model_id, body.xi)
    grid = lookup.grid
    vectors = body.vectors()
    widths = sorted({len(v) for v in vectors})
    if widths != [len(grid.dims)]:
        msg = (
            f"each state must have {len(grid.dims)} values (one per state key "
            f"{grid.names!r}), got lengths {widths!r}"
        )
        raise SpecError(msg, expected=len(grid.dims), found=widths)
    suggestions = lookup.lookup(vectors, fallback=body.fallback)
    data = [_act_result(v, s) for v, s in zip(vectors, suggestions, strict=True)]
    return ActionsPublic(data=data, count=len(data))


def _act_result(state: list[float], s: Suggestion) -> ActResult:
    return ActResult(
        state=state,
        cell=s.cell,
        index=list(s.index),
        clipped=s.clipped,
        visits=s.visits,
        supported=s.supported,
        deferred=s.deferred,
        probs=s.probs,
        action=s.action,
        action_value=s.action_value,
        q=s.q,
        sigma_q=s.sigma_q,
        q_u=s.q_u,
    )
