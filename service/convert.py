"""Store rows to ``…Public`` schemas (the only place that knows both shapes)."""

from __future__ import annotations

from service.documents import DatasetRequest, ModelRequest, PolicyRequest
from service.schemas import (
    DatasetParts,
    DatasetPublic,
    DatasetSummary,
    JobPublic,
    ModelPublic,
    ModelSummary,
    PartPublic,
    PolicyPublic,
    Problem,
)
from service.store import JobRow, PartRow, ResourceRow

__all__ = ["dataset_parts", "dataset_public", "job_public", "model_public", "policy_public"]


def _problem(error: dict[str, object] | None) -> Problem | None:
    return None if error is None else Problem.model_validate(error)


def job_public(row: JobRow) -> JobPublic:
    """The API view of a job row."""
    return JobPublic(
        id=row.id,
        kind=row.kind,
        target_id=row.target_id,
        status=row.status,
        progress=row.progress,
        iteration=row.iteration,
        residual=row.residual,
        stage=row.stage,
        error=_problem(row.error),
        cancel_requested=row.cancel_requested,
        created_at=row.created_at,
        started_at=row.started_at,
        finished_at=row.finished_at,
    )


def _part(number: int, row: PartRow | ResourceRow, size_bytes: int) -> PartPublic:
    summary = row.summary or {}
    return PartPublic(
        number=number,
        status=row.status,
        job_id=row.job_id,
        created_at=row.created_at,
        size_bytes=size_bytes,
        rows=summary.get("rows"),
        episodes=summary.get("episodes"),
        error=_problem(row.error),
    )


def dataset_parts(row: ResourceRow, parts: list[PartRow]) -> DatasetParts | None:
    """The parts of a dataset: its first upload as part 0, then ``parts`` (None if registered)."""
    request = DatasetRequest.read(row.request)
    if request.paths is not None:
        return None
    data = [_part(0, row, request.size_bytes), *(_part(p.number, p, p.size_bytes) for p in parts)]
    ready = [p for p in data if p.status == "ready"]
    return DatasetParts(
        count=len(data), ready=len(ready), rows=sum(p.rows or 0 for p in ready), data=data
    )


def dataset_public(row: ResourceRow, parts: list[PartRow] | None = None) -> DatasetPublic:
    """The API view of a dataset row, with the parts appended to it (``parts``, by number)."""
    request = DatasetRequest.read(row.request)
    return DatasetPublic(
        id=row.id,
        created_at=row.created_at,
        status=row.status,
        job_id=row.job_id,
        size_bytes=request.size_bytes,
        spec=request.spec,
        summary=None if row.summary is None else DatasetSummary.model_validate(row.summary),
        error=_problem(row.error),
        parts=dataset_parts(row, parts or []),
    )


def model_public(row: ResourceRow) -> ModelPublic:
    """The API view of a model row."""
    request = ModelRequest.read(row.request)
    return ModelPublic(
        id=row.id,
        created_at=row.created_at,
        status=row.status,
        job_id=row.job_id,
        dataset_id=request.dataset_id,
        grid=request.grid,
        estimator=request.estimator,
        parts=request.parts,
        summary=None if row.summary is None else ModelSummary.model_validate(row.summary),
        error=_problem(row.error),
    )


def policy_public(row: ResourceRow) -> PolicyPublic:
    """The API view of a policy row."""
    request = PolicyRequest.read(row.request)
    return PolicyPublic(
        id=row.id,
        created_at=row.created_at,
        status=row.status,
        job_id=row.job_id,
        model_id=request.model_id,
        solve=request.solve,
        error=_problem(row.error),
    )
