"""The grid: per state dimension its bin edges (or discrete values), and the action mapping.

A :class:`Grid` turns continuous plant states into cell ids. The cell id is the row-major
(C-order) index over the dimensions: with ``shape = (n_0, ..., n_{d-1})`` the cell of bin
indices ``(i_0, ..., i_{d-1})`` is ``((i_0 * n_1 + i_1) * n_2 + i_2) ...``, as
:func:`numpy.ravel_multi_index` computes it. Values outside a dimension's edges are clipped
to the border bin and reported as clipped; the caller counts them.

Bins are half-open ``[e_k, e_{k+1})`` except the last, which also holds its upper edge, so a
value exactly at the top of the range is inside (not clipped).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.errors import SpecError

__all__ = ["DEFAULT_MAX_CELLS", "Dimension", "Grid", "Kind", "check_cell_count", "short"]

Kind = Literal["uniform", "quantile", "edges", "discrete"]

DEFAULT_MAX_CELLS = 1_000_000
"""Default cap on the number of cells: 10⁶ cells × a few actions keeps the counts, the estimate
and the DUIPI solver within a few hundred MB; beyond it the data are far too sparse anyway."""


def check_cell_count(sizes: Sequence[int], max_cells: int) -> None:
    """Refuse a grid of more than ``max_cells`` cells.

    Args:
        sizes: Cells per state dimension.
        max_cells: The cap.

    Raises:
        SpecError: The product of ``sizes`` exceeds ``max_cells``.
    """
    n = math.prod(sizes)
    if n > max_cells:
        msg = (
            f"the grid has {n} cells ({' x '.join(str(k) for k in sizes)}), "
            f"more than the limit of {max_cells}; use fewer bins"
        )
        raise SpecError(msg, cells=n, limit=max_cells)


@dataclass(frozen=True, eq=False)
class Dimension:
    """One axis of the grid (a state dimension or the action).

    Attributes:
        name: The dimension's name (the log key as named in the spec).
        kind: How the bins were chosen: ``uniform``, ``quantile``, ``edges`` or ``discrete``.
        points: For a binned kind the edges, shape ``(bins + 1,)``, strictly increasing; for
            ``discrete`` the values, shape ``(n,)``, distinct, in cell order (as given in the
            spec, or sorted when found in the data).
        note: How the edges or values were obtained (shown in reports), e.g. the robust range.
    """

    name: str
    kind: Kind
    points: NDArray[np.float64]
    note: str = ""
    _order: NDArray[np.int64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        p = np.asarray(self.points, dtype=np.float64)
        object.__setattr__(self, "points", p)
        need = 1 if self.discrete else 2
        if p.ndim != 1 or p.size < need or not np.all(np.isfinite(p)):
            what = "values" if self.discrete else "edges"
            msg = (
                f"dimension {self.name!r} needs at least {need} finite {what} in a 1-d array, "
                f"got {p.tolist()!r}"
            )
            raise SpecError(msg, dimension=self.name)
        order = np.argsort(p, kind="stable")
        if self.discrete and np.any(np.diff(p[order]) == 0):
            msg = f"dimension {self.name!r} needs distinct values, got {p.tolist()!r}"
            raise SpecError(msg, dimension=self.name)
        if not self.discrete and np.any(np.diff(p) <= 0):
            msg = f"dimension {self.name!r} needs strictly increasing edges, got {p.tolist()!r}"
            raise SpecError(msg, dimension=self.name)
        object.__setattr__(self, "_order", order.astype(np.int64))

    @property
    def discrete(self) -> bool:
        """Whether the dimension takes discrete values (no bins)."""
        return self.kind == "discrete"

    @property
    def size(self) -> int:
        """Number of bins (or discrete values)."""
        return int(self.points.size if self.discrete else self.points.size - 1)

    def locate(self, x: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Bin index of each value and whether it was clipped to a border bin.

        Args:
            x: Shape ``(n,)``, finite values.

        Returns:
            ``(index (n,), clipped (n,))``. Discrete dimensions never clip.

        Raises:
            SpecError: A discrete dimension meets a value it does not have (named).
        """
        if self.discrete:
            ordered = self.points[self._order]
            pos = np.minimum(np.searchsorted(ordered, x), self.size - 1)
            found = ordered[pos] == x
            if not np.all(found):
                bad = float(x[~found][0])
                msg = (
                    f"dimension {self.name!r} has the discrete values "
                    f"{short(self.points)}, found {bad!r}"
                )
                raise SpecError(msg, dimension=self.name, found=bad)
            return self._order[pos], np.zeros(x.shape, dtype=bool)
        clipped = (x < self.points[0]) | (x > self.points[-1])
        idx = np.searchsorted(self.points, x, side="right") - 1
        return np.clip(idx, 0, self.size - 1).astype(np.int64), clipped

    def position(self, x: NDArray[np.float64], index: NDArray[np.int64]) -> NDArray[np.float64]:
        """Where each value lies within its bin ``index``: 0 at the lower edge, 1 at the upper.

        Clipped values sit at the border; a discrete dimension has no inside (NaN).
        """
        if self.discrete:
            return np.full(x.shape, np.nan)
        low, high = self.points[index], self.points[index + 1]
        return np.asarray(np.clip((x - low) / (high - low), 0.0, 1.0), dtype=np.float64)

    def bounds(self, index: int) -> tuple[float, float]:
        """``(low, high)`` of bin ``index``; ``(v, v)`` for a discrete value ``v``."""
        if self.discrete:
            v = float(self.points[index])
            return v, v
        return float(self.points[index]), float(self.points[index + 1])

    def centres(self) -> NDArray[np.float64]:
        """Shape ``(size,)``: bin midpoints, or the discrete values."""
        if self.discrete:
            return self.points.copy()
        return 0.5 * (self.points[:-1] + self.points[1:])


