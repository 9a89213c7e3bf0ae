"""The pipeline: log → grid → counts → model → certain-optimal policies → report.

These are the functions the CLI and the HTTP service call:

* :func:`fit_model` reads the log (through a ``source`` callable, at most twice: once for
  the grid when the spec needs the data, once for the counts) into a :class:`FittedModel`:
  the grid, the counts, the coverage and the per-episode records the model check needs —
  never the raw table. :meth:`FittedModel.to_arrays` / :meth:`FittedModel.to_metadata` and
  :meth:`FittedModel.from_parts` persist it as npz (no pickle) + JSON.
* :func:`solve_model` estimates the model, solves it for each ξ, evaluates the solved, the
  ξ = 0 and the behaviour policies the same way, runs the model check and returns the
  :class:`~core.report.Report`.
* :func:`act` looks states up in a report's policy; :func:`run` does it all for a log file.

Nothing here does I/O other than reading the log source.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from core import solvers
from core.counts import TransitionCounts
from core.coverage import Coverage, coverage
from core.errors import SpecError
from core.estimate import Estimate
from core.estimators import fit
from core.grid import DEFAULT_MAX_CELLS, Grid, fit_grid
from core.model_check import ModelCheck, check_model
from core.report import (
    ActionInfo,
    CellPolicy,
    Convergence,
    CoverageInfo,
    CurvePoint,
    DimInfo,
    ModelCheckInfo,
    PolicyValue,
    Report,
    ReportWarning,
    Solution,
    Summary,
    finite,
)
from core.solvers import Evaluation, SolveResult
from core.spec import (
    EpisodesStart,
    EstimatorSpec,
    GridSpec,
    LogSpec,
    PipelineSpec,
    SolveSpec,
    StatesStart,
    UniformStart,
)
from core.tally import Episodes, Holdout, Tally, tally

__all__ = ["FittedModel", "PolicyLookup", "act", "fit_model", "run", "solve_model"]

Source = Callable[[], Iterator[pd.DataFrame]]
FitProgress = Callable[[str, int], None]
SolveProgress = Callable[[float, int, float], None]

_EXAMPLES = 5
"""How many example cells a warning names."""

_MASS = 1e-9
"""π(a|s) above this counts as the policy using the action (below it is solver rounding)."""


@dataclass(frozen=True, eq=False)
class FittedModel:
    """A log reduced to what the solves need.

    Attributes:
        log: The log spec it was read with.
        grid_spec: The grid spec.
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


