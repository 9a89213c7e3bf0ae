"""Accepting a model: check the request against its dataset, fit now or as a job."""

from __future__ import annotations

import math
import shutil

from starlette.concurrency import run_in_threadpool

from core.errors import SpecError
from core.spec import Dim, DiscreteDim, EdgesDim, GridSpec, LogSpec
from service import catalog
from service.artifacts import resource_dir
from service.executor import JobExecutor
from service.job_context import WorkerContext
from service.schemas import ModelCreate
from service.settings import Settings
from service.store import ResourceRow, Store, new_id
from service.tasks import fit_dataset_model

__all__ = ["accept_model", "check_grid"]


def _bins(dim: Dim) -> int:
    """Bins the spec fixes before seeing data (a discrete dimension without values: 1)."""
    if isinstance(dim, EdgesDim):
        return len(dim.edges) - 1
    if isinstance(dim, DiscreteDim):
        return len(dim.values) if dim.values is not None else 1
    return dim.bins


def check_grid(grid: GridSpec, log: LogSpec, max_cells: int) -> None:
    """Reject a grid that does not match the log's state keys or is surely too large.

    Checked in the request, before any work: a grid whose bins alone exceed ``max_cells`` is
    refused with the same wording the fit would use. Discrete dimensions without listed values
    are sized by the data, so the fit checks those again.

    Raises:
        SpecError: Names do not match, or the grid has more than ``max_cells`` cells.
    """
    names = [d.name for d in grid.dims]
    unknown = [n for n in names if n not in log.state]
    uncovered = [s for s in log.state if s not in names]
    problems = []
    if unknown:
        problems.append(f"grid dimensions {unknown!r} are not state keys of the log {log.state!r}")
    if uncovered:
        problems.append(f"state keys {uncovered!r} have no grid dimension")
    if problems:
        raise SpecError("; ".join(problems), unknown=unknown, uncovered=uncovered)
    bins = [_bins(d) for d in grid.dims]
    cells = math.prod(bins)
    if cells > max_cells:
        sizes = " x ".join(str(b) for b in bins)
        msg = (
            f"the grid has {cells} cells ({sizes}), more than the limit of {max_cells}; "
            "use fewer bins"
        )
        raise SpecError(msg, cells=cells, limit=max_cells)


async def accept_model(
    body: ModelCreate,
    *,
    store: Store,
    settings: Settings,
    executor: JobExecutor,
    context: WorkerContext,
) -> ResourceRow:
    """Create a model of a ready dataset: fit inline when the dataset is small, else a job.

    Returns:
        The new row: ``ready`` with its summary, or ``processing`` with a queued job.
    """
    dataset = catalog.require_ready(
        store, "dataset", body.dataset_id, purpose="to fit a model on it"
    )
    log = LogSpec.model_validate(dataset.request["spec"])
    check_grid(body.grid, log, settings.max_cells)
    rows = int((dataset.summary or {}).get("rows", 0))
    document = {
        "dataset_id": dataset.id,
        "grid": body.grid.model_dump(mode="json"),
        "estimator": body.estimator.model_dump(mode="json"),
        "log": dataset.request["spec"],
        "dataset_rows": rows,
    }
    model_id = new_id("model")
    if rows > settings.inline_rows:
        return catalog.create_with_job(
            store,
            executor,
            "model",
            model_id,
            job_kind="fit",
            parent_id=dataset.id,
            request=document,
        )
    try:
        summary = await run_in_threadpool(fit_dataset_model, context, model_id, document, None)
        return catalog.create_ready(
            store, "model", model_id, parent_id=dataset.id, request=document, summary=summary
        )
    except BaseException:
        shutil.rmtree(resource_dir(settings.data_dir, "model", model_id), ignore_errors=True)
        raise
