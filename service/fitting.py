"""Accepting a model: check the request against its dataset, fit now or as a job."""

from __future__ import annotations

from starlette.concurrency import run_in_threadpool

from core.errors import SpecError
from core.grid import check_cell_count
from core.spec import GridMismatch, GridSpec, LogSpec
from service import catalog
from service.artifacts import resource_key
from service.documents import DatasetRequest, ModelRequest
from service.executor import JobExecutor
from service.job_context import WorkerContext
from service.partitioned_fit import fitted_parts
from service.schemas import ModelCreate
from service.settings import Settings
from service.store import ResourceRow, Store, new_id
from service.tasks import fit_dataset_model

__all__ = ["accept_model", "check_grid"]


def check_grid(grid: GridSpec, log: LogSpec, max_cells: int) -> None:
    """Reject a grid that does not match the log's state keys or is surely too large.

    Checked in the request, before any work, by the rules the fit applies
    (:class:`core.spec.GridMismatch`, :func:`core.grid.cells.check_cell_count`). Discrete
    dimensions without listed values are sized by the data, so the fit checks those again.

    Raises:
        SpecError: Names do not match, or the grid has more than ``max_cells`` cells.
    """
    mismatch = GridMismatch.of(grid, log)
    if mismatch.problems:
        msg = "; ".join(mismatch.problems)
        raise SpecError(msg, unknown=mismatch.unknown, uncovered=mismatch.uncovered)
    check_cell_count([d.min_size() for d in grid.dims], max_cells)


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
    log = DatasetRequest.read(dataset.request).spec
    if body.grid is not None:
        check_grid(body.grid, log, settings.max_cells)
    numbers, rows = fitted_parts(store, dataset)
    document = ModelRequest(
        dataset_id=dataset.id,
        grid=body.grid,
        estimator=body.estimator,
        log=log,
        dataset_rows=rows,
        parts=numbers,
    )
    model_id = new_id("model")
    if rows > settings.inline_rows:
        return catalog.create_with_job(
            store,
            executor,
            "model",
            model_id,
            job_kind="fit",
            parent_id=dataset.id,
            request=document.stored(),
        )
    try:
        summary = await run_in_threadpool(fit_dataset_model, context, model_id, document, None)
        return catalog.create_ready(
            store,
            "model",
            model_id,
            parent_id=dataset.id,
            request=document.stored(),
            summary=summary,
        )
    except BaseException:
        settings.artifacts.delete(resource_key("model", model_id))
        raise