def fit_model(
    source: Source,
    spec: LogSpec,
    grid: GridSpec,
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
        grid: The grid spec.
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
    return FittedModel(spec, grid, estimator, fitted, t, rule)


@dataclass
class _Progress:
    """Maps solver callbacks to overall progress over the tasks (solves and evaluations).

    Within a task the fraction is estimated as ``it / (it + 10)``: the solvers do not know
    their iteration count in advance, and this keeps the figure monotone below the next task.
    """

    report: SolveProgress | None
    tasks: int
    done: int = 0

    def callback(self) -> Callable[[int, float], None] | None:
        if self.report is None:
            return None
        report, done, tasks = self.report, self.done, self.tasks

        def cb(iteration: int, residual: float) -> None:
            report((done + iteration / (iteration + 10)) / tasks, iteration, residual)

        return cb

    def finish(self, iteration: int, residual: float) -> None:
        self.done += 1
        if self.report is not None:
            self.report(self.done / self.tasks, iteration, residual)


def solve_model(
    model: FittedModel, solve: SolveSpec, *, progress: SolveProgress | None = None
) -> Report:
    """Solve the fitted model for every ξ of the solve spec and build the report.

    For each ξ: the certain-optimal policy (``solve.method``, ``policy``), evaluated
    with ``solve.evaluation``; the ξ = 0 policy and the behaviour policy are evaluated
    with the same method, so the three summary figures are comparable. The curve of
    guaranteed start value against Φ(ξ) is the paper's Fig. 2.

    Args:
        model: The fitted model.
        solve: The solve spec (ξ or a list of ξ).
        progress: Called as ``progress(fraction, iteration, residual)`` during the solves;
            if it raises, the solve stops with that exception (how the service cancels).

    Returns:
        The report.

    Raises:
        SolverError: The solver rejects the arguments.
        SpecError: A start state cannot be placed on the grid.
    """
    estimate = model.estimate()
    start, start_text, start_warn = _start(model, solve)
    xis = solve.xis
    track = _Progress(progress, len(xis) + (0 not in xis) + 2)

    def run_one(xi: float) -> SolveResult:
        result = solvers.solve(
            estimate,
            xi=xi,
            gamma=solve.gamma,
            method=solve.method,
            policy=solve.policy,
            tol=solve.tolerance,
            max_iter=solve.max_iterations,
            start=start,
            report_evaluation=solve.evaluation,
            callback=track.callback(),
        )
        track.finish(result.nit, float(result.residuals[-1]) if result.nit else 0.0)
        return result

    results = [run_one(x) for x in xis]
    zero = results[xis.index(0)] if 0 in xis else run_one(0.0)
    method = zero.evaluation.method
    behaviour = solvers.evaluate(
        estimate, model.coverage.behaviour, gamma=solve.gamma, method=method, start=start
    )
    track.finish(0, behaviour.residual)

    def behaviour_value(d0: NDArray[np.float64]) -> Evaluation:
        # The model check's start cells are often exactly the report's (all episodes checked
        # in-sample): reuse that evaluation rather than invert the same system again.
        if np.array_equal(d0, start):
            return behaviour
        return solvers.evaluate(
            estimate, model.coverage.behaviour, gamma=solve.gamma, method=method, start=d0
        )

    check = check_model(
        behaviour_value, model.episodes, n_states=model.grid.n_cells, gamma=solve.gamma
    )
    track.finish(0, 0.0)

    solutions = [_solution(model, r, zero.evaluation, behaviour, start_text) for r in results]
    curve = [
        CurvePoint(
            xi=r.xi,
            confidence=r.confidence,
            guaranteed=_f(r.evaluation.start_guaranteed(r.xi)),
            expected=_f(r.evaluation.start_expected),
            sigma=_f(r.evaluation.start_sigma),
        )
        for r in results
    ]
    spec = PipelineSpec(log=model.log, grid=model.grid_spec, estimator=model.estimator, solve=solve)
    return Report(
        spec=spec,
        estimator=estimate.description,
        dims=_dims(model.grid),
        actions=_actions(model),
        coverage=_coverage(model),
        model_check=_check_info(check, solve.gamma),
        solutions=solutions,
        curve=curve,
        warnings=[*start_warn, *_data_warnings(model, check, method)],
    )


def run(
    log_path: str | Path,
    spec: PipelineSpec,
    *,
    fit_progress: FitProgress | None = None,
    solve_progress: SolveProgress | None = None,
    chunk_rows: int = 500_000,
    holdout: float = 0.0,
    seed: int = 0,
    max_cells: int = DEFAULT_MAX_CELLS,
) -> Report:
    """Read a log file, fit the model and solve it (what ``sigmaq solve`` does).

    Args:
        log_path: The log file.
        spec: The whole pipeline spec.
        fit_progress: See :func:`fit_model`.
        solve_progress: See :func:`solve_model`.
        chunk_rows: Rows per chunk read from the log.
        holdout: See :func:`fit_model`.
        seed: See :func:`fit_model`.
        max_cells: See :func:`fit_model`.

    Returns:
        The report.
    """
    from core.logs import read_log

    def source() -> Iterator[pd.DataFrame]:
        return read_log(log_path, spec.log, chunk_rows=chunk_rows)

    model = fit_model(
        source,
        spec.log,
        spec.grid,
        spec.estimator,
        progress=fit_progress,
        holdout=holdout,
        seed=seed,
        max_cells=max_cells,
    )
    return solve_model(model, spec.solve, progress=solve_progress)


@dataclass(frozen=True, eq=False)
class PolicyLookup:
    """One solution of a report as arrays, for answering many ``act`` queries quickly.

    Built once per (report, ξ) by :meth:`from_report`; :meth:`lookup` is then vectorised over
    the queried states and never walks the report's cells again.

    Attributes:
        grid: The grid the report was solved on.
        probs: π(a|s), shape ``(S, A)``.
        q: Q, shape ``(S, A)``.
        sigma_q: σQ, shape ``(S, A)``.
        q_u: Q − ξσQ, shape ``(S, A)``.
        best: Suggested action per cell, shape ``(S,)``: highest π, lowest index on ties.
        action_values: The logged code of each action.
    """

    grid: Grid
    probs: NDArray[np.float64]
    q: NDArray[np.float64]
    sigma_q: NDArray[np.float64]
    q_u: NDArray[np.float64]
    best: NDArray[np.int64]
    action_values: list[float]

    @classmethod
    def from_report(cls, report: Report, grid: Grid, *, xi: float | None = None) -> PolicyLookup:
        """Arrays of the solution for ``xi`` (required when the report holds several).

        Raises:
            SpecError: ``xi`` is not in the report, or the report does not fit the grid.
        """
        sol = report.solution(xi)
        if len(sol.cells) != grid.n_cells:
            msg = f"the report has {len(sol.cells)} cells, the grid {grid.n_cells}"
            raise SpecError(msg)
        probs = np.array([c.probs for c in sol.cells], dtype=np.float64)
        return cls(
            grid=grid,
            probs=probs,
            q=np.array([c.q for c in sol.cells], dtype=np.float64),
            sigma_q=np.array([c.sigma_q for c in sol.cells], dtype=np.float64),
            q_u=np.array([c.q_u for c in sol.cells], dtype=np.float64),
            # argmax returns the first maximum: the lowest index on ties.
            best=np.argmax(probs, axis=1).astype(np.int64),
            action_values=[a.value for a in report.actions],
        )

    def lookup(self, states: ArrayLike) -> list[dict[str, Any]]:
        """Look states up: see :func:`act` for the fields of each result.

        Raises:
            SpecError: Bad states (shape or values the grid rejects).
        """
        x = np.asarray(states, dtype=np.float64)
        if x.ndim == 1:
            x = x.reshape(1, -1)
        cells, clipped = self.grid.locate(x)
        return [
            {
                "cell": int(c),
                "index": list(self.grid.cell_index(int(c))),
                "clipped": bool(clipped[i]),
                "probs": self.probs[c].tolist(),
                "action": int(self.best[c]),
                "action_value": self.action_values[int(self.best[c])],
                "q": self.q[c].tolist(),
                "sigma_q": self.sigma_q[c].tolist(),
                "q_u": self.q_u[c].tolist(),
            }
            for i, c in enumerate(cells.tolist())
        ]


def act(
    report: Report, grid: Grid, states: ArrayLike, *, xi: float | None = None
) -> list[dict[str, Any]]:
    """Look states up in a report's policy.

    Args:
        report: A report of a model fitted on ``grid``.
        grid: The grid.
        states: Shape ``(n, d)`` (or ``(d,)`` for one state), one value per grid dimension
            in the grid's order.
        xi: Which solution of the report (required when it holds several).

    Returns:
        Per state: ``cell`` (id), ``index`` (bins), ``clipped``, ``probs``, ``action``
        (suggested index: highest π, lowest index on ties), ``action_value`` (its logged
        code), ``q``, ``sigma_q``, ``q_u`` (lists per action).

    Raises:
        SpecError: Bad states, or ``xi`` not in the report.
    """
    return PolicyLookup.from_report(report, grid, xi=xi).lookup(states)


# --- helpers ------------------------------------------------------------------------------


def _f(x: float) -> float:
    """A finite float for a required report field.

    The solvers return finite numbers; a non-finite one would be a solver bug, and becomes an
    error here rather than a NaN in the JSON.
    """
    v = finite(x)
    if v is None:
        msg = f"a report figure is not finite: {x!r}"
        raise ValueError(msg)
    return v


def _start(
    model: FittedModel, solve: SolveSpec
) -> tuple[NDArray[np.float64], str, list[ReportWarning]]:
    """The start-state distribution d0 (S,), its description, and a warning if it fell back."""
    s = solve.start
    visited = model.coverage.visited
    if isinstance(s, StatesStart):
        cells, _ = model.grid.locate(np.asarray(s.states, dtype=np.float64))
        w = np.ones(cells.size) if s.weights is None else np.asarray(s.weights, dtype=float)
        d0 = np.bincount(cells, weights=w, minlength=model.grid.n_cells)
        return d0 / d0.sum(), f"{cells.size} given state(s)", []
    if isinstance(s, EpisodesStart):
        counts = model.start_counts
        if counts.sum() > 0:
            n = int(counts.sum())
            return counts / counts.sum(), f"first states of the log's {n} episode(s)", []
    # UniformStart, or episodes without a recorded first state.
    d0 = visited / visited.sum()
    text = f"uniform over the {int(visited.sum())} visited cells"
    if isinstance(s, UniformStart):
        return d0, text, []
    warn = ReportWarning(
        code="start",
        message="no episode has a recorded first state; the start distribution is " + text,
    )
    return d0, text, [warn]


def _value(name: str, ev: Evaluation, xi: float) -> PolicyValue:
    return PolicyValue(
        policy=name,
        expected=_f(ev.start_expected),
        sigma=_f(ev.start_sigma),
        guaranteed=_f(ev.start_guaranteed(xi)),
        method=ev.method,
    )


def _examples(model: FittedModel, cells: NDArray[np.int64]) -> str:
    shown = ", ".join(str(model.grid.cell_index(int(c))) for c in cells[:_EXAMPLES])
    return shown + (", ..." if cells.size > _EXAMPLES else "")


def _solution(
    model: FittedModel,
    r: SolveResult,
    zero: Evaluation,
    behaviour: Evaluation,
    start_text: str,
) -> Solution:
    grid, cov = model.grid, model.coverage
    pi = np.asarray(r.policy)
    best = np.argmax(pi, axis=1)
    cells = [
        CellPolicy(
            cell=s,
            index=list(grid.cell_index(s)),
            bounds=grid.bounds(s),
            visits=int(cov.cell_visits[s]),
            action_visits=[int(v) for v in cov.pair_visits[s]],
            q=[_f(v) for v in r.q[s]],
            sigma_q=[_f(v) for v in r.sigma_q[s]],
            q_u=[_f(v) for v in r.q_u[s]],
            probs=[_f(v) for v in pi[s]],
            action=int(best[s]),
        )
        for s in range(grid.n_cells)
    ]
    solved = _value("solved", r.evaluation, r.xi)
    base = _value("behaviour", behaviour, r.xi)
    summary = Summary(
        xi=r.xi,
        confidence=r.confidence,
        start=start_text,
        evaluation=r.evaluation.method,
        solved=solved,
        expectation_optimal=_value("expectation-optimal", zero, r.xi),
        behaviour=base,
        guaranteed_gain=_f(solved.guaranteed - base.expected),
    )
    warnings = []
    untried = np.flatnonzero(((pi > _MASS) & cov.untried).any(axis=1))
    if untried.size:
        warnings.append(
            ReportWarning(
                code="untried-actions",
                message=(
                    f"in {untried.size} visited cell(s) the policy uses an action never tried "
                    "there (its value rests on the prior only), e.g. cells "
                    + _examples(model, untried)
                ),
            )
        )
    if not r.converged:
        warnings.append(
            ReportWarning(
                code="not-converged",
                message=f"the solver did not converge at ξ = {r.xi:g}: {r.message}",
            )
        )
    if summary.guaranteed_gain <= 0:
        warnings.append(
            ReportWarning(
                code="no-gain",
                message=(
                    f"at ξ = {r.xi:g} the policy's guaranteed value {solved.guaranteed:.6g} "
                    f"does not exceed the behaviour policy's expected value {base.expected:.6g}"
                    ": it is not guaranteed better than today's operation"
                ),
            )
        )
    residual = finite(float(r.residuals[-1])) if r.nit else None
    return Solution(
        xi=r.xi,
        confidence=r.confidence,
        cells=cells,
        summary=summary,
        convergence=Convergence(
            converged=r.converged,
            status=r.status,
            message=r.message,
            iterations=r.nit,
            residual=residual,
        ),
        warnings=warnings,
    )


def _dims(grid: Grid) -> list[DimInfo]:
    return [
        DimInfo(
            name=d.name,
            kind=d.kind,
            edges=None if d.discrete else d.points.tolist(),
            values=d.points.tolist() if d.discrete else None,
            note=d.note,
        )
        for d in grid.dims
    ]


def _actions(model: FittedModel) -> list[ActionInfo]:
    a = model.grid.action
    labels = model.log.action_labels
    return [
        ActionInfo(
            index=k,
            value=float(v),
            label=labels[k] if labels is not None else None,
            bounds=None if a.discrete else a.bounds(k),
        )
        for k, v in enumerate(a.centres())
    ]


def _coverage(model: FittedModel) -> CoverageInfo:
    t, cov, e = model.tally, model.coverage, model.episodes
    return CoverageInfo(
        rows=t.rows,
        transitions=model.counts.n_transitions,
        dropped_rows=t.dropped,
        episodes=e.n_episodes,
        held_out_episodes=int(e.held_out.sum()),
        cells=model.grid.n_cells,
        visited_cells=cov.n_visited,
        pairs_untried=int(cov.untried.sum()),
        unvisited_neighbours=int(cov.unvisited_neighbours.size),
        clipped={d.name: int(n) for d, n in zip(model.grid.dims, t.clipped, strict=True)},
        clipped_rows=t.clipped_rows,
        clipped_successors=t.clipped_successors,
        clipped_actions=t.clipped_actions,
    )


def _check_info(check: ModelCheck, gamma: float) -> ModelCheckInfo:
    return ModelCheckInfo(
        applicable=check.applicable,
        passed=check.passed,
        sample=check.sample,
        episodes=check.episodes,
        skipped_short=check.skipped_short,
        observed_mean=finite(check.observed_mean),
        observed_se=finite(check.observed_se),
        predicted=finite(check.predicted),
        predicted_sigma=finite(check.predicted_sigma),
        tail=finite(check.tail),
        z=finite(check.z),
        method=check.method,
        gamma=gamma,
        description=check.description,
    )


def _data_warnings(
    model: FittedModel, check: ModelCheck, method: Literal["full", "diagonal"]
) -> list[ReportWarning]:
    t, cov = model.tally, model.coverage
    out = []
    unvisited = model.grid.n_cells - cov.n_visited
    if unvisited or cov.untried.any():
        out.append(
            ReportWarning(
                code="unvisited",
                message=(
                    f"{unvisited} of {model.grid.n_cells} cells have no data and "
                    f"{int(cov.untried.sum())} (cell, action) pairs were never tried in visited "
                    f"cells; {cov.unvisited_neighbours.size} unvisited cells border the data"
                ),
            )
        )
    if t.clipped_rows or t.clipped_successors or t.clipped_actions:
        per_dim = ", ".join(
            f"{d.name}: {int(n)}" for d, n in zip(model.grid.dims, t.clipped, strict=True) if n
        )
        out.append(
            ReportWarning(
                code="clipped",
                message=(
                    f"{t.clipped_rows} row(s) had state values outside the grid and were "
                    f"clipped to the border cells ({per_dim or 'none'}); "
                    f"{t.clipped_successors} successor(s) and {t.clipped_actions} action(s) "
                    "were clipped"
                ),
            )
        )
    if not check.applicable:
        out.append(ReportWarning(code="no-model-check", message="model check " + check.description))
    elif not check.passed:
        out.append(ReportWarning(code="model-check", message=check.description))
    if method == "diagonal":
        out.append(
            ReportWarning(
                code="diagonal-evaluation",
                message=(
                    "the policies were evaluated with diagonal propagation (the grid is too "
                    "large for the full covariance): σ ignores correlations and is too small "
                    "to guarantee anything"
                ),
            )
        )
    return out
