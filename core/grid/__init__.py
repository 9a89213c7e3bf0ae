"""The grid stage: from continuous plant states to cell ids.

* :mod:`core.grid.cells`: :class:`Grid` and :class:`Dimension`, the bin edges (or discrete
  values) per state dimension and the action mapping, with the cell-id arithmetic.
* :mod:`core.grid.fit`: :func:`fit_grid`, which builds a grid from a
  :class:`core.spec.GridSpec` and, only when the spec needs it, the data.
* :mod:`core.grid.auto`: the automatic grid (no spec): its cell budget and bins, and
  :func:`resolved_spec`, the explicit spec that rebuilds a fitted grid.
"""

from core.grid.auto import AUTO_MAX_CELLS, AUTO_NOTE, AUTO_ROWS_PER_CELL, resolved_spec
from core.grid.cells import DEFAULT_MAX_CELLS, Dimension, Grid, check_cell_count
from core.grid.fit import DEFAULT_MAX_ACTIONS, DEFAULT_SAMPLE_SIZE, ROBUST_RANGE_QUANTILES, fit_grid

__all__ = [
    "AUTO_MAX_CELLS",
    "AUTO_NOTE",
    "AUTO_ROWS_PER_CELL",
    "DEFAULT_MAX_ACTIONS",
    "DEFAULT_MAX_CELLS",
    "DEFAULT_SAMPLE_SIZE",
    "ROBUST_RANGE_QUANTILES",
    "Dimension",
    "Grid",
    "check_cell_count",
    "fit_grid",
    "resolved_spec",
]
