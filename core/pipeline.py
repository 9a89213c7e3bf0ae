"""The pipeline: log → grid → counts → model → improved (or certain-optimal) policies → report.

These are the functions the CLI and the HTTP service call:

* :func:`~core.fitted.fit_model` reads the log into a :class:`~core.fitted.FittedModel`
  (:mod:`core.fitted`, which also persists it).
* :func:`solve_model` chooses a policy per ξ (objective "improvement": the improvement
  stage, :mod:`core.improvement_stage`; "certain-optimal": the Q − ξσQ solve), evaluates it
  and the behaviour policy the same way, checks the model and the claimed improvement on
  held-out units, and has :mod:`core.report.assemble` build the :class:`~core.report.Report`.
* :func:`~core.serving.act` looks states up in a report's policy (:mod:`core.serving`);
  :func:`run` does it all for a log file.

Nothing here does I/O other than reading the log source.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from core import solvers
from core.fitted import FitProgress, FittedModel, fit_model
from core.grid import DEFAULT_MAX_CELLS
from core.improvement_stage import improve
from core.report import Report, ReportWarning, report_warning
from core.report.assemble import Solved, assemble_report
from core.serving import PolicyLookup, act
from core.solvers import Evaluation, SolveResult
from core.spec import (
    EpisodesStart,
    PipelineSpec,
    SolveSpec,
    StatesStart,
    UniformStart,
)
from core.stages import CHECK, EVALUATE, FIT, READ, StageCallback, fit_stages, solve_stage
from core.sweep import SweepMap, solve_xi

__all__ = ["FittedModel", "PolicyLookup", "act", "fit_log", "fit_model", "run", "solve_model"]

SolveProgress = Callable[[float, int, float], None]


@dataclass
class _Progress:
    """Maps solver callbacks to overall progress over the tasks (solves and evaluations).

    Within a task the fraction is estimated as ``it / (it + 10)``: the solvers do not know
    their iteration count in advance, and this keeps the figure monotone below the next task.
    """

    report: SolveProgress | None
    tasks: int
    done: int = 0
    last: tuple[int, float] = (0, 0.0)

    def callback(self) -> Callable[[int, float], None] | None:
        if self.report is None:
            return None
        report, done, tasks = self.report, self.done, self.tasks

        def cb(iteration: int, residual: float) -> None:
            report((done + iteration / (iteration + 10)) / tasks, iteration, residual)

        return cb

    def finish(self, iteration: int, residual: float) -> None:
        self.done += 1
        self.last = (iteration, residual)
        if self.report is not None:
            self.report(self.done / self.tasks, iteration, residual)

    def tick(self) -> None:
        """Report again while waiting for remote tasks (how a cancellation is noticed)."""
        if self.report is not None:
            self.report(self.done / self.tasks, *self.last)


def solve_model(
    model: FittedModel,
    solve: SolveSpec,
    *,
    progress: SolveProgress | None = None,
    stage: StageCallback | None = None,
    sweep: SweepMap | None = None,
) -> Report:
    """Solve the fitted model for every ξ of the solve spec and build the report.

    Objective ``"improvement"`` (:mod:`core.improvement_stage`): the improvement method chooses
    a policy per ξ on the training part of the log, the policy is evaluated on the same model
    and checked on the held-out part. Objective ``"certain-optimal"``: for each ξ the
    certain-optimal policy (``solve.method``, ``policy``), evaluated with
    ``solve.evaluation``, with the ξ = 0 policy evaluated the same way; its improvement over
    the operators is the model's, uncorrected. Both: the behaviour policy is evaluated the
    same way, and the model check is core.validation's on held-out units.

    Args:
        model: The fitted model.
        solve: The solve spec (ξ or a list of ξ).
        progress: Called as ``progress(fraction, iteration, residual)`` during the solves;
            if it raises, the solve stops with that exception (how the service cancels).
        stage: Told each stage as it begins (:mod:`core.stages`): certain-optimal ``fit``,
            ``solve ξ k of n`` per ξ, ``evaluate``, ``check``; improvement ``fit``,
            ``solve ξ 1-n of n``, ``check``, ``evaluate``. If it raises, the solve stops.
        sweep: Runs the certain-optimal solves of the ξ values (and of ξ = 0) as separate
            tasks (:mod:`core.sweep`; same results); None solves them here, one by one. Its
            progress then moves per finished solve, not per iteration.

    Returns:
        The report.

    Raises:
        SolverError: The solver rejects the arguments.
        SpecError: A start state cannot be placed on the grid.
    """
    start, start_text, start_warn = _start(model, solve)
    if solve.objective == "improvement":
        return _improvement_report(model, solve, start, start_text, start_warn, progress, stage)
    tell = stage or (lambda _: None)
    tell(FIT)
    estimate = model.estimate()
    xis = solve.xis
    track = _Progress(progress, len(xis) + (0 not in xis) + 2)

    def run_one(xi: float) -> SolveResult:
        cb = track.callback()
        result = solve_xi(xi, estimate=estimate, solve=solve, start=start, callback=cb)
        track.finish(result.nit, float(result.residuals[-1]) if result.nit else 0.0)
        return result

    if sweep is None:
        results = []
        for k, xi in enumerate(xis, start=1):
            tell(solve_stage(k, len(xis)))
            results.append(run_one(xi))
        tell(EVALUATE)
        zero = results[xis.index(0)] if 0 in xis else run_one(0.0)
    else:
        wanted = list(xis) if 0 in xis else [*xis, 0.0]
        # The solves run at once on the cluster: one stage for the whole sweep.
        tell(solve_stage(1, len(xis), len(xis)))

        def done(_: int, r: SolveResult) -> None:
            track.finish(r.nit, float(r.residuals[-1]) if r.nit else 0.0)

        shared = {"estimate": estimate, "solve": solve, "start": start}
        solved = sweep(solve_xi, wanted, shared, done, track.tick)
        tell(EVALUATE)
        results = solved[: len(xis)]
        zero = results[xis.index(0)] if 0 in xis else solved[-1]
    behaviour = solvers.evaluate(
        estimate,
        model.coverage.behaviour,
        gamma=solve.gamma,
        method=zero.evaluation.method,
        start=start,
    )
    track.finish(0, behaviour.residual)
    tell(CHECK)
    checked = improve(model, solve, start, policies=[r.policy for r in results])
    track.finish(0, 0.0)
    return assemble_report(
        model,
        solve,
        description=estimate.description,
        solved=[Solved.from_result(r) for r in results],
        zero=zero.evaluation,
        behaviour=behaviour,
        stage=checked,
        start_text=start_text,
        start_warnings=start_warn,
    )


def _improvement_report(
    model: FittedModel,
    solve: SolveSpec,
    start: NDArray[np.float64],
    start_text: str,
    start_warn: list[ReportWarning],
    progress: SolveProgress | None,
    tell: StageCallback | None,
) -> Report:
    """The report of objective ``"improvement"``: choose, evaluate and check per ξ."""
    track = _Progress(progress, 2)
    stage = improve(model, solve, start, stage=tell)
    track.finish(0, 0.0)
    if tell is not None:
        tell(EVALUATE)
    n_states = model.grid.n_cells
    method: Literal["full", "diagonal"] = (
        "full"
        if solve.evaluation == "full"
        or (solve.evaluation == "auto" and n_states <= solvers.FULL_EVALUATION_MAX_STATES)
        else "diagonal"
    )

    def evaluate(policy: NDArray[np.float64]) -> Evaluation:
        return solvers.evaluate(stage.model, policy, gamma=solve.gamma, method=method, start=start)

    behaviour = evaluate(stage.behaviour)
    done: list[tuple[NDArray[np.float64], Evaluation]] = []
    solved = []
    for outcome in stage.outcomes:
        c = outcome.choice
        # Deferred cells: the operators act, as the whole log estimates them.
        policy = np.where(c.deferred[:, None], stage.behaviour, c.policy)
        # A sweep often recommends the same policy at several ξ: evaluate it once.
        ev = next((e for p, e in done if np.array_equal(p, policy)), None)
        if ev is None:
            ev = evaluate(policy)
            done.append((policy, ev))
        solved.append(Solved.from_evaluation(c.xi, policy, ev, stage.method))
    track.finish(0, 0.0)
    return assemble_report(
        model,
        solve,
        description=stage.model.description,
        solved=solved,
        zero=None,
        behaviour=behaviour,
        stage=stage,
        start_text=start_text,
        start_warnings=start_warn,
    )


def run(
    log_path: str | Path,
    spec: PipelineSpec,
    *,
    fit_progress: FitProgress | None = None,
    solve_progress: SolveProgress | None = None,
    stage: StageCallback | None = None,
    chunk_rows: int = 500_000,
    holdout: float = 0.0,
    seed: int = 0,
    max_cells: int = DEFAULT_MAX_CELLS,
    sweep: SweepMap | None = None,
) -> Report:
    """Read a log file, fit the model and solve it (what ``sigmaq solve`` does).

    Args:
        log_path: The log file.
        spec: The whole pipeline spec.
        fit_progress: See :func:`fit_model`.
        solve_progress: See :func:`solve_model`.
        stage: See :func:`solve_model`; told the fit's stages too (``read`` when the log is
            opened, then ``grid`` and ``count`` as :func:`fit_model` reports its passes).
        chunk_rows: Rows per chunk read from the log.
        holdout: See :func:`fit_model`.
        seed: See :func:`fit_model`.
        max_cells: See :func:`fit_model`.
        sweep: See :func:`solve_model`.

    Returns:
        The report.
    """
    model = fit_log(
        log_path,
        spec,
        fit_progress=fit_progress,
        stage=stage,
        chunk_rows=chunk_rows,
        holdout=holdout,
        seed=seed,
        max_cells=max_cells,
    )
    return solve_model(model, spec.solve, progress=solve_progress, stage=stage, sweep=sweep)


def fit_log(
    log_path: str | Path,
    spec: PipelineSpec,
    *,
    fit_progress: FitProgress | None = None,
    stage: StageCallback | None = None,
    chunk_rows: int = 500_000,
    holdout: float = 0.0,
    seed: int = 0,
    max_cells: int = DEFAULT_MAX_CELLS,
) -> FittedModel:
    """Read a log file and fit the model: :func:`run` without the solve (same arguments)."""
    from core.logs import read_log

    def source() -> Iterator[pd.DataFrame]:
        return read_log(log_path, spec.log, chunk_rows=chunk_rows)

    if stage is not None:
        stage(READ)
    return fit_model(
        source,
        spec.log,
        spec.grid,
        spec.estimator,
        progress=fit_progress if stage is None else fit_stages(stage, fit_progress),
        holdout=holdout,
        seed=seed,
        max_cells=max_cells,
    )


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
    warn = report_warning(
        "start", "no episode has a recorded first state; the start distribution is " + text
    )
    return d0, text, [warn]
