"""Fitting a grid to the data: :func:`fit_grid` builds a :class:`~core.grid.Grid` from a spec.

It reads the data at most once, in chunks, and only when the spec needs it (quantile edges, a
uniform dimension without a range, discrete values to be found, actions as logged, or no grid
spec at all: the automatic grid of :mod:`core.grid.auto`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from core import table
from core.errors import SpecError
from core.grid.auto import AUTO_NOTE, auto_cell_cap, plan_bins
from core.grid.cells import DEFAULT_MAX_CELLS, Dimension, Grid
from core.spec import DiscreteBins, EdgesBins, GridSpec, QuantileBins, UniformBins

__all__ = ["DEFAULT_MAX_ACTIONS", "DEFAULT_SAMPLE_SIZE", "ROBUST_RANGE_QUANTILES", "fit_grid"]

Bins = UniformBins | QuantileBins | EdgesBins | DiscreteBins

DEFAULT_MAX_ACTIONS = 256
"""Default cap on distinct logged actions: more than this is almost surely a continuous action
that needs an ``action`` binning in the grid spec."""

DEFAULT_SAMPLE_SIZE = 200_000
"""Rows kept in the reservoir sample used for quantile edges and robust ranges."""

ROBUST_RANGE_QUANTILES = (0.005, 0.995)
"""A uniform dimension without ``low``/``high`` spans the 0.5–99.5 % quantiles of the data:
a handful of sensor spikes then do not stretch the grid (the spikes are clipped and counted)."""

_SEED = 20090101
"""Fixed seed of the reservoir sample, so that a grid is reproducible from the same log."""


class _Reservoir:
    """A uniform sample without replacement of at most ``size`` rows of a stream.

    Bottom-k sampling: every row gets an independent uniform key from a fixed-seed generator
    and the sample is the ``size`` rows with the smallest keys, which is a uniform sample of
    the rows seen so far. Chunk by chunk it costs O(chunk) time and O(size) memory, and with
    at most ``size`` rows it is the data itself (quantiles are then exact).
    """

    def __init__(self, size: int, width: int) -> None:
        self._size = size
        self._rng = np.random.default_rng(_SEED)
        self._keys = np.zeros(0)
        self.rows = np.zeros((0, width))

    def add(self, rows: NDArray[np.float64]) -> None:
        keys = np.concatenate([self._keys, self._rng.random(rows.shape[0])])
        data = np.concatenate([self.rows, rows])
        if keys.size > self._size:
            keep = np.argpartition(keys, self._size)[: self._size]
            keys, data = keys[keep], data[keep]
        self._keys, self.rows = keys, data


@dataclass
class _Scan:
    """What one pass over the data collects for :func:`fit_grid`."""

    states: _Reservoir
    values: list[set[float]]
    actions: _Reservoir
    action_values: set[float]
    rows: int = 0


def _scan(
    chunks: Iterable[pd.DataFrame],
    names: Sequence[str],
    sample_size: int,
    max_values: int,
    progress: Callable[[int], None] | None,
) -> _Scan:
    """One pass over the canonical chunks: reservoir of states, distinct values and actions.

    Quantiles and robust ranges use the ``s.*`` columns only (the distribution of visited
    states). Discrete values are taken from ``s.*`` and ``ns.*`` both, because an explicit
    transitions log may reach a successor that never appears as a state (Table 1's last
    state). Distinct values are collected up to ``max_values`` (more is reported by the
    caller, never held).
    """
    s_cols = table.state_columns(names)
    ns_cols = table.next_state_columns(names)
    scan = _Scan(
        _Reservoir(sample_size, len(names)),
        [set() for _ in names],
        _Reservoir(sample_size, 1),
        set(),
    )
    for chunk in chunks:
        states = chunk[s_cols].to_numpy(dtype=np.float64)
        nexts = chunk[ns_cols].to_numpy(dtype=np.float64)
        scan.states.add(states)
        for k, found in enumerate(scan.values):
            if len(found) <= max_values:
                col = np.concatenate([states[:, k], nexts[:, k]])
                found.update(np.unique(col[np.isfinite(col)]).tolist())
        acts = chunk[table.ACTION].to_numpy(dtype=np.float64)
        acts = acts[np.isfinite(acts)]
        scan.actions.add(acts.reshape(-1, 1))
        if len(scan.action_values) <= max_values:
            scan.action_values.update(np.unique(acts).tolist())
        scan.rows += len(chunk)
        if progress is not None:
            progress(scan.rows)
    return scan


def _uniform(name: str, spec: UniformBins, data: NDArray[np.float64]) -> Dimension:
    if spec.low is not None and spec.high is not None:
        edges = np.linspace(spec.low, spec.high, spec.bins + 1)
        return Dimension(name, "uniform", edges, f"uniform over [{spec.low:g}, {spec.high:g}]")
    if data.size == 0:
        msg = f"dimension {name!r} has no range given and the log has no values for it"
        raise SpecError(msg, dimension=name)
    q_lo, q_hi = (float(q) for q in np.quantile(data, ROBUST_RANGE_QUANTILES))
    lo = q_lo if spec.low is None else spec.low
    hi = q_hi if spec.high is None else spec.high
    if not hi > lo:
        # Constant data, or a given bound beyond the data: a unit-width range on the free side
        # keeps every observation in a real bin instead of failing on a degenerate grid.
        if spec.low is None and spec.high is None:
            lo, hi = lo - 0.5, lo + 0.5
        elif spec.low is None:
            lo = hi - 1.0
        else:
            hi = lo + 1.0
    p_lo, p_hi = (100 * q for q in ROBUST_RANGE_QUANTILES)
    note = (
        f"uniform over [{lo:g}, {hi:g}]; missing bounds from the {p_lo:g} % / {p_hi:g} % "
        f"quantiles of {data.size} sampled values"
    )
    return Dimension(name, "uniform", np.linspace(lo, hi, spec.bins + 1), note)


def _quantile(name: str, spec: QuantileBins, data: NDArray[np.float64], total: int) -> Dimension:
    if data.size == 0:
        msg = f"dimension {name!r} has quantile bins but the log has no values for it"
        raise SpecError(msg, dimension=name)
    # Equal-frequency edges: the interior edge k is the value of rank ceil(k·n/bins) (0-based)
    # of the sorted data, so bin k = [e_k, e_{k+1}) holds the ranks ceil(k·n/bins) ..
    # ceil((k+1)·n/bins) - 1: every bin gets n/bins values rounded either way, ties apart.
    ordered = np.sort(data)
    ranks = np.ceil(np.arange(1, spec.bins) * ordered.size / spec.bins).astype(np.int64)
    inner = ordered[np.minimum(ranks, ordered.size - 1)]
    edges = np.unique(np.concatenate([ordered[:1], inner, ordered[-1:]]))
    source = "exact" if data.size >= total else f"from a sample of {data.size} of {total} rows"
    note = f"{spec.bins} equal-frequency bins ({source})"
    if edges.size < 2:
        edges = np.array([edges[0] - 0.5, edges[0] + 0.5])
    if edges.size - 1 < spec.bins:
        note += f"; ties leave {edges.size - 1} distinct bins"
    return Dimension(name, "quantile", edges, note)


def _dimension(
    name: str, spec: Bins, data: NDArray[np.float64], found: set[float], total: int, cap: int
) -> Dimension:
    if isinstance(spec, UniformBins):
        return _uniform(name, spec, data)
    if isinstance(spec, QuantileBins):
        return _quantile(name, spec, data, total)
    if isinstance(spec, EdgesBins):
        return Dimension(name, "edges", np.asarray(spec.edges, dtype=np.float64), "given edges")
    if spec.values is not None:
        return Dimension(name, "discrete", np.asarray(spec.values, dtype=np.float64), "given")
    if len(found) > cap:
        msg = (
            f"dimension {name!r} is discrete but has more than {cap} distinct values; "
            "bin it (uniform, quantile or edges)"
        )
        raise SpecError(msg, dimension=name, limit=cap)
    if not found:
        msg = f"dimension {name!r} is discrete but the log has no values for it"
        raise SpecError(msg, dimension=name)
    return Dimension(name, "discrete", np.array(sorted(found)), "values found in the log")


def _needs_data(spec: Bins) -> bool:
    if isinstance(spec, UniformBins):
        return spec.low is None or spec.high is None
    if isinstance(spec, DiscreteBins):
        return spec.values is None
    return isinstance(spec, QuantileBins)


def _auto_dims(names: Sequence[str], scan: _Scan, max_cells: int) -> tuple[Dimension, ...]:
    """The automatic grid's dimensions (:mod:`core.grid.auto`), with a note saying so."""
    cap = auto_cell_cap(scan.rows, max_cells)
    plan = plan_bins([max(len(v), 1) for v in scan.values], cap)
    dims = []
    for k, (name, bins) in enumerate(zip(names, plan, strict=True)):
        spec: Bins = (
            DiscreteBins(kind="discrete")
            if bins is None
            else QuantileBins(kind="quantile", bins=bins)
        )
        d = _dimension(name, spec, scan.states.rows[:, k], scan.values[k], scan.rows, max_cells)
        note = f"{AUTO_NOTE} (at most {cap} cells for {scan.rows} rows): {d.note}"
        dims.append(Dimension(name, d.kind, d.points, note))
    return tuple(dims)


