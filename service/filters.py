"""Query filters: ``?status=`` on the lists; ``?xi=``, ``?visited=`` and a page on the table.

The table's page follows the lists' convention (``offset``, ``limit`` with the same bounds),
except that without ``limit`` every row is returned: an export wants the whole table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Query

from service.deps import MAX_OFFSET
from service.resources import JobStatus, ResourceStatus

__all__ = [
    "CellFilter",
    "CellFilterDep",
    "JobStatusDep",
    "ResourceStatusDep",
]

ResourceStatusDep = Annotated[
    ResourceStatus | None,
    Query(description="Only resources with this status.", examples=["ready"]),
]
JobStatusDep = Annotated[
    JobStatus | None, Query(description="Only jobs with this status.", examples=["running"])
]


@dataclass(frozen=True)
class CellFilter:
    """Which rows of a policy table (or cells of a report) to return.

    Attributes:
        xi: Only the solution for this ξ (one of the sweep); None keeps every solution.
        visited: Only cells with data (True) or without (False); None keeps both.
        offset: Rows to skip, after filtering (per solution in a report).
        limit: Most rows to return; None returns every row.
    """

    xi: float | None = None
    visited: bool | None = None
    offset: int = 0
    limit: int | None = None

    @property
    def is_everything(self) -> bool:
        """Whether the filter keeps every row (the stored document can be sent as it is)."""
        return self == CellFilter()

    def keeps(self, visits: int) -> bool:
        """Whether a cell with ``visits`` observed transitions passes ``visited``."""
        return self.visited is None or (visits > 0) == self.visited


def _cell_filter(
    xi: Annotated[
        float | None,
        Query(description="Only the solution for this ξ (one of the sweep).", examples=[1.0]),
    ] = None,
    visited: Annotated[
        bool | None,
        Query(description="Only cells with data (true) or without (false).", examples=[True]),
    ] = None,
    offset: Annotated[
        int,
        Query(ge=0, le=MAX_OFFSET, description="Rows to skip (at most 10⁹).", examples=[0]),
    ] = 0,
    limit: Annotated[
        int | None,
        Query(ge=1, le=500, description="Most rows to return (default: all).", examples=[50]),
    ] = None,
) -> CellFilter:
    return CellFilter(xi=xi, visited=visited, offset=offset, limit=limit)


CellFilterDep = Annotated[CellFilter, Depends(_cell_filter)]
