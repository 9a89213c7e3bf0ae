"""The automatic grid: what :func:`~core.grid.fit_grid` builds when the spec gives no ``grid``.

Two rules a person can check without the theory:

* A dimension with few distinct values (a mode switch, a pump count) keeps them, one cell
  each; every other dimension gets equal-frequency (quantile) bins, the same number for each.
* The grid has at most :data:`AUTO_MAX_CELLS` cells and at most one cell per
  :data:`AUTO_ROWS_PER_CELL` logged rows (and never more than the service's cell cap), so
  that a typical cell holds data.

:func:`plan_bins` chooses the bins from the distinct-value counts alone (pure arithmetic);
:func:`resolved_spec` writes a fitted grid back as an explicit :class:`~core.spec.GridSpec`
(edges and values) that reproduces it exactly, which is what the model and the report keep.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from core.grid.cells import Grid
from core.spec import DiscreteDim, EdgesDim, GridSpec

__all__ = [
    "AUTO_MAX_CELLS",
    "AUTO_NOTE",
    "AUTO_ROWS_PER_CELL",
    "auto_cell_cap",
    "plan_bins",
    "resolved_spec",
]

AUTO_NOTE = "automatic grid"
"""How the note of every dimension of an automatic grid begins (the report and its page say
so)."""

AUTO_MAX_CELLS = 4096
"""Cell cap of the automatic grid: small enough for the full-matrix evaluation (the report's
guarantee) and for a reader to inspect, large enough for 8 bins in each of 4 dimensions."""

AUTO_ROWS_PER_CELL = 20
"""At most one cell per this many logged rows: with fewer rows per cell most cells would hold
a handful of transitions and the σ of every value would be the prior's."""


def auto_cell_cap(rows: int, max_cells: int) -> int:
    """The automatic grid's cell budget for a log of ``rows`` rows.

    Args:
        rows: Rows of the log (transitions).
        max_cells: The caller's hard cap on the number of cells.

    Returns:
        ``min(AUTO_MAX_CELLS, rows // AUTO_ROWS_PER_CELL, max_cells)``, at least 1.
    """
    return max(1, min(AUTO_MAX_CELLS, rows // AUTO_ROWS_PER_CELL, max_cells))


def plan_bins(distinct: Sequence[int], cap: int) -> list[int | None]:
    """Bins per dimension under a cell cap: ``None`` keeps the values, ``k`` asks k quantile bins.

    A dimension keeps its values when it has no more of them than the bins a binned dimension
    would get; that is decided from the fewest values up, because every dimension kept as
    values leaves a smaller budget for the rest. The binned dimensions share what remains
    equally: ``k = floor((cap / prod(kept values)) ** (1 / n_binned))``, at least 1.

    Args:
        distinct: Distinct values seen per dimension (≥ 1 each; a count above ``cap`` just
            means "many").
        cap: The cell budget (≥ 1).

    Returns:
        One entry per dimension, in order. The product of the sizes is at most ``cap`` unless
        the kept values alone exceed it (impossible: a dimension is kept only when it fits).
    """
    kept: set[int] = set()
    for k in sorted(range(len(distinct)), key=lambda i: distinct[i]):
        binned = len(distinct) - len(kept)
        budget = cap / math.prod(distinct[i] for i in kept)
        per_dim = math.floor(budget ** (1 / binned) + 1e-9)
        if distinct[k] <= max(per_dim, 1):
            kept.add(k)
        else:
            break
    binned = len(distinct) - len(kept)
    if binned == 0:
        return [None] * len(distinct)
    budget = cap / math.prod(distinct[i] for i in kept)
    # The small epsilon keeps an exact power (4096 ** (1/3) = 16) from flooring to 15.
    bins = max(1, math.floor(budget ** (1 / binned) + 1e-9))
    return [None if i in kept else bins for i in range(len(distinct))]


def resolved_spec(grid: Grid) -> GridSpec:
    """The explicit grid spec (edges and values) that rebuilds ``grid`` without the data.

    Args:
        grid: A fitted grid; its action is as logged (the automatic grid never bins it).

    Returns:
        A spec with an ``edges`` dimension per binned dimension and a ``discrete`` dimension
        with its values per discrete one, in cell-index order.
    """
    dims: list[EdgesDim | DiscreteDim] = [
        DiscreteDim(name=d.name, kind="discrete", values=d.points.tolist())
        if d.discrete
        else EdgesDim(name=d.name, kind="edges", edges=d.points.tolist())
        for d in grid.dims
    ]
    return GridSpec(dims=list(dims))
