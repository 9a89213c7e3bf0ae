"""Request and response schemas of the HTTP API: a ``…Create``/``…Public`` family per resource.

The specifications themselves (log, grid, estimator, solve) are the models of
:mod:`core.spec`, reused here, never redefined. List endpoints answer ``{data, count}``, where
``count`` is the total number of items (not the page's). Numpy values never leave this module
unconverted: the summaries below hold plain floats and lists only.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from core.report import CellPolicy
from core.spec import EstimatorSpec, GridSpec, LogSpec, SolveSpec
from service.resources import JobKind, JobStatus, ResourceStatus

__all__ = [
    "CellCoverage",
    "CellsCoverage",
    "Coverage",
    "DatasetParts",
    "DatasetPublic",
    "DatasetSummary",
    "DatasetsPublic",
    "Health",
    "JobPublic",
    "JobsPublic",
    "ModelCreate",
    "ModelPublic",
    "ModelSummary",
    "ModelsPublic",
    "PartPublic",
    "PoliciesPublic",
    "PolicyAccepted",
    "PolicyCreate",
    "PolicyPublic",
    "PolicyTable",
    "PolicyTableRow",
    "Preview",
    "Problem",
    "Schema",
    "TimeRange",
    "problem_response",
]

_STATUS = Field(
    description=(
        "'processing' while its job runs, then 'ready' (artifacts available) or 'failed' "
        "(see 'error')."
    ),
    examples=["ready"],
)
_JOB_ID = Field(
    default=None,
    description="The job that produces this resource (poll GET /v1/jobs/{id}); null if none.",
    examples=["jb_5e0c1d2f3a4b5c6d"],
)
_LOG_EXAMPLE = {"format": "csv", "state": ["level"], "action": "valve", "reward": "reward"}
_GRID_EXAMPLE = {"dims": [{"name": "level", "kind": "uniform", "bins": 6}]}
_ESTIMATOR_EXAMPLE = {
    "transitions": {"kind": "dirichlet", "alpha": 1.0},
    "rewards": {"kind": "mean"},
}
_SOLVE_EXAMPLE = {"xi": 1.0, "gamma": 0.99, "method": "full", "policy": "stochastic"}
_CREATED = Field(
    description="Creation time, ISO 8601 UTC.", examples=["2026-12-13T05:00:00.000000+00:00"]
)


class Schema(BaseModel):
    """Base of every API schema: unknown fields and non-finite numbers are refused."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Problem(Schema):
    """An error, as ``application/problem+json`` (RFC 9457), with extension members."""

    model_config = ConfigDict(extra="allow")

    type: str = Field(
        description="URI of the problem type.", examples=["urn:sigmaq:problem:not-found"]
    )
    title: str = Field(description="Short summary of the problem type.", examples=["Not found"])
    status: int = Field(description="HTTP status code.", examples=[404])
    detail: str = Field(
        description="What went wrong and what to do about it.",
        examples=["no dataset with id 'ds_0123456789abcdef'"],
    )
    instance: str | None = Field(
        default=None,
        description="The request path (or job) the problem occurred in.",
        examples=["/v1/datasets/ds_0123456789abcdef"],
    )


def problem_response(description: str) -> dict[str, Any]:
    """An OpenAPI response entry: ``description``, body ``application/problem+json``."""
    schema = {"$ref": "#/components/schemas/Problem"}
    return {"description": description, "content": {"application/problem+json": {"schema": schema}}}


class Health(Schema):
    """Liveness of the service."""

    status: Literal["ok"] = Field(
        description="Always 'ok' when the service answers.", examples=["ok"]
    )
    schema_version: int = Field(description="Version of the metadata schema.", examples=[1])


# --- jobs -----------------------------------------------------------------------------------


