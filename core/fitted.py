"""The fitted model: a log reduced to its grid, counts and episode records, and its persistence.

:func:`fit_model` reads the log (through a ``source`` callable, at most twice: once for the
grid when the spec needs the data, once for the counts) into a :class:`FittedModel`: the grid,
the counts, the coverage and the per-episode records the model check needs — never the raw
table. :meth:`FittedModel.to_arrays` / :meth:`FittedModel.to_metadata` and
:meth:`FittedModel.from_parts` persist it as npz (no pickle) + JSON.

Nothing here does I/O other than reading the log source.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from core.counts import TransitionCounts
from core.coverage import Coverage, coverage
from core.errors import SpecError
from core.estimate import Estimate, fit
from core.grid import DEFAULT_MAX_CELLS, Grid, fit_grid, resolved_spec
from core.improvement import Batch
from core.log_pass import Episodes, Holdout, Steps, Tally, tally
from core.spec import EstimatorSpec, GridSpec, LogSpec
from core.within_cell import PositionMoments, confounded_cells

__all__ = ["FitProgress", "FittedModel", "Source", "fit_model"]

Source = Callable[[], Iterator[pd.DataFrame]]
FitProgress = Callable[[str, int], None]


@dataclass(frozen=True, eq=False)
class FittedModel:
    """A log reduced to what the solves need.

    Attributes:
        log: The log spec it was read with.
        grid_spec: The grid spec; for an automatic grid the explicit edges and values it
            chose (:func:`~core.grid.resolved_spec`), so that the stored spec rebuilds it.
        estimator: The estimator spec (applied at solve time; cheap, O(nnz)).
        grid: The fitted grid.
        tally: Counts, clipping statistics and per-episode records.
        holdout: The hold-out rule the counts were built with.
        coverage: Derived from the counts (not stored).
    """

    log: LogSpec
    grid_spec: GridSpec
    estimator: EstimatorSpec
    grid: Grid
    tally: Tally
    holdout: Holdout
    coverage: Coverage = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "coverage", coverage(self.tally.counts, self.grid.shape))

    @property
    def counts(self) -> TransitionCounts:
        """Transition counts of the fitted episodes."""
        return self.tally.counts

    @property
    def episodes(self) -> Episodes:
        """Per-episode start cells, outcomes and rewards."""
        return self.tally.episodes

    @property
    def start_counts(self) -> NDArray[np.float64]:
        """Shape ``(S,)``: episodes starting in each cell."""
        start = self.episodes.start_cell
        return np.bincount(start[start >= 0], minlength=self.grid.n_cells).astype(np.float64)

    def batch(self) -> Batch:
        """Every logged transition on the grid, held-out episodes included.

        What the improvement methods and the off-policy checks read.

        Raises:
            SpecError: The model was stored before transitions were kept: fit it again.
        """
        steps = self.tally.steps
        if steps is None:
            msg = "the stored model holds no transitions (fitted by an older version): fit again"
            raise SpecError(msg)
        return Batch.from_arrays(
            *(getattr(steps, name) for name in Steps.FIELDS),
            n_states=self.grid.n_cells,
            n_actions=self.grid.n_actions,
        )

    def confounded_cells(self) -> NDArray[np.bool_]:
        """Shape ``(S,)``: cells where the operators act on the position within the cell.

        :func:`core.within_cell.confounded_cells`; none without a binned dimension or for a
        model stored before the positions were kept.
        """
        positions = self.tally.positions
        if positions is None:
            return np.zeros(self.grid.n_cells, dtype=bool)
        return confounded_cells(positions, self.grid.n_cells, self.grid.n_actions)

    def estimate(self) -> Estimate:
        """The model's estimate under its estimator spec."""
        transitions, rewards = self.estimator.to_core()
        return fit(self.counts, transitions, rewards)

    def to_arrays(self) -> dict[str, NDArray[Any]]:
        """Every array, for ``numpy.savez`` (plain numeric dtypes; no object arrays)."""
        c, e, t = self.counts, self.episodes, self.tally
        return {
            **self.grid.to_arrays(),
            "counts.indptr": c.indptr,
            "counts.indices": c.indices,
            "counts.count": c.count,
            "counts.reward_sum": c.reward_sum,
            "counts.reward_m2": c.reward_m2,
            "episodes.start_cell": e.start_cell,
            "episodes.terminated": e.terminated,
            "episodes.held_out": e.held_out,
            "episodes.reward_indptr": e.reward_indptr,
            "episodes.rewards": e.rewards,
            "tally.clipped": t.clipped,
            **(
                {}
                if t.steps is None
                else {f"steps.{name}": getattr(t.steps, name) for name in Steps.FIELDS}
            ),
            **(
                {}
                if t.positions is None
                else {
                    f"positions.{name}": getattr(t.positions, name)
                    for name in PositionMoments.FIELDS
                }
            ),
        }

    def to_metadata(self) -> dict[str, Any]:
        """Everything else, JSON-able."""
        t = self.tally
        return {
            "log": self.log.model_dump(mode="json"),
            "grid_spec": self.grid_spec.model_dump(mode="json"),
            "estimator": self.estimator.model_dump(mode="json"),
            "grid": self.grid.to_metadata(),
            "n_states": self.counts.n_states,
            "n_actions": self.counts.n_actions,
            "rows": t.rows,
            "dropped": t.dropped,
            "clipped_rows": t.clipped_rows,
            "clipped_successors": t.clipped_successors,
            "clipped_actions": t.clipped_actions,
            "holdout": {"fraction": self.holdout.fraction, "seed": self.holdout.seed},
        }

    @classmethod
    def from_parts(
        cls, arrays: Mapping[str, NDArray[Any]], metadata: Mapping[str, Any]
    ) -> FittedModel:
        """Rebuild a model from :meth:`to_arrays` and :meth:`to_metadata` output.

        Raises:
            SpecError: A part is missing or inconsistent.
        """
        try:
            grid = Grid.from_parts(arrays, metadata["grid"])
            counts = TransitionCounts(
                int(metadata["n_states"]),
                int(metadata["n_actions"]),
                np.asarray(arrays["counts.indptr"], dtype=np.int64),
                np.asarray(arrays["counts.indices"], dtype=np.int64),
                np.asarray(arrays["counts.count"], dtype=np.float64),
                np.asarray(arrays["counts.reward_sum"], dtype=np.float64),
                np.asarray(arrays["counts.reward_m2"], dtype=np.float64),
            )
            episodes = Episodes(
                np.asarray(arrays["episodes.start_cell"], dtype=np.int64),
                np.asarray(arrays["episodes.terminated"], dtype=bool),
                np.asarray(arrays["episodes.held_out"], dtype=bool),
                np.asarray(arrays["episodes.reward_indptr"], dtype=np.int64),
                np.asarray(arrays["episodes.rewards"], dtype=np.float64),
            )
            t = Tally(
                counts,
                episodes,
                int(metadata["rows"]),
                int(metadata["dropped"]),
                np.asarray(arrays["tally.clipped"], dtype=np.int64),
                int(metadata["clipped_rows"]),
                int(metadata["clipped_successors"]),
                int(metadata["clipped_actions"]),
                _stored_steps(arrays),
                _stored_positions(arrays),
            )
            holdout = Holdout(**metadata["holdout"])
            log = LogSpec.model_validate(metadata["log"])
            grid_spec = GridSpec.model_validate(metadata["grid_spec"])
            estimator = EstimatorSpec.model_validate(metadata["estimator"])
        except KeyError as err:
            msg = f"the stored model is incomplete: {err.args[0]!r} is missing"
            raise SpecError(msg) from None
        if (counts.n_states, counts.n_actions) != (grid.n_cells, grid.n_actions):
            msg = (
                f"the stored counts ({counts.n_states} states, {counts.n_actions} actions) do "
                f"not match the stored grid ({grid.n_cells} cells, {grid.n_actions} actions)"
            )
            raise SpecError(msg)
        return cls(log, grid_spec, estimator, grid, t, holdout)


