"""The grid stage: from continuous plant states to cell ids.

* :mod:`core.grid.cells`: :class:`Grid` and :class:`Dimension`, the bin edges (or discrete
  values) per state dimension and the action mapping, with the cell-id arithmetic.
* :mod:`core.grid.fit`: :func:`fit_grid`, which builds a grid from a
  :class:`core.spec.GridSpec` and, only when the spec needs it, the data.
"""

from core.grid.cells import DEFAULT_MAX_CELLS, Dimension, Grid, check_cell_count
from core.grid.fit import DEFAULT_MAX_ACTIONS, DEFAULT_SAMPLE_SIZE, ROBUST_RANGE_QUANTILES, fit_grid

__all__ = [
    "DEFAULT_MAX_ACTIONS",
    "DEFAULT_MAX_CELLS",
    "DEFAULT_SAMPLE_SIZE",
    "ROBUST_RANGE_QUANTILES",
    "Dimension",
    "Grid",
    "check_cell_count",
    "fit_grid",
]
