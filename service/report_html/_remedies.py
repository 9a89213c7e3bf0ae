"""What a reader should do about each warning code of a report (the core registry's words)."""

from __future__ import annotations

from core.warning_codes import WARNING_CODES

__all__ = ["remedy"]

_UNKNOWN = "See the message; this code has no recorded remedy yet."


def remedy(code: str) -> str:
    """The remedy for warning ``code`` (a generic sentence for a code not in the registry).

    A report written by an earlier SigmaQ may carry a code that the registry no longer has.
    """
    known = WARNING_CODES.get(code)
    return _UNKNOWN if known is None else known.remedy
