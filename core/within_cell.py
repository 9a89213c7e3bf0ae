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

    One entry per (cell, action) pair and dimension.

    Attributes:
        n: Shape ``(P, D)``; transitions with a position (0 for a discrete dimension).
        total: Shape ``(P, D)``; sum of the positions.
        squares: Shape ``(P, D)``; sum of their squares.
    """

    n: NDArray[np.float64]
    total: NDArray[np.float64]
    squares: NDArray[np.float64]

    FIELDS = ("n", "total", "squares")

    @classmethod
    def empty(cls, n_pairs: int, n_dims: int) -> PositionMoments:
        """No transitions yet."""
        return cls(*(np.zeros((n_pairs, n_dims)) for _ in cls.FIELDS))

    def add(self, pair: NDArray[np.int64], position: NDArray[np.float64]) -> None:
        """Add transitions with pair ids ``pair`` (n,) and positions (n, D) (NaN: none).

        In place (the log pass's accumulator). O(n + P) when the chunk is large against the
        P pairs, else O(n log n) over the pairs it holds, so that a grid of many cells does
        not cost a pass over all of them per chunk.
        """
        n_pairs = self.n.shape[0]
        if n_pairs <= 4 * pair.size:
            pairs, which = np.arange(n_pairs), pair
        else:
            pairs, which = np.unique(pair, return_inverse=True)
        for d in range(position.shape[1]):
            x, k = position[:, d], which
            has = np.isfinite(x)
            if not has.all():
                x, k = x[has], k[has]
            self.n[pairs, d] += np.bincount(k, minlength=pairs.size)
            self.total[pairs, d] += np.bincount(k, weights=x, minlength=pairs.size)
            self.squares[pairs, d] += np.bincount(k, weights=x * x, minlength=pairs.size)

    def __add__(self, other: PositionMoments) -> PositionMoments:
        return PositionMoments(
            self.n + other.n, self.total + other.total, self.squares + other.squares
        )


def confounded_cells(
    moments: PositionMoments,
    n_actions: int,
    *,
    min_visits: int = MIN_VISITS,
    level: float = LEVEL,
) -> NDArray[np.bool_]:
    """Cells where the operators' action depends on the position within the cell.

    Args:
        moments: Per-pair position moments, pairs ordered cell-major (``cell * A + action``).
        n_actions: A.
        min_visits: Transitions an action needs in a cell to enter its test.
        level: The false-flag rate per cell (split evenly over the binned dimensions).

    Returns:
        Shape ``(S,)``; True where some binned dimension's ANOVA rejects at ``level / D``.
    """
    n = moments.n.reshape(-1, n_actions, moments.n.shape[1])
    total = moments.total.reshape(n.shape)
    squares = moments.squares.reshape(n.shape)
    tested = n >= min_visits
    groups = tested.sum(axis=1)  # (S, D): actions in each test
    count = np.where(tested, n, 0.0).sum(axis=1)
    safe = np.where(tested, n, 1.0)
    fitted = np.where(tested, total**2 / safe, 0.0).sum(axis=1)  # Σ_g T_g²/n_g
    grand = np.where(tested, total, 0.0).sum(axis=1)
    within = np.where(tested, squares, 0.0).sum(axis=1) - fitted
    between = fitted - grand**2 / np.maximum(count, 1.0)
    live = groups >= 2
    # Rounding leaves sums of squares of ~1e-16 relative size where the positions coincide.
    tiny = 1e-12 * np.maximum(count, 1.0)
    within = np.where(within > tiny, within, 0.0)
    between = np.where(between > tiny, between, 0.0)
    df_between = np.maximum(groups - 1, 1).astype(np.float64)
    df_within = np.maximum(count - groups, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = (between / df_between) / (within / df_within)
    # Positions that do not vary within any action but differ between actions separate the
    # actions perfectly (p = 0); no variation at all (a bin holding one value) says nothing.
    p = np.where(within > 0, fdtrc(df_between, df_within, np.nan_to_num(f)), 1.0)
    p = np.where((within == 0) & (between > 0), 0.0, p)
    n_dims = max(int((moments.n.sum(axis=0) > 0).sum()), 1)
    return np.asarray(((p < level / n_dims) & live).any(axis=1), dtype=bool)
