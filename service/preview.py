"""The first rows of a dataset's canonical table, read from its Parquet artifact."""

from __future__ import annotations

import math

import pyarrow.parquet as pq

from service.artifact_store import ArtifactStore
from service.artifacts import TABLE, resource_key
from service.schemas import Preview

__all__ = ["preview_table"]


def _cell(value: float | int | bool | None) -> float | int | bool | None:
    # The canonical table holds only ints, floats and bools; JSON has no NaN.
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def preview_table(artifacts: ArtifactStore, dataset_id: str, rows: int) -> Preview:
    """The first ``rows`` rows (NaN shown as null) and the table's total row count.

    Reads only as many row groups as needed, never the whole table.
    """
    path = artifacts.local_path(resource_key("dataset", dataset_id, TABLE))
    with pq.ParquetFile(path) as parquet:
        total = parquet.metadata.num_rows
        columns = parquet.schema_arrow.names
        batch = next(parquet.iter_batches(batch_size=rows), None)
    records = [] if batch is None else batch.to_pylist()
    shown = [[_cell(record[c]) for c in columns] for record in records]
    return Preview(columns=columns, rows=shown, count=len(shown), total_rows=total)
