"""CSV source: pyarrow's streaming CSV reader, batches of raw string columns.

Only the columns the spec names are read, all as strings (empty fields become null), so that
the conversion step sees exactly what the file says and can report it; the file is read block
by block and never held whole.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from core.errors import LogReadError
from core.logs._convert import RawBatch
from core.logs._csv_scan import find_bad_line, find_ragged_row, header_line, line_too_long
from core.logs._file import TableSource
from core.logs._values import FALSE, TRUE
from core.logs.stats import LogStats
from core.spec import LogSpec

__all__ = ["CsvSource"]

# pyarrow parses one block at a time; a block must hold at least one whole line.
_MIN_BLOCK = 1 << 20
_MAX_BLOCK = 2 << 20


class CsvSource(TableSource):
    """Reads a CSV log as :class:`RawBatch` objects of at most ``chunk_rows`` rows.

    Use as a context manager; :meth:`batches` may be called once.

    Args:
        path: The CSV file.
        spec: The log specification (``format == "csv"``).
        chunk_rows: Largest batch, in rows.
        stats: Receives the columns found and the number of rows read.
    """

    def __init__(self, path: Path, spec: LogSpec, chunk_rows: int, stats: LogStats) -> None:
        super().__init__(path, spec, chunk_rows, stats)
        self._numeric: set[str] = set()

    def position(self) -> str:
        """Where the reading is, for a failure of the parser."""
        if self._next_row <= 1:
            return "the header or the first data row" if self._spec.header else "data row 1"
        return f"a line after data row {self._next_row - 1}"

    def batches(self) -> Iterator[RawBatch]:
        """Yield the raw batches in file order."""
        file = self._check_open()
        names = self._column_names(file)
        self._stats.columns = names
        keys = self._spec.source_keys()
        missing = [k for k in keys if k not in names]
        if missing:
            msg = f"Cannot read {self.path}: columns {missing!r} not found; the file has {names!r}"
            raise LogReadError(msg, file=self.path, missing=missing, found=names)
        self._numeric = set(self._numeric_keys())
        next_row = 1
        typed = True
        while True:
            try:
                for part in self._record_batches(keys, typed=typed, skip=next_row - 1):
                    rows = np.arange(next_row, next_row + part.num_rows, dtype=np.int64)
                    next_row += part.num_rows
                    self._next_row = next_row
                    self._stats.rows_read += part.num_rows
                    yield RawBatch(columns={k: part.column(k) for k in keys}, rows=rows)
                return
            except pa.ArrowInvalid as err:
                if typed and "conversion error" in str(err):
                    # Some value in the block after row next_row - 1 is not a plain number:
                    # read the rest as text so the conversion step can say which and where.
                    typed = False
                    continue
                raise self._malformed(err, next_row) from None

    def _malformed(self, err: pa.ArrowInvalid, next_row: int) -> LogReadError:
        """The error for a block pyarrow cannot parse, naming the line where it can."""
        text = str(err)
        path = Path(self.path)
        found: LogReadError | None = None
        if "UTF8" in text or "block" in text:
            # Bad bytes or a line longer than a block: pyarrow does not say where.
            found = find_bad_line(path, header=self._spec.header, limit=_MAX_BLOCK)
            if found is None and "block" in text:
                found = line_too_long(
                    self.path, f"a line after data row {next_row - 1}", _MAX_BLOCK
                )
        elif "columns, got" in text:
            found = find_ragged_row(path, delimiter=self._spec.delimiter, header=self._spec.header)
        if found is not None:
            return found
        # pyarrow parses a block at a time: the bad line is somewhere after the rows already
        # delivered, and its text is in pyarrow's message.
        after = f" after data row {next_row - 1}" if next_row > 1 else ""
        msg = f"Cannot read {self.path}: malformed CSV{after}: {err}"
        return LogReadError(msg, file=self.path, row=next_row)

    def _numeric_keys(self) -> list[str]:
        spec = self._spec
        keys = [*spec.state, *(spec.next_state or []), spec.reward]
        if spec.action_labels is None:
            keys.append(spec.action)
        if spec.time is not None:
            keys.append(spec.time)
        return keys

    def _record_batches(
        self, keys: list[str], *, typed: bool, skip: int
    ) -> Iterator[pa.RecordBatch]:
        """Record batches of at most ``chunk_rows`` rows, after skipping ``skip`` data rows.

        Typed mode parses the numeric keys as float64 directly (fast); text mode reads every
        key as a string. Episode identifiers are dictionary-encoded in both.
        """
        spec = self._spec
        block = min(max(self._chunk_rows * 64, _MIN_BLOCK), _MAX_BLOCK)
        read_options = pacsv.ReadOptions(
            block_size=block,
            column_names=None if spec.header else spec.columns,
            skip_rows=0 if spec.header else skip,
            skip_rows_after_names=skip if spec.header else 0,
        )
        types = {k: pa.string() for k in keys}
        if typed:
            types.update({k: pa.float64() for k in keys if k in self._numeric})
            flags = (spec.terminated, spec.truncated)
            types.update({k: pa.bool_() for k in flags if k is not None and k not in self._numeric})
        if spec.episode is not None:
            types[spec.episode] = pa.dictionary(pa.int32(), pa.string())
        convert_options = pacsv.ConvertOptions(
            # The flag spellings of the text path, in the cases pyarrow compares exactly.
            true_values=[v for t in TRUE for v in (t, t.upper(), t.capitalize())],
            false_values=[v for f in FALSE if f for v in (f, f.upper(), f.capitalize())],
            include_columns=keys,
            column_types=types,
            strings_can_be_null=True,
            quoted_strings_can_be_null=True,
            null_values=[""],
            decimal_point=spec.decimal,
        )
        # pyarrow reads its own handle: through a Python file object every block read would
        # hold the GIL (figure: bench/README.md, "Ingest").
        with pa.OSFile(self.path, "rb") as handle:
            reader = pacsv.open_csv(
                handle,
                read_options=read_options,
                parse_options=pacsv.ParseOptions(delimiter=spec.delimiter),
                convert_options=convert_options,
            )
            for record_batch in reader:
                for start in range(0, record_batch.num_rows, self._chunk_rows):
                    yield record_batch.slice(start, self._chunk_rows)

    def _column_names(self, file: IO[bytes]) -> list[str]:
        if not self._spec.header:
            return list(self._spec.columns or [])
        # Only the first line is decoded: a bad byte further down is reported with its row.
        text = header_line(self.path, file.readline(_MAX_BLOCK + 1), _MAX_BLOCK)
        try:
            line = next(csv.reader([text], delimiter=self._spec.delimiter), None)
        except csv.Error as err:
            msg = f"Cannot read {self.path}: the header line is not valid CSV text ({err})"
            raise LogReadError(msg, file=self.path, position="the header line") from None
        if not line:
            msg = f"Cannot read {self.path}: the file is empty (expected a header line)"
            raise LogReadError(msg, file=self.path)
        return line
