"""Statistics that a log reader fills in as it goes (the ingest part of the report)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = ["LogStats"]


@dataclass
class LogStats:
    """What a pass over a log found; filled chunk by chunk while the reader runs.

    Attributes:
        path: The file that was read.
        format: ``"csv"``, ``"mcap"`` or ``"parquet"``.
        rows_read: Data rows (CSV) or step messages (MCAP) seen, valid or not.
        rows: Canonical rows produced (``rows_read`` minus dropped rows).
        transitions: Rows that carry a transition (an action, and a known successor or a
            terminal one).
        episodes: Episodes in the canonical table.
        final_observations: Rows with a state but no action and reward.
        terminated: Rows whose successor is terminal.
        truncated: Rows where an episode was cut (flag, end of episode or of the recording).
        dropped: Rows dropped with ``invalid: drop``, by reason.
        columns: Columns (CSV header) or fields of the step topic's first message (MCAP).
        topics: MCAP: messages per topic in the file (all topics, read or not).
        time_min: Smallest canonical time in seconds (NaN when the log has no time).
        time_max: Largest canonical time in seconds (NaN when the log has no time).
        warnings: Things a person should know about the data (not errors).
        complete: True once the whole file has been read without error.
    """

    path: str = ""
    format: str = ""
    rows_read: int = 0
    rows: int = 0
    transitions: int = 0
    episodes: int = 0
    final_observations: int = 0
    terminated: int = 0
    truncated: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    columns: list[str] = field(default_factory=list)
    topics: dict[str, int] = field(default_factory=dict)
    time_min: float = math.nan
    time_max: float = math.nan
    warnings: list[str] = field(default_factory=list)
    complete: bool = False

    @property
    def dropped_rows(self) -> int:
        """Total number of dropped rows, over all reasons."""
        return sum(self.dropped.values())

    def count_dropped(self, reason: str, n: int) -> None:
        """Add ``n`` rows dropped for ``reason``."""
        if n:
            self.dropped[reason] = self.dropped.get(reason, 0) + n

    def observe_times(self, lo: float, hi: float) -> None:
        """Widen the time range to include ``[lo, hi]`` (seconds; NaN is ignored)."""
        if not math.isnan(lo):
            self.time_min = lo if math.isnan(self.time_min) else min(self.time_min, lo)
        if not math.isnan(hi):
            self.time_max = hi if math.isnan(self.time_max) else max(self.time_max, hi)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable copy (NaN times become ``None``)."""
        out = asdict(self)
        for key in ("time_min", "time_max"):
            if math.isnan(out[key]):
                out[key] = None
        out["dropped_rows"] = self.dropped_rows
        return out
