"""Where the operators act on what the grid does not show: a test of confounding within cells.

A cell model P(s′ | cell, a) is fitted from the transitions where the operators chose a.
If their choice depends on *where in the cell* the plant is (a switching level inside a
bin), those transitions start from other positions than a policy that chooses a everywhere
in the cell will meet: the model is confounded there, and neither σ nor an off-policy check
weighted by the cell-level π̂_b can see it (docs/decisions.md, "The tank's wrong deploy";
measured on the tank by ``bench/tank_confounding.py``).

The test is a one-way ANOVA, per cell and binned dimension, of each transition's fractional
position within its bin (0 at the lower edge, 1 at the upper) across the actions tried at
least :data:`MIN_VISITS` times there. A cell is flagged when some dimension's p-value is
below ``level / D`` (Bonferroni over its D binned dimensions). It needs only per-pair counts,
sums and sums of squares (:class:`PositionMoments`), which chunks and partitions add.
Discrete dimensions have no position and are not tested; a grid of discrete values only
(a state id) is never flagged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import fdtrc

__all__ = ["LEVEL", "MIN_VISITS", "PositionMoments", "confounded_cells"]

MIN_VISITS = 5
"""Transitions of an action in a cell before its positions enter the test."""

LEVEL = 0.01
"""Family-wise false-flag rate per cell (a false flag only keeps the operators there)."""


@dataclass(frozen=True, eq=False)
class PositionMoments:
    """Count, sum and sum of squares of the transitions' positions within their bins.

    One row per (cell, action) pair that has transitions (sparse: a large grid's untried
    pairs cost nothing, in the pass, in the store or between a Dask worker and the merge),
    one column per grid dimension.

    Attributes:
        pairs: Shape ``(K,)``; the pair ids ``cell * A + action``, increasing.
        n: Shape ``(K, D)``; transitions with a position (0 for a discrete dimension).
        total: Shape ``(K, D)``; sum of the positions.
        squares: Shape ``(K, D)``; sum of their squares.
    """

    pairs: NDArray[np.int64]
    n: NDArray[np.float64]
    total: NDArray[np.float64]
    squares: NDArray[np.float64]

    FIELDS = ("pairs", "n", "total", "squares")

    @classmethod
    def empty(cls, n_dims: int) -> PositionMoments:
        """No transitions yet."""
        return cls(np.zeros(0, dtype=np.int64), *(np.zeros((0, n_dims)) for _ in range(3)))

    @classmethod
    def of(
        cls, pair: NDArray[np.int64], position: NDArray[np.float64], n_pairs: int
    ) -> PositionMoments:
        """The moments of transitions with pair ids ``pair`` (n,) and positions (n, D).

        NaN: no position on that dimension. ``n_pairs`` is P, the grid's pair count: when the
        chunk is large against it, counting over all pairs (O(n + P)) beats sorting the
        chunk's pair ids (O(n log n)).
        """
        if n_pairs <= 4 * pair.size:
            pairs, which = np.flatnonzero(np.bincount(pair, minlength=n_pairs)), None
            size = n_pairs
        else:
            pairs, which = np.unique(pair, return_inverse=True)
            size = pairs.size
        shape = (size, position.shape[1])
        n, total, squares = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        for d in range(position.shape[1]):
            x, k = position[:, d], pair if which is None else which
            has = np.isfinite(x)
            if not has.all():
                x, k = x[has], k[has]
            n[:, d] = np.bincount(k, minlength=size)
            total[:, d] = np.bincount(k, weights=x, minlength=size)
            squares[:, d] = np.bincount(k, weights=x * x, minlength=size)
        if which is None:
            n, total, squares = n[pairs], total[pairs], squares[pairs]
        return cls(pairs.astype(np.int64), n, total, squares)

    def __add__(self, other: PositionMoments) -> PositionMoments:
        pairs = np.union1d(self.pairs, other.pairs).astype(np.int64)
        mine, theirs = np.searchsorted(pairs, self.pairs), np.searchsorted(pairs, other.pairs)
        out = []
        for name in self.FIELDS[1:]:
            merged = np.zeros((pairs.size, self.n.shape[1]))
            merged[mine] += getattr(self, name)
            merged[theirs] += getattr(other, name)
            out.append(merged)
        return PositionMoments(pairs, *out)


def confounded_cells(
    moments: PositionMoments,
    n_states: int,
    n_actions: int,
    *,
    min_visits: int = MIN_VISITS,
    level: float = LEVEL,
) -> NDArray[np.bool_]:
    """Cells where the operators' action depends on the position within the cell.

    Args:
        moments: Per-pair position moments (pair id ``cell * A + action``).
        n_states: S.
        n_actions: A.
        min_visits: Transitions an action needs in a cell to enter its test.
        level: The false-flag rate per cell (split evenly over the binned dimensions).

    Returns:
        Shape ``(S,)``; True where some binned dimension's ANOVA rejects at ``level / D``.
    """
    cell = moments.pairs // n_actions
    n_dims = max(int((moments.n.sum(axis=0) > 0).sum()), 1)
    flagged = np.zeros(n_states, dtype=bool)
    for d in range(moments.n.shape[1]):
        n = moments.n[:, d]
        tested = n >= min_visits
        c, n, t = cell[tested], n[tested], moments.total[tested, d]
        groups = _per_cell(c, np.ones(c.size), n_states)
        count = _per_cell(c, n, n_states)
        fitted = _per_cell(c, t**2 / n, n_states)  # Σ_g T_g²/n_g
        grand = _per_cell(c, t, n_states)
        within = _per_cell(c, moments.squares[tested, d], n_states) - fitted
        between = fitted - grand**2 / np.maximum(count, 1.0)
        # Rounding leaves sums of squares of ~1e-16 relative size where positions coincide.
        tiny = 1e-12 * np.maximum(count, 1.0)
        within = np.where(within > tiny, within, 0.0)
        between = np.where(between > tiny, between, 0.0)
        df_between = np.maximum(groups - 1, 1.0)
        df_within = np.maximum(count - groups, 1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = (between / df_between) / (within / df_within)
        # Positions that do not vary within any action but differ between actions separate
        # the actions perfectly (p = 0); no variation at all (one value in the bin) says
        # nothing.
        p = np.where(within > 0, fdtrc(df_between, df_within, np.nan_to_num(f)), 1.0)
        p = np.where((within == 0) & (between > 0), 0.0, p)
        flagged |= (p < level / n_dims) & (groups >= 2)
    return flagged


def _per_cell(
    cell: NDArray[np.int64], x: NDArray[np.float64], n_states: int
) -> NDArray[np.float64]:
    """Shape ``(S,)``: the sum of ``x`` over the pairs of each cell."""
    return np.asarray(np.bincount(cell, weights=x, minlength=n_states), dtype=np.float64)
