"""Where the log has data: visited cells, observations per (cell, action), the behaviour policy.

Everything here is a function of the transition counts and the grid's shape, so it is never
stored: :class:`Coverage` is recomputed from the counts whenever a fitted model is loaded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.counts import TransitionCounts

__all__ = ["Coverage", "coverage"]


@dataclass(frozen=True, eq=False)
class Coverage:
    """The log's coverage of the grid.

    Attributes:
        pair_visits: Shape ``(S, A)``; observed transitions per (cell, action).
        behaviour: Shape ``(S, A)``; the behaviour policy estimated from the log: the action
            frequencies per cell. A cell without any observation gets the uniform policy
            (nothing is known about how it is operated; the choice only matters where the
            model's prior lets the plant wander into such a cell).
        unvisited_neighbours: Ids of the cells that have no observation but share a face with
            a visited cell (differ by one bin in one dimension), sorted: the frontier of the
            data, where a policy would take the plant into the unknown.
    """

    pair_visits: NDArray[np.float64]
    behaviour: NDArray[np.float64]
    unvisited_neighbours: NDArray[np.int64]

    @property
    def cell_visits(self) -> NDArray[np.float64]:
        """Shape ``(S,)``: observed transitions from each cell."""
        return np.asarray(self.pair_visits.sum(axis=1))

    @property
    def visited(self) -> NDArray[np.bool_]:
        """Shape ``(S,)``: whether the cell has at least one observed transition."""
        return np.asarray(self.cell_visits > 0)

    @property
    def n_visited(self) -> int:
        """Number of cells with data."""
        return int(self.visited.sum())

    @property
    def untried(self) -> NDArray[np.bool_]:
        """Shape ``(S, A)``: pairs never tried in a visited cell."""
        return np.asarray((self.pair_visits == 0) & self.visited[:, None])


def coverage(counts: TransitionCounts, shape: tuple[int, ...]) -> Coverage:
    """Coverage of a grid of ``shape`` (bins per dimension, row-major cell ids) by ``counts``.

    Args:
        counts: The transition counts (``counts.n_states`` must equal ``prod(shape)``).
        shape: Bins per state dimension.

    Returns:
        The coverage.

    Raises:
        ValueError: The counts do not belong to a grid of this shape.
    """
    n_cells = int(np.prod(shape))
    if counts.n_states != n_cells:
        msg = f"counts have {counts.n_states} states, the grid {shape} has {n_cells} cells"
        raise ValueError(msg)
    pairs = counts.pair_counts().reshape(counts.n_states, counts.n_actions)
    totals = pairs.sum(axis=1, keepdims=True)
    behaviour = np.where(
        totals > 0, pairs / np.where(totals > 0, totals, 1.0), 1.0 / counts.n_actions
    )
    visited = (totals[:, 0] > 0).reshape(shape)
    near = np.zeros_like(visited)
    for axis in range(len(shape)):
        # A cell is near the data if its neighbour one bin down or up along some axis is visited.
        lead = [slice(None)] * len(shape)
        trail = [slice(None)] * len(shape)
        lead[axis], trail[axis] = slice(1, None), slice(None, -1)
        near[tuple(lead)] |= visited[tuple(trail)]
        near[tuple(trail)] |= visited[tuple(lead)]
    frontier = np.flatnonzero((near & ~visited).ravel()).astype(np.int64)
    return Coverage(pairs, behaviour, frontier)
