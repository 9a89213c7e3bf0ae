"""The open-file part shared by the log sources, and the row-and-column part of the tabular ones."""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import IO, Self

from core.errors import LogReadError
from core.logs.stats import LogStats
from core.spec import LogSpec

__all__ = ["FileSource", "TableSource"]


class FileSource:
    """A log file opened for reading; close it with :meth:`close` or a ``with`` block.

    Args:
        path: The file.

    Raises:
        LogReadError: The file cannot be opened.
    """

    def __init__(self, path: Path) -> None:
        self.path = str(path)
        self._file: IO[bytes] | None = None
        try:
            self._file = open(path, "rb")  # noqa: SIM115  (closed by close())
        except OSError as err:
            msg = f"Cannot read {self.path}: {err.strerror or err}"
            raise LogReadError(msg, file=self.path) from None

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """Whether the file has been closed."""
        return self._file is None

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def _check_open(self) -> IO[bytes]:
        """The open file; ``RuntimeError`` once closed (a programming error, not bad input)."""
        if self._file is None:
            msg = f"the reader of {self.path} is closed"
            raise RuntimeError(msg)
        return self._file


class TableSource(FileSource):
    """A log file of rows and named columns (CSV, Parquet): the places errors name.

    Args:
        path: The file.
        spec: The log specification.
        chunk_rows: Largest batch, in rows.
        stats: Receives the columns found and the number of rows read.
    """

    def __init__(self, path: Path, spec: LogSpec, chunk_rows: int, stats: LogStats) -> None:
        super().__init__(path)
        self._spec = spec
        self._chunk_rows = chunk_rows
        self._stats = stats
        self._next_row = 1

    def where(self, row: int, key: str) -> str:
        """Position text for error messages."""
        return f"row {row}, column {key!r}"

    def expected(self, code: int, key: str) -> str | None:
        """A table has no source-specific expectations."""
        return None

    def span(self, first: int, last: int) -> str:
        """A range of data rows, for error messages."""
        return f"data rows {first}–{last}"