def _stored_steps(arrays: Mapping[str, NDArray[Any]]) -> Steps | None:
    if f"steps.{Steps.FIELDS[0]}" not in arrays:
        return None
    dtypes = (np.int64, np.int64, np.float64, np.int64, np.bool_, np.int64)
    return Steps(
        *(
            np.asarray(arrays[f"steps.{n}"], dtype=t)
            for n, t in zip(Steps.FIELDS, dtypes, strict=True)
        )
    )


def _stored_positions(arrays: Mapping[str, NDArray[Any]]) -> PositionMoments | None:
    pairs, *sums = (f"positions.{n}" for n in PositionMoments.FIELDS)
    if pairs not in arrays:
        return None
    return PositionMoments(
        np.asarray(arrays[pairs], dtype=np.int64),
        *(np.asarray(arrays[n], dtype=np.float64) for n in sums),
    )


def fit_model(
    source: Source,
    spec: LogSpec,
    grid: GridSpec | None,
    estimator: EstimatorSpec,
    *,
    progress: FitProgress | None = None,
    holdout: float = 0.0,
    seed: int = 0,
    max_cells: int = DEFAULT_MAX_CELLS,
) -> FittedModel:
    """Read the log into a fitted model (grid, counts, coverage, episode records).

    Args:
        source: Returns a fresh iterator over the log's canonical chunks each time it is
            called (e.g. ``lambda: read_log(path, spec)``); called once or twice.
        spec: The log spec (for its action labels, and stored with the model).
        grid: The grid spec; None for the automatic grid (:mod:`core.grid.auto`).
        estimator: The estimator spec (validated now, applied at solve time).
        progress: Called as ``progress(stage, rows_read)`` after each chunk, with stage
            ``"grid"`` (the pass that fits the edges, if needed) or ``"counts"``. If it
            raises, the fit stops with that exception (how the service cancels).
        holdout: Fraction of episodes (by a seeded hash of the episode id) left out of the
            counts and used for an out-of-sample model check; 0 checks in-sample.
        seed: Seed of the hold-out hash.
        max_cells: Cap on the number of grid cells.

    Returns:
        The fitted model.

    Raises:
        SpecError: The grid does not fit the data or the caps.
        LogReadError: From the log source.
        EstimationError: The log holds no transition at all.
    """
    rule = Holdout(holdout, seed)
    fitted = fit_grid(
        grid,
        source,
        state=spec.state,
        action_labels=spec.action_labels,
        max_cells=max_cells,
        progress=None if progress is None else lambda n: progress("grid", n),
    )
    t = tally(
        source(),
        fitted,
        holdout=rule,
        progress=None if progress is None else lambda n: progress("counts", n),
    )
    t.counts.require_data()
    grid_spec = resolved_spec(fitted) if grid is None else grid
    return FittedModel(spec, grid_spec, estimator, fitted, t, rule)
