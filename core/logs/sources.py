"""The registry of log sources: which reader opens a log of each ``LogSpec.format``.

A source opens one file and yields its rows as :class:`~core.logs._convert.RawBatch` objects;
everything after that (value checks, episodes, the canonical table) is shared by all formats.
A new format is its source module plus one entry in :data:`LOG_SOURCES` (and its spec options
in :mod:`core.spec.log`).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Protocol

from core.logs._convert import Locator, RawBatch
from core.logs._csv import CsvSource
from core.logs._mcap import McapSource
from core.logs._parquet import ParquetSource
from core.logs.stats import LogStats
from core.spec import LogSpec

__all__ = ["LOG_SOURCES", "LogSource", "SourceFactory"]


class LogSource(Locator, Protocol):
    """An open log file that yields raw batches and says where each value sits."""

    @property
    def closed(self) -> bool:
        """Whether the file is closed."""
        ...

    def close(self) -> None:
        """Close the file (idempotent)."""
        ...

    def batches(self) -> Iterator[RawBatch]:
        """The file's rows (CSV rows, MCAP step messages) in batches; may be called once."""
        ...

    def position(self) -> str:
        """Where the reading is ("a line after data row 7", "the record at byte 4096")."""
        ...

    def span(self, first: int, last: int) -> str:
        """A range of rows or messages, for errors of the conversion step."""
        ...


class SourceFactory(Protocol):
    """Opens a log: ``factory(path, spec, chunk_rows, stats)``, a :class:`LogSource`."""

    def __call__(self, path: Path, spec: LogSpec, chunk_rows: int, stats: LogStats) -> LogSource:
        """Open ``path`` for reading by ``spec``, batches of at most ``chunk_rows`` rows."""
        ...


LOG_SOURCES: Mapping[str, SourceFactory] = {
    "csv": CsvSource,
    "mcap": McapSource,
    "parquet": ParquetSource,
}
"""The source of each log format, keyed by ``LogSpec.format``."""
