"""The request documents stored in each resource's row: what its task needs to run.

Each document is built when a resource is accepted (:mod:`service.ingest`,
:mod:`service.fitting`, :mod:`service.solving`), stored as JSON in the row, and validated
again when read back (by the task that runs it, by :mod:`service.convert`), so that the
modules share one typed shape instead of a dictionary read by key.
"""

from __future__ import annotations

from typing import Any, Self

from pydantic import BaseModel, ConfigDict

from core.spec import EstimatorSpec, GridSpec, LogSpec, SolveSpec

__all__ = ["DatasetRequest", "ModelRequest", "PolicyRequest"]


class _Document(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    @classmethod
    def read(cls, stored: dict[str, Any]) -> Self:
        """The document of a stored row, validated."""
        return cls.model_validate(stored)

    def stored(self) -> dict[str, Any]:
        """The document as the JSON object stored in the row."""
        return self.model_dump(mode="json")


class DatasetRequest(_Document):
    """How to parse a dataset's uploaded log, or its registered partitions.

    Attributes:
        spec: How the log is read.
        size_bytes: Size of the upload (or of all partitions), bytes.
        paths: A registered dataset's partitions, in order (absolute paths on shared storage);
            ``None`` for an upload (the dataset's ``source``).
        stamps: Each registered file's ``[size in bytes, mtime in ns]`` at registration, which
            a fit checks (None in datasets registered before stamps were recorded).
    """

    spec: LogSpec
    size_bytes: int
    paths: list[str] | None = None
    stamps: list[tuple[int, int]] | None = None


class ModelRequest(_Document):
    """How to fit a model on a dataset.

    Attributes:
        dataset_id: The dataset fitted on.
        grid: The grid as requested (None: the automatic grid).
        estimator: The estimator as requested.
        log: The dataset's log spec (it names the state keys and the action).
        dataset_rows: Rows of the dataset's table (all the parts fitted), for progress.
        parts: The dataset's partitions the model is fitted on, by number: the first upload
            is 0, appended parts follow; a registered dataset's files by position. None in
            models made before parts existed (fitted on the first upload's table).
    """

    dataset_id: str
    grid: GridSpec | None
    estimator: EstimatorSpec
    log: LogSpec
    dataset_rows: int
    parts: list[int] | None = None


class PolicyRequest(_Document):
    """How to solve a model into a policy.

    Attributes:
        model_id: The model solved.
        solve: The solve as requested.
    """

    model_id: str
    solve: SolveSpec
