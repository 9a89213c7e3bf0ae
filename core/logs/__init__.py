"""Log readers: CSV and MCAP logs into the canonical transition table (:mod:`core.table`).

``read_log(path, spec)`` yields canonical chunks; ``inspect_log`` returns the statistics of one
pass; ``preview_log`` the first rows. Bad input raises :class:`~core.errors.LogReadError` with
the file, the row or message, the column or field, what was expected and what was found.
"""

from core.logs.reader import LogReader, inspect_log, preview_log, read_log
from core.logs.stats import LogStats

__all__ = ["LogReader", "LogStats", "inspect_log", "preview_log", "read_log"]
