"""Errors raised by :mod:`core`.

Every error the library raises on bad input is a :class:`CoreError`. Subclasses carry the
structured fields their message is built from, so that the service can return them as JSON
(``service/`` maps each class to an HTTP status in one place).
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "CoreError",
    "EstimationError",
    "LogReadError",
    "SolverError",
    "SpecError",
]


class CoreError(Exception):
    """Base class of every error that :mod:`core` raises on bad input or a failed solve.

    Attributes:
        message: The human-readable message (also ``str(err)``).
        fields: Structured context (file, row, column, expected, found, ...), JSON-serialisable.
    """

    def __init__(self, message: str, **fields: Any) -> None:
        super().__init__(message)
        self.message = message
        self.fields = fields


class SpecError(CoreError):
    """A specification (log, grid, estimator or solve) is inconsistent with itself or the data."""


class LogReadError(CoreError):
    """A log file cannot be read: missing columns, bad values, corrupt or truncated files."""


class EstimationError(CoreError):
    """The counts cannot support the requested estimator (for example an empty count table)."""


class SolverError(CoreError):
    """A solver was called with arguments it cannot work with (shapes, γ, ξ, policies)."""
