"""Download of a dataset's canonical transition table: the Parquet the ingest wrote, or CSV.

The Parquet file is sent from disk as it is. The CSV is written from the Parquet file one
batch at a time while it streams, so neither form holds the whole table in memory.
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from pathlib import Path
from typing import Literal

import pyarrow.csv as pacsv
import pyarrow.parquet as pq
from fastapi import Response
from fastapi.responses import FileResponse, StreamingResponse

from service.artifact_store import ArtifactStore
from service.artifacts import TABLE, resource_key
from service.etags import etag_of, matches, not_modified
from service.policy_exports import PARQUET_MEDIA_TYPE

__all__ = ["CSV_BATCH_ROWS", "TableFormat", "dataset_table"]

TableFormat = Literal["parquet", "csv"]

CSV_BATCH_ROWS = 65_536
"""Rows converted to CSV at a time (a few MB of text for a wide table)."""


def _csv_chunks(path: Path) -> Iterator[bytes]:
    with pq.ParquetFile(path) as parquet:
        schema = parquet.schema_arrow
        batches = parquet.iter_batches(batch_size=CSV_BATCH_ROWS)
        first = True
        for batch in batches:
            out = io.BytesIO()
            pacsv.write_csv(batch, out, pacsv.WriteOptions(include_header=first))
            first = False
            yield out.getvalue()
    if first:  # no rows: the header alone
        out = io.BytesIO()
        pacsv.write_csv(schema.empty_table(), out)
        yield out.getvalue()


def dataset_table(
    artifacts: ArtifactStore, dataset_id: str, fmt: TableFormat, if_none_match: str | None
) -> Response:
    """The dataset's table as a download (``Content-Disposition: attachment``), or a 304.

    Args:
        artifacts: The service's artifact store.
        dataset_id: A parsed (ready) dataset.
        fmt: ``parquet`` (the canonical file, byte for byte) or ``csv`` (the same columns).
        if_none_match: The request's ``If-None-Match`` header, if any.
    """
    key = resource_key("dataset", dataset_id, TABLE)
    # The file is written once; its id, size and time identify it without reading it.
    etag = etag_of(f"{dataset_id}:{artifacts.stamp(key)}:{fmt}".encode())
    if matches(if_none_match, etag):
        return not_modified(etag)
    path = artifacts.local_path(key)
    name = f"{dataset_id}.{fmt}"
    if fmt == "parquet":
        return FileResponse(
            path, media_type=PARQUET_MEDIA_TYPE, filename=name, headers={"ETag": etag}
        )
    headers = {"Content-Disposition": f'attachment; filename="{name}"', "ETag": etag}
    return StreamingResponse(
        _csv_chunks(path), media_type="text/csv; charset=utf-8", headers=headers
    )