def fit_grid(
    spec: GridSpec | None,
    source: Callable[[], Iterator[pd.DataFrame]],
    *,
    state: Sequence[str] = (),
    action_labels: Sequence[str] | None = None,
    max_cells: int = DEFAULT_MAX_CELLS,
    max_actions: int = DEFAULT_MAX_ACTIONS,
    sample_size: int = DEFAULT_SAMPLE_SIZE,
    progress: Callable[[int], None] | None = None,
) -> Grid:
    """Build the grid for a grid spec from the log.

    The data are read once (``source()`` is called once) if any dimension or the action
    mapping needs them, otherwise not at all. Quantile edges and robust ranges come from a
    uniform reservoir sample of at most ``sample_size`` rows with a fixed seed: exact when the
    log is smaller, and for larger logs the sample quantiles are within about
    ``sqrt(q(1-q)/sample_size)`` (≤ 0.11 percentage points at the default size) of the true
    ones, which is immaterial for a bin edge and keeps the pass O(chunk) in memory.

    Args:
        spec: The grid spec; the cell index is row-major over ``spec.dims`` in that order.
            None: the automatic grid of :mod:`core.grid.auto` over ``state``, in that order.
        source: Returns a fresh iterator over canonical chunks (see :mod:`core.table`).
        state: The log's state keys; needed (only) when ``spec`` is None.
        action_labels: The log's categorical action labels (``LogSpec.action_labels``): the
            actions are then the label indices ``0 .. len - 1``, all of them, seen or not.
        max_cells: Cap on the number of cells.
        max_actions: Cap on the number of distinct logged actions.
        sample_size: Reservoir size for quantiles and robust ranges.
        progress: Called with the number of rows read so far after each chunk.

    Returns:
        The grid.

    Raises:
        SpecError: The spec does not fit the data or the caps.
    """
    names = list(state) if spec is None else [d.name for d in spec.dims]
    if not names:
        msg = "an automatic grid needs the log's state keys, got none"
        raise SpecError(msg)
    binned_action = None if spec is None else spec.action
    fixed_actions = binned_action is not None or action_labels is not None
    needs = spec is None or any(_needs_data(d) for d in spec.dims) or not fixed_actions
    if binned_action is not None:
        needs = needs or _needs_data(binned_action)
    if needs:
        cap = max(max_cells, max_actions)
        scan = _scan(source(), names, sample_size, cap, progress)
    else:
        scan = _Scan(_Reservoir(0, len(names)), [set() for _ in names], _Reservoir(0, 1), set())
    dims = (
        _auto_dims(names, scan, max_cells)
        if spec is None
        else tuple(
            _dimension(n, d, scan.states.rows[:, k], scan.values[k], scan.rows, max_cells)
            for k, (n, d) in enumerate(zip(names, spec.dims, strict=True))
        )
    )
    if binned_action is not None:
        action = _dimension(
            "action",
            binned_action,
            scan.actions.rows[:, 0],
            scan.action_values,
            scan.rows,
            max_actions,
        )
    elif action_labels is not None:
        codes = np.arange(len(action_labels), dtype=np.float64)
        action = Dimension("action", "discrete", codes, "indices of the log's action labels")
    else:
        if len(scan.action_values) > max_actions:
            msg = (
                f"the log has more than {max_actions} distinct actions; bin the action "
                "(grid.action) if it is continuous"
            )
            raise SpecError(msg, limit=max_actions)
        if not scan.action_values:
            msg = "the log has no action (every row is a final observation)"
            raise SpecError(msg)
        codes = np.array(sorted(scan.action_values))
        action = Dimension("action", "discrete", codes, "codes as logged")
    return Grid(dims, action, max_cells)
