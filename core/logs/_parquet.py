"""Parquet source: transition logs in the column conventions of d3rlpy and Minari.

What is accepted (every key of the spec names a column, as in CSV):

- A plain key (``"rewards"``, ``"obs_0"``) names a top-level column of numbers, booleans
  (flags), text (action labels, episode ids, ISO times) or timestamps (the time; converted
  to seconds since 1970).
- An indexed key ``"name[i]"`` names element ``i`` (from 0) of a list column ``name`` (list,
  large list or fixed-size list of numbers), which is how d3rlpy and Minari store vector
  observations: ``state: ["observations[0]", "observations[1]"]``. A row whose list is null
  or too short has a missing value there (rejected or dropped by ``invalid``).
- A row with a state but neither action nor reward (null) is a final observation, as in
  Minari's N + 1 observations per N steps.

Only the needed columns are read, one record batch at a time (never the whole file); data
rows are numbered from 1 across the file's row groups.
"""

from __future__ import annotations

import re
from collections.abc import Iterator

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from core.errors import LogReadError
from core.logs._convert import RawBatch
from core.logs._file import TableSource

__all__ = ["ParquetSource", "parquet_reference"]

_INDEXED = re.compile(r"^(?P<name>.+)\[(?P<index>\d+)\]$")


def parquet_reference(key: str) -> tuple[str, int | None]:
    """``"observations[2]"`` → ``("observations", 2)``; a plain key → ``(key, None)``."""
    match = _INDEXED.match(key)
    if match is None:
        return key, None
    return match["name"], int(match["index"])


def _is_list(kind: pa.DataType) -> bool:
    return bool(
        pa.types.is_list(kind) or pa.types.is_large_list(kind) or pa.types.is_fixed_size_list(kind)
    )


class ParquetSource(TableSource):
    """Reads a Parquet log as :class:`RawBatch` objects of at most ``chunk_rows`` rows.

    Args:
        path: The Parquet file.
        spec: The log specification (``format == "parquet"``).
        chunk_rows: Largest batch, in rows.
        stats: Receives the columns found and the number of rows read.
    """

    def position(self) -> str:
        """Where the reading is, for a failure of the Parquet decoder."""
        if self._next_row <= 1:
            return "the file footer or the first row group"
        return f"a row after data row {self._next_row - 1}"

    def batches(self) -> Iterator[RawBatch]:
        """Yield the raw batches in file order."""
        parquet = pq.ParquetFile(self._check_open())
        schema = parquet.schema_arrow
        self._stats.columns = list(schema.names)
        keys = self._spec.source_keys()
        refs = {k: parquet_reference(k) for k in keys}
        self._check_columns(schema, refs)
        names = list(dict.fromkeys(name for name, _ in refs.values()))
        for batch in parquet.iter_batches(batch_size=self._chunk_rows, columns=names):
            first = self._next_row
            rows = np.arange(first, first + batch.num_rows, dtype=np.int64)
            self._next_row += batch.num_rows
            self._stats.rows_read += batch.num_rows
            columns = {
                k: self._column(batch.column(name), index) for k, (name, index) in refs.items()
            }
            yield RawBatch(columns=columns, rows=rows)

    def _check_columns(self, schema: pa.Schema, refs: dict[str, tuple[str, int | None]]) -> None:
        names = list(schema.names)
        missing = [k for k, (name, _) in refs.items() if name not in names]
        if missing:
            msg = f"Cannot read {self.path}: columns {missing!r} not found; the file has {names!r}"
            raise LogReadError(msg, file=self.path, missing=missing, found=names)
        for key, (name, index) in refs.items():
            kind = schema.field(name).type
            if index is not None and not _is_list(kind):
                expected = "a list column (the key indexes into it)"
                msg = f"Cannot read {self.path}: column {name!r}: expected {expected}, found {kind}"
                raise LogReadError(
                    msg, file=self.path, column=key, expected=expected, found=str(kind)
                )
            if index is not None and pa.types.is_fixed_size_list(kind) and kind.list_size <= index:
                expected = f"lists of more than {index} elements"
                msg = f"Cannot read {self.path}: column {name!r}: expected {expected}, found {kind}"
                raise LogReadError(
                    msg, file=self.path, column=key, expected=expected, found=str(kind)
                )
            if index is None and (_is_list(kind) or pa.types.is_struct(kind)):
                expected = f"a column of scalars (write {name + '[0]'!r} for a list element)"
                msg = f"Cannot read {self.path}: column {name!r}: expected {expected}, found {kind}"
                raise LogReadError(
                    msg, file=self.path, column=key, expected=expected, found=str(kind)
                )

    @staticmethod
    def _column(column: pa.Array | pa.ChunkedArray, index: int | None) -> pa.Array:
        """One raw column: a list element picked, timestamps as float seconds."""
        array = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
        if index is not None:
            # A null or short list gives a missing value, not an error for the whole batch.
            lengths = pc.fill_null(pc.list_value_length(array), 0)
            short = pc.less_equal(lengths, index)
            if pc.any(short).as_py():
                array = pc.if_else(short, _nulls_list(array.type, index), array)
            array = pc.list_element(array, index)
        if pa.types.is_timestamp(array.type):
            unit = {"s": 1.0, "ms": 1e3, "us": 1e6, "ns": 1e9}[array.type.unit]
            array = pc.divide(pc.cast(pc.cast(array, pa.int64()), pa.float64()), unit)
        return array


def _nulls_list(kind: pa.DataType, index: int) -> pa.Scalar:
    """A list of nulls long enough for ``index``: its element there is a missing value."""
    size = kind.list_size if pa.types.is_fixed_size_list(kind) else index + 1
    return pa.scalar([None] * size, kind)
