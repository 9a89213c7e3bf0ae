"""The work behind each resource: ingest a log, fit a model, solve a policy.

Each task reads its inputs from the artifact store, calls one :mod:`core` function, writes
its artifacts atomically and returns the summary that goes into the resource's row (the
caller commits the row only after the task returned, so a ready row always has its
artifacts). Tasks run in a worker (as jobs) or, for small inputs, in a request thread.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from pydantic import ValidationError

from core import table
from core.errors import LogReadError
from core.grid import Grid
from core.logs import LogStats, read_log
from core.partitions import merge_stats, read_partitions
from core.pipeline import FittedModel, fit_model, solve_model
from core.report import Report
from core.report.assemble import coverage_warnings
from core.spec import LogSpec
from core.stages import READ, fit_stages
from service.artifact_store import ArtifactStore
from service.artifacts import ARRAYS, METADATA, REPORT, SOURCE, TABLE, part_key, resource_key
from service.dask_sweep import worker_sweep
from service.documents import DatasetRequest, ModelRequest, PolicyRequest
from service.errors import Conflict, NotFound
from service.ingest_limits import ingest_limits
from service.job_context import Progress, ProgressReporter, WorkerContext
from service.partitioned_fit import fit_partitioned, partition_paths
from service.resources import TARGET_KIND
from service.schemas import Coverage, DatasetSummary, ModelSummary, TimeRange
from service.store import Store

__all__ = [
    "fit_dataset_model",
    "ingest_dataset",
    "load_grid",
    "load_model",
    "load_report",
    "load_report_bytes",
    "run_task",
    "solve_policy",
]


def _parquet_source(path: Path, chunk_rows: int) -> Callable[[], Iterator[pd.DataFrame]]:
    def source() -> Iterator[pd.DataFrame]:
        with pq.ParquetFile(path) as parquet:
            for batch in parquet.iter_batches(batch_size=chunk_rows):
                yield batch.to_pandas()

    return source


def _scrubbed(err: LogReadError, path: Path) -> LogReadError:
    """The same error without the server-side path of the upload (clients never see it)."""
    text = str(path)
    fields = {k: _UPLOAD if v == text else v for k, v in err.fields.items()}
    return type(err)(err.message.replace(text, _UPLOAD), **fields)


_UPLOAD = "the uploaded log"


def ingest_dataset(
    context: WorkerContext,
    dataset_id: str,
    request: DatasetRequest,
    progress: Progress | None,
    *,
    prefix: str | None = None,
) -> dict[str, Any]:
    """Parse a dataset's uploaded log (or its registered partitions) into its canonical table.

    Progress is reported per chunk as ``k / (k + 10)`` after ``k`` chunks: the reader does not
    know the number of rows in advance, and this stays monotone and below 1.

    Args:
        context: The worker's context.
        dataset_id: The dataset.
        request: Its request document.
        progress: Progress callback (None inline).
        prefix: The store folder where the upload (``source``) is and the table goes: an
            appended part's (:func:`~service.artifacts.part_key`); by default the dataset's.

    Returns:
        The :class:`~service.schemas.DatasetSummary` as a JSON object.
    """
    artifacts = context.artifacts
    if prefix is None:
        prefix = resource_key("dataset", dataset_id)
    spec = request.spec
    stats = LogStats()
    parts: list[LogStats] = []
    # An upload is parsed from a local file (on a remote store, the read cache's copy); a
    # registered dataset from its partitions, named in errors (the client chose them).
    source = None
    if request.paths is None:
        source = artifacts.local_path(f"{prefix}/{SOURCE}")
    limits = ingest_limits(context.ingest_memory_bytes, context.ingest_seconds, file=_UPLOAD)
    if progress is not None:
        progress.stage(READ)
    table_key = f"{prefix}/{TABLE}"
    with artifacts.writing(table_key) as tmp, limits as check:
        writer: pq.ParquetWriter | None = None
        try:
            chunks = (
                read_log(source, spec, chunk_rows=context.chunk_rows, stats=stats)
                if source is not None
                else read_partitions(
                    request.paths or [], spec, chunk_rows=context.chunk_rows, stats=parts
                )
            )
            for k, chunk in enumerate(chunks, start=1):
                check()
                batch = pa.Table.from_pandas(chunk, preserve_index=False)
                if writer is None:
                    writer = pq.ParquetWriter(tmp, batch.schema)
                writer.write_table(batch)
                if progress is not None:
                    progress(k / (k + 10))
        except LogReadError as err:
            if source is None:
                raise
            raise _scrubbed(err, source) from None
        finally:
            if writer is not None:
                writer.close()
    if request.paths is not None:
        stats = merge_stats(parts)
    return _dataset_summary(stats, spec)


def _dataset_summary(stats: LogStats, spec: LogSpec) -> dict[str, Any]:
    details = stats.to_dict()
    # The server-side path of the upload is no business of the client's.
    details.pop("path", None)
    time_range = None
    if details["time_min"] is not None and details["time_max"] is not None:
        time_range = TimeRange(start=details["time_min"], end=details["time_max"])
    summary = DatasetSummary(
        rows=stats.rows,
        transitions=stats.transitions,
        episodes=stats.episodes,
        columns=table.canonical_columns(spec.state),
        fields=stats.columns,
        time_range=time_range,
        dropped_rows=stats.dropped_rows,
        warnings=list(stats.warnings),
        stats=details,
    )
    return summary.model_dump(mode="json")


def fit_dataset_model(
    context: WorkerContext, model_id: str, request: ModelRequest, progress: Progress | None
) -> dict[str, Any]:
    """Fit a model on its dataset and store it as npz + JSON.

    A single-file dataset is fitted from its canonical table; a partitioned one (appended
    parts, registered files) partition by partition (:mod:`service.partitioned_fit`).
    Progress: the pass that fits the grid (when the spec needs the data) is the first half,
    the counting pass the second, each by rows read over the dataset's rows (by partitions
    counted, when partitioned).

    Returns:
        The :class:`~service.schemas.ModelSummary` as a JSON object.
    """
    artifacts = context.artifacts
    total = max(request.dataset_rows, 1)

    def on_rows(stage: str, rows: int) -> None:
        if progress is not None:
            progress((0.0 if stage == "grid" else 0.5) + 0.5 * min(rows / total, 1.0))

    paths = partition_paths(context, request)
    if paths is not None:
        model = fit_partitioned(context, paths, request, progress)
    else:
        parquet = artifacts.local_path(resource_key("dataset", request.dataset_id, TABLE))
        model = fit_model(
            _parquet_source(parquet, context.chunk_rows),
            request.log,
            request.grid,
            request.estimator,
            progress=on_rows if progress is None else fit_stages(progress.stage, on_rows),
            max_cells=context.max_cells,
        )
    artifacts.write_npz(resource_key("model", model_id, ARRAYS), model.to_arrays())
    artifacts.write_json(resource_key("model", model_id, METADATA), model.to_metadata())
    return _model_summary(model)


def _model_summary(model: FittedModel) -> dict[str, Any]:
    grid, cov, t = model.grid, model.coverage, model.tally
    visited_pairs = cov.pair_visits[cov.pair_visits > 0]
    cell_visits = cov.cell_visits[cov.visited]
    coverage = Coverage(
        cells=grid.n_cells,
        visited_cells=cov.n_visited,
        transitions=model.counts.n_transitions,
        per_action=[int(v) for v in cov.pair_visits.sum(axis=0)],
        per_visited_cell_min=int(cell_visits.min()) if cell_visits.size else 0,
        per_visited_cell_median=float(np.median(cell_visits)) if cell_visits.size else 0.0,
        per_visited_pair_min=int(visited_pairs.min()) if visited_pairs.size else 0,
        pairs_untried=int(cov.untried.sum()),
        unvisited_neighbours=int(cov.unvisited_neighbours.size),
        clipped={d.name: int(n) for d, n in zip(grid.dims, t.clipped, strict=True)},
        clipped_rows=t.clipped_rows,
    )
    summary = ModelSummary(
        cells=grid.n_cells,
        actions=grid.n_actions,
        shape=list(grid.shape),
        edges={d.name: d.points.tolist() for d in grid.dims},
        action_values=grid.action.centres().tolist(),
        coverage=coverage,
        warnings=[w.message for w in coverage_warnings(model)],
    )
    return summary.model_dump(mode="json")


def load_grid(artifacts: ArtifactStore, model_id: str) -> Grid:
    """The fitted grid of a stored model (reads only the grid's arrays from the npz)."""
    metadata = json.loads(artifacts.read_bytes(resource_key("model", model_id, METADATA)))
    arrays_path = artifacts.local_path(resource_key("model", model_id, ARRAYS))
    with np.load(arrays_path, allow_pickle=False) as arrays:
        return Grid.from_parts(arrays, metadata["grid"])


def load_model(artifacts: ArtifactStore, model_id: str) -> FittedModel:
    """A stored model, whole (grid, counts, episode records)."""
    metadata = json.loads(artifacts.read_bytes(resource_key("model", model_id, METADATA)))
    arrays_path = artifacts.local_path(resource_key("model", model_id, ARRAYS))
    with np.load(arrays_path, allow_pickle=False) as npz:
        arrays = {name: npz[name] for name in npz.files}
    return FittedModel.from_parts(arrays, metadata)


def solve_policy(
    context: WorkerContext, policy_id: str, request: PolicyRequest, progress: Progress | None
) -> dict[str, Any]:
    """Solve a stored model and store the report as JSON.

    Returns:
        A small summary for the row: ξ values, whether every solve converged.
    """
    model = load_model(context.artifacts, request.model_id)
    # On a Dask worker the sweep's solves fan out over the cluster (service/dask_sweep.py).
    report = solve_model(
        model,
        request.solve,
        progress=progress,
        stage=None if progress is None else progress.stage,
        sweep=worker_sweep(),
    )
    report_key = resource_key("policy", policy_id, REPORT)
    context.artifacts.write_json(report_key, report.model_dump(mode="json"))
    return {
        "xi": [s.xi for s in report.solutions],
        "converged": all(s.convergence.converged for s in report.solutions),
    }


def load_report_bytes(artifacts: ArtifactStore, policy_id: str) -> bytes:
    """The stored report's JSON, as written (served without re-encoding)."""
    return artifacts.read_bytes(resource_key("policy", policy_id, REPORT))


def load_report(artifacts: ArtifactStore, policy_id: str) -> Report:
    """The stored report, validated.

    Raises:
        Conflict: The report was written by an earlier SigmaQ whose report schema this one
            no longer reads (before the improvement block, report version 2): solve again.
    """
    raw = load_report_bytes(artifacts, policy_id)
    try:
        return Report.model_validate_json(raw)
    except ValidationError:
        msg = (
            f"the report of policy {policy_id!r} was written by an earlier SigmaQ version and "
            "cannot be read as a current report; its JSON is still served by GET "
            f"/v1/policies/{policy_id}; solve the model again for a policy that act and the "
            "HTML page can use"
        )
        raise Conflict(msg) from None


def run_task(
    context: WorkerContext, kind: str, target_id: str, reporter: ProgressReporter
) -> dict[str, Any]:
    """Run the task of a job: read the target's request document and dispatch on ``kind``.

    Raises:
        NotFound: The target resource no longer exists (deleted while queued).
    """
    row = Store(context.db_path).get(TARGET_KIND[kind], target_id)
    if row is None:
        msg = f"{TARGET_KIND[kind]} {target_id!r} was deleted before its job ran"
        raise NotFound(msg)
    if kind == "ingest":
        return ingest_dataset(context, target_id, DatasetRequest.read(row.request), reporter)
    if kind == "append":
        prefix = part_key(target_id, reporter.job_id)
        request = DatasetRequest.read(row.request)
        return ingest_dataset(context, target_id, request, reporter, prefix=prefix)
    if kind == "fit":
        return fit_dataset_model(context, target_id, ModelRequest.read(row.request), reporter)
    return solve_policy(context, target_id, PolicyRequest.read(row.request), reporter)