class JobPublic(Schema):
    """A job: ingest of a large upload, a model fit, or a solve."""

    id: str = Field(description="Job id.", examples=["jb_5e0c1d2f3a4b5c6d"])
    kind: JobKind = Field(description="What the job does.", examples=["solve"])
    target_id: str = Field(
        description="The dataset, model or policy the job produces.",
        examples=["po_9a8b7c6d5e4f3a2b"],
    )
    status: JobStatus = Field(description="Where the job is.", examples=["running"])
    progress: float = Field(ge=0.0, le=1.0, description="Fraction done.", examples=[0.4])
    stage: str | None = Field(
        default=None,
        description=(
            "What the job is doing now: read (ingest), grid and count (fit), then fit, "
            "'solve ξ k of n' (or 'solve ξ 1-n of n' when the improvement method chooses the "
            "sweep at once), evaluate and check (solve); null before its first stage."
        ),
        examples=["solve ξ 2 of 3"],
    )
    iteration: int | None = Field(
        default=None, description="Solver iteration (solves only).", examples=[120]
    )
    residual: float | None = Field(
        default=None,
        description="Residual of the last solver iteration (solves only).",
        examples=[3.2e-6],
    )
    error: Problem | None = Field(
        default=None, description="Why the job failed or was cancelled.", examples=[None]
    )
    cancel_requested: bool = Field(
        description="Whether cancellation was requested.", examples=[False]
    )
    created_at: str = _CREATED
    started_at: str | None = Field(
        default=None,
        description="When a worker picked it up.",
        examples=["2026-12-13T05:00:01.000000+00:00"],
    )
    finished_at: str | None = Field(default=None, description="When it ended.", examples=[None])


class JobsPublic(Schema):
    """A page of jobs."""

    data: list[JobPublic] = Field(description="The jobs on this page, oldest first.")
    count: int = Field(description="Total number of jobs.", examples=[1])


# --- datasets -------------------------------------------------------------------------------


class TimeRange(Schema):
    """First and last log time, in seconds."""

    start: float = Field(description="Earliest time in the log, seconds.", examples=[0.0])
    end: float = Field(description="Latest time in the log, seconds.", examples=[3600.0])


class DatasetSummary(Schema):
    """What the parsed log holds."""

    rows: int = Field(description="Rows of the canonical table.", examples=[10000])
    transitions: int = Field(
        description="Rows that carry a transition (state, action, reward, successor).",
        examples=[9990],
    )
    episodes: int = Field(description="Number of episodes.", examples=[10])
    columns: list[str] = Field(
        description="Columns of the canonical table.",
        examples=[["episode", "step", "time", "s.level", "action", "reward", "ns.level"]],
    )
    fields: list[str] = Field(
        description="Keys read from the log (CSV columns or MCAP field paths), in spec order.",
        examples=[["level", "valve", "reward"]],
    )
    time_range: TimeRange | None = Field(
        default=None,
        description="Span of the log's time key; null without one.",
        examples=[{"start": 0.0, "end": 3600.0}],
    )
    dropped_rows: int = Field(
        description="Rows dropped as invalid (with invalid: drop).", examples=[0]
    )
    warnings: list[str] = Field(description="Things worth knowing about the data.", examples=[[]])
    stats: dict[str, Any] = Field(
        description="Every statistic the reader collected (core.logs.LogStats).",
        examples=[{"rows": 10000}],
    )


class PartPublic(Schema):
    """One partition of a dataset: its first upload (number 0) or a part appended later."""

    number: int = Field(description="Its number: 0 is the first upload.", examples=[1])
    status: ResourceStatus = _STATUS
    job_id: str | None = _JOB_ID
    created_at: str = _CREATED
    size_bytes: int = Field(description="Size of the uploaded file.", examples=[1048576])
    rows: int | None = Field(
        description="Rows of its canonical table (null until ready).", examples=[10000]
    )
    episodes: int | None = Field(
        description="Episodes in it (null until ready); none continues into another part.",
        examples=[10],
    )
    error: Problem | None = Field(default=None, description="Why parsing failed.", examples=[None])


class DatasetParts(Schema):
    """The partitions of an uploaded dataset (POST /v1/datasets/{id}/parts appends one)."""

    count: int = Field(description="Number of parts, every status.", examples=[2])
    ready: int = Field(description="Parts ready: what a new model is fitted on.", examples=[2])
    rows: int = Field(description="Rows of the ready parts together.", examples=[20000])
    data: list[PartPublic] = Field(description="The parts by number.")


