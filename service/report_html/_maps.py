"""Per-cell figures of a solution, and their projection onto two grid dimensions for a map.

The behaviour policy is read from the report itself (the operators' action frequencies per
cell, ``action_visits / visits``), so that a page can be rendered from a report file alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.report import Report, Solution

__all__ = [
    "CellArrays",
    "Departure",
    "MapAxes",
    "cell_arrays",
    "departures",
    "frontier",
    "map_axes",
    "project",
]


@dataclass(frozen=True)
class CellArrays:
    """One solution's cells as arrays (S cells, A actions).

    Attributes:
        index: Shape ``(S, D)``; bin index per dimension.
        visits: Shape ``(S,)``; observed transitions per cell.
        action_visits: Shape ``(S, A)``; observed transitions per (cell, action).
        probs: Shape ``(S, A)``; the solved policy π(a|s).
        behaviour: Shape ``(S, A)``; the operators' frequencies, NaN in unvisited cells.
        shift: Shape ``(S,)``; total-variation distance ½Σ|π − π_b| in [0, 1], NaN where
            unvisited: the share of the operators' decisions the policy changes in the cell.
    """

    index: NDArray[np.int64]
    visits: NDArray[np.float64]
    action_visits: NDArray[np.float64]
    probs: NDArray[np.float64]
    behaviour: NDArray[np.float64]
    shift: NDArray[np.float64]


@dataclass(frozen=True)
class MapAxes:
    """The two dimensions a map shows (``y`` is None on a one-dimensional grid)."""

    x: int
    y: int | None
    shape: tuple[int, ...]


@dataclass(frozen=True)
class Departure:
    """A cell where the policy departs from the operators (a row of the page's table)."""

    cell: int
    where: str
    visits: int
    shift: float
    operators: str
    policy: str


def cell_arrays(solution: Solution) -> CellArrays:
    """The arrays of ``solution``'s cells (see :class:`CellArrays`)."""
    cells = solution.cells
    visits = np.array([c.visits for c in cells], dtype=float)
    action_visits = np.array([c.action_visits for c in cells], dtype=float)
    probs = np.array([c.probs for c in cells], dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        behaviour = np.where(visits[:, None] > 0, action_visits / visits[:, None], np.nan)
    shift = 0.5 * np.abs(probs - behaviour).sum(axis=1)
    shift[visits == 0] = np.nan
    return CellArrays(
        index=np.array([c.index for c in cells], dtype=np.int64).reshape(len(cells), -1),
        visits=visits,
        action_visits=action_visits,
        probs=probs,
        behaviour=behaviour,
        shift=shift,
    )


def map_axes(report: Report, names: Sequence[str] | None = None) -> MapAxes:
    """The dimensions to map: ``names`` (one or two state keys), else the first two.

    Raises:
        ValueError: A name is not a dimension of the report's grid.
    """
    dims = [d.name for d in report.dims]
    shape = tuple(
        len(d.values) if d.values is not None else len(d.edges or [0, 0]) - 1 for d in report.dims
    )
    chosen = list(names) if names else dims[:2]
    unknown = [n for n in chosen if n not in dims]
    if unknown or not 1 <= len(chosen) <= 2:
        msg = f"map dimensions must be one or two of {dims!r}, got {list(names or [])!r}"
        raise ValueError(msg)
    axes = [dims.index(n) for n in chosen]
    return MapAxes(x=axes[0], y=axes[1] if len(axes) == 2 else None, shape=shape)


def project(
    values: NDArray[np.float64],
    weights: NDArray[np.float64],
    index: NDArray[np.int64],
    axes: MapAxes,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Collapse per-cell ``values`` onto the map's dimensions.

    Args:
        values: Shape ``(S,)``; NaN where undefined.
        weights: Shape ``(S,)``; the weight of each cell (visits).
        index: Shape ``(S, D)``; bin index per dimension.
        axes: The dimensions kept.

    Returns:
        ``(mean, total)``, both of shape ``(ny, nx)`` (``ny`` = 1 on a one-dimensional map):
        the ``weights``-weighted mean of the defined ``values`` over the other dimensions
        (NaN where their weights add to 0) and the sum of all ``weights``.
    """
    nx = axes.shape[axes.x]
    ny = 1 if axes.y is None else axes.shape[axes.y]
    ix = index[:, axes.x]
    iy = np.zeros_like(ix) if axes.y is None else index[:, axes.y]
    ok = ~np.isnan(values) & (weights > 0)
    total = np.zeros((ny, nx))
    np.add.at(total, (iy, ix), weights)
    weighted, defined = np.zeros((ny, nx)), np.zeros((ny, nx))
    np.add.at(weighted, (iy[ok], ix[ok]), (values * weights)[ok])
    np.add.at(defined, (iy[ok], ix[ok]), weights[ok])
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(defined > 0, weighted / defined, np.nan)
    return mean, total


def frontier(total: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Shape of ``total``: map cells without data that share a face with a cell with data."""
    has = total > 0
    near = np.zeros_like(has)
    near[1:, :] |= has[:-1, :]
    near[:-1, :] |= has[1:, :]
    near[:, 1:] |= has[:, :-1]
    near[:, :-1] |= has[:, 1:]
    return np.asarray(near & ~has)


def departures(report: Report, solution: Solution, limit: int = 12) -> list[Departure]:
    """The cells where the policy changes the most operated decisions (visits × shift).

    Cells where it changes less than 1 % of the decisions are left out.
    """
    arrays = cell_arrays(solution)
    shift = np.nan_to_num(arrays.shift)
    weight = shift * arrays.visits
    order = [int(i) for i in np.argsort(-weight, kind="stable") if shift[i] >= 0.01][:limit]
    labels = [a.label if a.label is not None else f"{a.value:g}" for a in report.actions]
    rows = []
    for i in order:
        cell = solution.cells[i]
        where = ", ".join(
            f"{d.name} {lo:.4g}" if lo == hi else f"{d.name} [{lo:.4g}, {hi:.4g})"
            for d, (lo, hi) in zip(report.dims, cell.bounds, strict=True)
        )
        rows.append(
            Departure(
                cell=cell.cell,
                where=where,
                visits=cell.visits,
                shift=float(arrays.shift[i]),
                operators=_mix(labels, arrays.behaviour[i]),
                policy=_mix(labels, arrays.probs[i]),
            )
        )
    return rows


def _mix(labels: list[str], probs: NDArray[np.float64]) -> str:
    """'a: 70 %, b: 30 %': the actions with a share of at least 1 %, largest first."""
    order = np.argsort(-probs, kind="stable")
    # No-break spaces: a share never wraps away from its action.
    return ", ".join(
        f"{labels[k]}:\u00a0{100 * probs[k]:.0f}\u00a0%" for k in order if probs[k] >= 0.005
    )
