"""The one place that reads a solution's improvement block (verdict, ΔV and its uncertainty).

Decision: the block is optional. Reports written before it existed have none, and then the
page's headline falls back to today's fields (solved against behaviour, the ``no-gain``
warning). Every other module asks :func:`improvement_of` only, so adapting to the block's final
shape is a change here.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["improvement_of"]


def improvement_of(solution: Any) -> dict[str, Any] | None:
    """The improvement block of ``solution`` as a plain dict, or None when it has none.

    Args:
        solution: A :class:`core.report.Solution` (or anything with its fields). The block is
            read as the attribute ``improvement``, from ``model_extra``, or as a mapping key.

    Returns:
        The block with the keys ``verdict``, ``verdict_reason``, ``xi``, ``expected``,
        ``sigma``, ``probability``, ``guaranteed``, ``validated``, ``validation`` and
        ``collect_more`` (a list of ``{cell, action, reduction}``), or None.
    """
    block = getattr(solution, "improvement", None)
    if block is None:
        extra = getattr(solution, "model_extra", None) or {}
        block = extra.get("improvement")
    if block is None and isinstance(solution, Mapping):
        block = solution.get("improvement")
    if block is None:
        return None
    if hasattr(block, "model_dump"):
        block = block.model_dump(mode="json")
    return dict(block)