class DatasetPublic(Schema):
    """An uploaded log and, once parsed, its summary."""

    id: str = Field(description="Dataset id.", examples=["ds_3f9a0c2e1b7d4a65"])
    created_at: str = _CREATED
    status: ResourceStatus = _STATUS
    job_id: str | None = _JOB_ID
    size_bytes: int = Field(description="Size of the uploaded file.", examples=[1048576])
    spec: LogSpec = Field(description="How the log is read.", examples=[_LOG_EXAMPLE])
    summary: DatasetSummary | None = Field(
        default=None, description="What the log holds (once ready)."
    )
    error: Problem | None = Field(default=None, description="Why parsing failed.", examples=[None])
    parts: DatasetParts | None = Field(
        default=None,
        description=(
            "Its partitions: the first upload (part 0), then the appended parts, each its own "
            "recording; 'summary' describes part 0. Null for a registered dataset, whose "
            "files are fixed and described together by 'summary'."
        ),
    )


class DatasetsPublic(Schema):
    """A page of datasets."""

    data: list[DatasetPublic] = Field(description="The datasets on this page, oldest first.")
    count: int = Field(description="Total number of datasets.", examples=[1])


class Preview(Schema):
    """The first rows of a dataset's canonical table."""

    columns: list[str] = Field(
        description="Column names.", examples=[["episode", "step", "s.level"]]
    )
    rows: list[list[float | int | bool | None]] = Field(
        description="Rows, in table order; NaN is null.", examples=[[[0, 0, 1.5]]]
    )
    count: int = Field(description="Number of rows shown.", examples=[1])
    total_rows: int = Field(description="Rows in the whole table.", examples=[10000])


# --- models ---------------------------------------------------------------------------------


class ModelCreate(Schema):
    """Discretise a dataset with a grid and fit an estimator on it."""

    dataset_id: str = Field(description="The dataset to fit on.", examples=["ds_3f9a0c2e1b7d4a65"])
    grid: GridSpec | None = Field(
        default=None,
        description=(
            "How to discretise the state (and action); default an automatic grid (few distinct "
            "values kept, equal-frequency bins otherwise, at most 4096 cells and one per 20 "
            "rows; the summary's edges are the ones chosen)."
        ),
        examples=[_GRID_EXAMPLE],
    )
    estimator: EstimatorSpec = Field(
        default_factory=EstimatorSpec,
        description="How to estimate P and R with uncertainty.",
        examples=[_ESTIMATOR_EXAMPLE],
    )


class Coverage(Schema):
    """How well the data cover the grid."""

    cells: int = Field(description="Cells of the grid.", examples=[36])
    visited_cells: int = Field(description="Cells with at least one transition.", examples=[30])
    transitions: int = Field(description="Transitions counted.", examples=[9990])
    per_action: list[int] = Field(
        description="Transitions per action index.", examples=[[5000, 4990]]
    )
    per_visited_cell_min: int = Field(
        description="Fewest transitions from a visited cell.", examples=[4]
    )
    per_visited_cell_median: float = Field(
        description="Median transitions from a visited cell.", examples=[250.0]
    )
    per_visited_pair_min: int = Field(
        description="Fewest transitions of a tried (cell, action) pair.", examples=[1]
    )
    pairs_untried: int = Field(
        description="(cell, action) pairs never tried in visited cells.", examples=[12]
    )
    unvisited_neighbours: int = Field(
        description="Unvisited cells that border visited ones.", examples=[3]
    )
    clipped: dict[str, int] = Field(
        description="State values outside the edges (clipped to the border), per dimension.",
        examples=[{"level": 0}],
    )
    clipped_rows: int = Field(
        description="Rows with at least one clipped state value.", examples=[0]
    )


class ModelSummary(Schema):
    """What was fitted."""

    cells: int = Field(description="Number of grid cells S.", examples=[36])
    actions: int = Field(description="Number of actions A.", examples=[2])
    shape: list[int] = Field(description="Bins per state dimension.", examples=[[6, 6]])
    edges: dict[str, list[float]] = Field(
        description=(
            "Resolved bin edges per state dimension (the values, for a discrete dimension)."
        ),
        examples=[{"level": [0.0, 0.5, 1.0]}],
    )
    action_values: list[float] = Field(
        description="Per action index, the logged action code (or the bin centre).",
        examples=[[0.0, 1.0]],
    )
    coverage: Coverage = Field(description="How well the data cover the grid.")
    warnings: list[str] = Field(description="Things worth knowing about the fit.", examples=[[]])