@dataclass(frozen=True, eq=False)
class Grid:
    """A rectangular grid over the state dimensions plus the action mapping.

    Attributes:
        dims: The state dimensions, in the order of the grid spec's ``dims`` (the order of
            the row-major cell index).
        action: The action axis: discrete (the logged action codes, sorted, or the indices
            of the log's action labels) or binned (a continuous action; index = bin).
        max_cells: The cap on ``n_cells`` this grid was checked against.
    """

    dims: tuple[Dimension, ...]
    action: Dimension
    max_cells: int = DEFAULT_MAX_CELLS
    _strides: NDArray[np.int64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.dims:
            msg = "a grid needs at least one state dimension"
            raise SpecError(msg)
        check_cell_count([d.size for d in self.dims], self.max_cells)
        strides = np.ones(len(self.dims), dtype=np.int64)
        for k in range(len(self.dims) - 2, -1, -1):
            strides[k] = strides[k + 1] * self.dims[k + 1].size
        object.__setattr__(self, "_strides", strides)

    @property
    def names(self) -> list[str]:
        """The state dimensions' names."""
        return [d.name for d in self.dims]

    @property
    def shape(self) -> tuple[int, ...]:
        """Bins per dimension."""
        return tuple(d.size for d in self.dims)

    @property
    def n_cells(self) -> int:
        """Number of cells S."""
        return int(np.prod(self.shape))

    @property
    def n_actions(self) -> int:
        """Number of actions A."""
        return self.action.size

    def locate_dims(self, states: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Per-dimension bin indices and clip flags.

        Args:
            states: Shape ``(n, d)`` with ``d = len(dims)``, finite.

        Returns:
            ``(index (n, d), clipped (n, d))``, column-major (one dimension is contiguous).
        """
        x = self._check_states(states)
        idx = np.empty(x.shape, dtype=np.int64, order="F")
        clipped = np.empty(x.shape, dtype=bool, order="F")
        for k, dim in enumerate(self.dims):
            idx[:, k], clipped[:, k] = dim.locate(x[:, k])
        return idx, clipped

    def positions(self, states: ArrayLike, index: NDArray[np.int64]) -> NDArray[np.float64]:
        """Shape ``(n, d)``: each state's position within its cell, per dimension.

        See :meth:`Dimension.position`; ``index`` comes from :meth:`locate_dims`.
        """
        x = self._check_states(states)
        out = np.empty(x.shape)
        for k, dim in enumerate(self.dims):
            out[:, k] = dim.position(x[:, k], index[:, k])
        return out

    def ravel(self, index: NDArray[np.int64]) -> NDArray[np.int64]:
        """Cell ids, shape ``(n,)``, of per-dimension bin indices ``index`` of shape ``(n, d)``."""
        # A sum of scaled columns: numpy's integer matmul has no BLAS and is several times
        # slower than d vectorised multiply-adds.
        cells = index[:, 0] * self._strides[0]
        for k in range(1, len(self.dims)):
            cells += index[:, k] * self._strides[k]
        return np.asarray(cells, dtype=np.int64)

    def locate(self, states: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Cell id of each state (row-major) and whether any of its values was clipped.

        Args:
            states: Shape ``(n, d)`` with ``d = len(dims)``, finite.

        Returns:
            ``(cell (n,), clipped (n,))``.
        """
        idx, clipped = self.locate_dims(states)
        return self.ravel(idx), np.asarray(clipped.any(axis=1), dtype=bool)

    def cell_index(self, cell: int) -> tuple[int, ...]:
        """The per-dimension bin indices of cell id ``cell``."""
        self._check_cell(cell)
        return tuple(int(i) for i in np.unravel_index(cell, self.shape))

    def bounds(self, cell: int) -> list[tuple[float, float]]:
        """Per dimension ``(low, high)`` of cell ``cell`` (``(v, v)`` on discrete axes)."""
        return [d.bounds(i) for d, i in zip(self.dims, self.cell_index(cell), strict=True)]

    @property
    def centres(self) -> NDArray[np.float64]:
        """Shape ``(n_cells, d)``: the centre of every cell, in cell-id order."""
        axes = np.meshgrid(*[d.centres() for d in self.dims], indexing="ij")
        return np.stack([a.ravel() for a in axes], axis=1)

    def action_index(self, actions: ArrayLike) -> NDArray[np.int64]:
        """Action index of each logged action.

        Args:
            actions: Shape ``(n,)``, the actions as logged (codes, or continuous values when
                the action is binned; out-of-range continuous actions go to the border bin).

        Returns:
            Shape ``(n,)``, indices in ``[0, n_actions)``.

        Raises:
            SpecError: An action code the grid does not know (the value is named).
        """
        a = np.asarray(actions, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(a)):
            msg = f"actions must be finite, found {float(a[~np.isfinite(a)][0])!r}"
            raise SpecError(msg)
        if not self.action.discrete:
            return self.action.locate(a)[0]
        try:
            return self.action.locate(a)[0]
        except SpecError:
            known = {float(v) for v in self.action.points}
            bad = next(float(v) for v in a if float(v) not in known)
            msg = f"unknown action {bad!r}; the actions are {short(self.action.points)}"
            raise SpecError(msg, found=bad) from None

    def action_labels(self) -> list[float]:
        """One label per action index: the code, or the bin centre of a binned action."""
        return [float(v) for v in self.action.centres()]

    def _check_states(self, states: ArrayLike) -> NDArray[np.float64]:
        x = np.asarray(states, dtype=np.float64)
        if x.ndim == 1 and len(self.dims) == 1:
            x = x.reshape(-1, 1)
        if x.ndim != 2 or x.shape[1] != len(self.dims):
            msg = (
                f"states must have shape (n, {len(self.dims)}) for the dimensions "
                f"{self.names!r}, got shape {x.shape}"
            )
            raise SpecError(msg)
        if not np.all(np.isfinite(x)):
            row = int(np.flatnonzero(~np.isfinite(x).all(axis=1))[0])
            msg = f"states must be finite, row {row} is {x[row].tolist()!r}"
            raise SpecError(msg)
        return x

    def _check_cell(self, cell: int) -> None:
        if not 0 <= cell < self.n_cells:
            msg = f"cell must lie in [0, {self.n_cells}), got {cell!r}"
            raise SpecError(msg)

    def to_arrays(self) -> dict[str, NDArray[np.float64]]:
        """The numeric parts (edges/values per axis), keyed ``grid.<k>`` and ``grid.action``."""
        out = {f"grid.{k}": d.points for k, d in enumerate(self.dims)}
        out["grid.action"] = self.action.points
        return out

    def to_metadata(self) -> dict[str, Any]:
        """The JSON-able parts: names, kinds, notes and the cap."""

        def meta(d: Dimension) -> dict[str, Any]:
            return {"name": d.name, "kind": d.kind, "note": d.note}

        return {
            "dims": [meta(d) for d in self.dims],
            "action": meta(self.action),
            "max_cells": self.max_cells,
        }

    @classmethod
    def from_parts(cls, arrays: Mapping[str, NDArray[Any]], metadata: Mapping[str, Any]) -> Grid:
        """Rebuild a grid from :meth:`to_arrays` and :meth:`to_metadata` output."""

        def dim(m: Mapping[str, Any], key: str) -> Dimension:
            return Dimension(m["name"], m["kind"], np.asarray(arrays[key]), m["note"])

        try:
            dims = tuple(dim(m, f"grid.{k}") for k, m in enumerate(metadata["dims"]))
            return cls(dims, dim(metadata["action"], "grid.action"), int(metadata["max_cells"]))
        except KeyError as err:
            msg = f"the stored grid is incomplete: {err.args[0]!r} is missing"
            raise SpecError(msg) from None


def short(values: NDArray[np.float64], limit: int = 10) -> str:
    """At most ``limit`` values as ``[a, b, ...]``, for error messages."""
    shown = ", ".join(f"{v:g}" for v in values[:limit])
    return f"[{shown}{', ...' if values.size > limit else ''}]"
