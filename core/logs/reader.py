"""Public entry points: read a log into canonical chunks, inspect it, preview it.

:class:`LogReader` is a context manager around one source, picked by the spec's format from
:data:`core.logs.sources.LOG_SOURCES`, that yields canonical chunks (exactly the columns and
dtypes of :mod:`core.table`); :func:`read_log` is the same as a generator, which closes the
file when it is exhausted, fails, or is closed early.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from types import TracebackType

import pandas as pd

from core import table
from core.errors import LogReadError
from core.logs._assemble import Assembler
from core.logs._boundary import guarded, user_data
from core.logs._convert import convert_batch
from core.logs.sources import LOG_SOURCES, LogSource
from core.logs.stats import LogStats
from core.spec import LogSpec
from core.warning_codes import warning_message

__all__ = ["LogReader", "inspect_log", "preview_log", "read_log"]

DEFAULT_CHUNK_ROWS = 500_000


class LogReader:
    """Reads one log file into canonical chunks; a context manager that owns the open file.

    Args:
        path: The log file.
        spec: How to read it.
        chunk_rows: Largest chunk, in rows (≥ 1).
        stats: Filled while reading; a fresh :class:`LogStats` when omitted.

    Raises:
        LogReadError: The file cannot be opened.
        ValueError: ``chunk_rows`` is below 1.
    """

    def __init__(
        self,
        path: str | Path,
        spec: LogSpec,
        *,
        chunk_rows: int = DEFAULT_CHUNK_ROWS,
        stats: LogStats | None = None,
    ) -> None:
        if chunk_rows < 1:
            msg = f"chunk_rows must be ≥ 1, got {chunk_rows!r}"
            raise ValueError(msg)
        self.stats = stats if stats is not None else LogStats()
        self.stats.path = str(path)
        self.stats.format = spec.format
        self._spec = spec
        self._source: LogSource = LOG_SOURCES[spec.format](Path(path), spec, chunk_rows, self.stats)
        self._used = False

    def __enter__(self) -> LogReader:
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
        """Whether the underlying file has been closed."""
        return self._source.closed

    def close(self) -> None:
        """Close the file (idempotent)."""
        self._source.close()

    def _check_open(self) -> None:
        if self.closed:
            msg = f"the reader of {self.stats.path} is closed"
            raise RuntimeError(msg)
        if self._used:
            msg = f"the reader of {self.stats.path} can only be iterated once"
            raise RuntimeError(msg)
        self._used = True

    def chunks(self) -> Iterator[pd.DataFrame]:
        """Yield the canonical chunks, each with at most ``chunk_rows`` rows.

        Raises:
            LogReadError: The file is malformed or holds a bad value; raised when it is reached,
                so chunks before it may have been yielded, but never a short table as if whole.
            RuntimeError: The reader is closed or was iterated before.
        """
        self._check_open()
        source = self._source
        time_key = self._spec.time or "log time"
        assembler = Assembler(self._spec, source, self.stats, time_key)
        path = self.stats.path
        # Parsing and converting the file's values is the user-data boundary: any failure there
        # is the file's (a LogReadError naming the place); assembling episodes is our code.
        for raw in guarded(path, source.batches(), source.position):
            rows = (int(raw.rows[0]), int(raw.rows[-1])) if len(raw.rows) else (0, 0)
            with user_data(path, lambda: source.span(*rows)):  # noqa: B023  (called at once)
                converted = convert_batch(raw, self._spec, source, self.stats)
            frame = assembler.push(converted)
            if frame is not None:
                yield frame
        frame = assembler.finish()
        if frame is not None:
            yield frame
        if self.stats.rows == 0:
            raise _empty(self.stats)
        self.stats.warnings.extend(_warnings(self._spec, self.stats))
        self.stats.complete = True


def _warnings(spec: LogSpec, stats: LogStats) -> list[str]:
    """Things about the data that are not errors but change what the counts mean."""
    out = []
    if stats.dropped:
        reasons = ", ".join(f"{n} {r}" for r, n in sorted(stats.dropped.items()))
        found = f"{stats.dropped_rows} of {stats.rows_read} rows were dropped ({reasons})"
        out.append(warning_message("dropped-rows", found))
    ends = (spec.episode, spec.terminated, spec.truncated, spec.episode_gap)
    if spec.layout == "timeseries" and all(e is None for e in ends):
        found = (
            "no episode key, terminated/truncated flags or episode_gap: the log is read as one "
            "episode"
        )
        out.append(warning_message("one-episode", found))
    if stats.transitions == 0:
        found = "no row carries a transition (an action and a known or terminal successor)"
        out.append(warning_message("no-transitions", found))
    return out


def _empty(stats: LogStats) -> LogReadError:
    if stats.rows_read == 0:
        msg = f"Cannot read {stats.path}: the log has no data rows"
    else:
        reasons = ", ".join(f"{n} {r}" for r, n in sorted(stats.dropped.items()))
        msg = (
            f"Cannot read {stats.path}: no valid rows; all {stats.rows_read} rows were "
            f"dropped ({reasons})"
        )
    return LogReadError(msg, file=stats.path, rows_read=stats.rows_read, dropped=stats.dropped)


def read_log(
    path: str | Path,
    spec: LogSpec,
    *,
    chunk_rows: int = DEFAULT_CHUNK_ROWS,
    stats: LogStats | None = None,
) -> Iterator[pd.DataFrame]:
    """Read a log as canonical chunks (the columns and dtypes of :mod:`core.table`).

    Args:
        path: The log file.
        spec: How to read it.
        chunk_rows: Largest chunk, in rows.
        stats: Filled while reading (rows, transitions, episodes, dropped rows, ...).

    Yields:
        DataFrames with the columns ``core.table.canonical_columns(spec.state)``.

    Raises:
        LogReadError: The file cannot be read or holds bad data (see :class:`LogReader`).
    """
    with LogReader(path, spec, chunk_rows=chunk_rows, stats=stats) as reader:
        yield from reader.chunks()


def inspect_log(path: str | Path, spec: LogSpec) -> LogStats:
    """Read the whole log once and return its statistics (nothing is kept).

    Raises:
        LogReadError: The file cannot be read or holds bad data.
    """
    stats = LogStats()
    for _ in read_log(path, spec, stats=stats):
        pass
    return stats


def preview_log(path: str | Path, spec: LogSpec, n: int = 20) -> pd.DataFrame:
    """The first ``n`` canonical rows (fewer if the log is shorter); reads only what it needs.

    Raises:
        LogReadError: The part of the file read holds bad data, or the log is empty.
        ValueError: ``n`` is below 1.
    """
    if n < 1:
        msg = f"n must be ≥ 1, got {n!r}"
        raise ValueError(msg)
    frames: list[pd.DataFrame] = []
    have = 0
    with LogReader(path, spec, chunk_rows=max(n, 1024)) as reader:
        for frame in reader.chunks():
            frames.append(frame)
            have += len(frame)
            if have >= n:
                break
    columns = table.canonical_columns(spec.state)
    return pd.concat(frames, ignore_index=True)[columns].head(n).reset_index(drop=True)