class CellCoverage(Schema):
    """The data in one grid cell."""

    cell: int = Field(description="Row-major cell id.", examples=[14])
    index: list[int] = Field(description="Bin index per dimension.", examples=[[2, 2]])
    bounds: list[tuple[float, float]] = Field(
        description="(low, high) per dimension; (v, v) for a discrete value v.",
        examples=[[[100.0, 110.0], [0.1, 0.3]]],
    )
    visits: int = Field(description="Transitions observed from this cell.", examples=[250])
    action_visits: list[int] = Field(
        description="Transitions observed per action index.", examples=[[120, 130]]
    )


class CellsCoverage(Schema):
    """A page of cells with their observation counts, in cell-id order."""

    data: list[CellCoverage] = Field(description="The cells on this page.")
    count: int = Field(description="Total number of cells.", examples=[36])


class ModelPublic(Schema):
    """A fitted model."""

    id: str = Field(description="Model id.", examples=["md_7b6a5c4d3e2f1a0b"])
    created_at: str = _CREATED
    status: ResourceStatus = _STATUS
    job_id: str | None = _JOB_ID
    dataset_id: str = Field(
        description="The dataset it was fitted on.", examples=["ds_3f9a0c2e1b7d4a65"]
    )
    grid: GridSpec | None = Field(
        description="The grid as requested (null: the automatic grid).", examples=[_GRID_EXAMPLE]
    )
    estimator: EstimatorSpec = Field(
        description="The estimator as requested.", examples=[_ESTIMATOR_EXAMPLE]
    )
    parts: list[int] | None = Field(
        default=None,
        description=(
            "The dataset's parts it was fitted on, by number (0: the first upload; a registered "
            "dataset's files by position); parts appended later are not in it, a new model is. "
            "Null for models made before parts existed (fitted on part 0)."
        ),
        examples=[[0, 1]],
    )
    summary: ModelSummary | None = Field(default=None, description="What was fitted (once ready).")
    error: Problem | None = Field(default=None, description="Why the fit failed.", examples=[None])


class ModelsPublic(Schema):
    """A page of models."""

    data: list[ModelPublic] = Field(description="The models on this page, oldest first.")
    count: int = Field(description="Total number of models.", examples=[1])


# --- policies -------------------------------------------------------------------------------


class PolicyCreate(SolveSpec):
    """Solve a model for a certain-optimal policy: the solve spec plus the model id."""

    model_id: str = Field(description="The model to solve.", examples=["md_7b6a5c4d3e2f1a0b"])

    def solve_spec(self) -> SolveSpec:
        """The :class:`core.spec.SolveSpec` part of the request."""
        return SolveSpec.model_validate(self.model_dump(exclude={"model_id"}))


class PolicyPublic(Schema):
    """A policy resource (its report is at GET /v1/policies/{id})."""

    id: str = Field(description="Policy id.", examples=["po_9a8b7c6d5e4f3a2b"])
    created_at: str = _CREATED
    status: ResourceStatus = _STATUS
    job_id: str | None = _JOB_ID
    model_id: str = Field(description="The model it solves.", examples=["md_7b6a5c4d3e2f1a0b"])
    solve: SolveSpec = Field(description="The solve as requested.", examples=[_SOLVE_EXAMPLE])
    error: Problem | None = Field(
        default=None, description="Why the solve failed.", examples=[None]
    )


class PolicyAccepted(Schema):
    """The answer to POST /v1/policies: the solve runs as a job."""

    id: str = Field(description="Policy id.", examples=["po_9a8b7c6d5e4f3a2b"])
    job_id: str = Field(
        description="The solve job; poll GET /v1/jobs/{job_id}.", examples=["jb_5e0c1d2f3a4b5c6d"]
    )
    status: ResourceStatus = _STATUS


class PoliciesPublic(Schema):
    """A page of policies."""

    data: list[PolicyPublic] = Field(description="The policies on this page, oldest first.")
    count: int = Field(description="Total number of policies.", examples=[1])


class PolicyTableRow(CellPolicy):
    """The policy in one cell for one ξ (the JSON form of the CSV policy table)."""

    xi: float = Field(description="ξ of the solution this row belongs to.", examples=[1.0])


class PolicyTable(Schema):
    """The policy table: one row per (ξ, cell), solutions in request order."""

    data: list[PolicyTableRow] = Field(description="The rows (of this page).")
    count: int = Field(description="Rows that match the filters, before paging.", examples=[36])
