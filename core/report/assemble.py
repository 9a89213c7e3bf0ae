"""Report assembly: from solver results and the fitted model to the :class:`Report` fields.

Every figure and warning a report shows is worded here, so "change the report" is this module
(and :mod:`core.report.schema` for its fields).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from core.grid import Grid
from core.model_check import ModelCheck
from core.report.schema import (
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
from core.spec import PipelineSpec, SolveSpec

if TYPE_CHECKING:
    from core.fitted import FittedModel

__all__ = ["assemble_report", "coverage_warnings"]

_EXAMPLES = 5
"""How many example cells a warning names."""

_MASS = 1e-9
"""π(a|s) above this counts as the policy using the action (below it is solver rounding)."""


def assemble_report(
    model: FittedModel,
    solve: SolveSpec,
    *,
    description: str,
    results: list[SolveResult],
    zero: Evaluation,
    behaviour: Evaluation,
    check: ModelCheck,
    start_text: str,
    start_warnings: list[ReportWarning],
) -> Report:
    """The report of a fitted model's solves.

    Args:
        model: The fitted model.
        solve: The solve spec the results were computed with.
        description: The estimator's description (:attr:`core.estimate.Estimate.description`).
        results: One solve per ξ of ``solve``, in its order.
        zero: The evaluation of the ξ = 0 (expectation-optimal) policy.
        behaviour: The evaluation of the behaviour policy, same method and start.
        check: The model check.
        start_text: How the start-state distribution was chosen.
        start_warnings: Warnings raised while choosing it.

    Returns:
        The report.

    Raises:
        ValueError: A solver figure is not finite (a solver bug).
    """
    method = zero.method
    solutions = [_solution(model, r, zero, behaviour, start_text) for r in results]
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
        estimator=description,
        dims=_dims(model.grid),
        actions=_actions(model),
        coverage=_coverage(model),
        model_check=_check_info(check, solve.gamma),
        solutions=solutions,
        curve=curve,
        warnings=[*start_warnings, *_data_warnings(model, check, method)],
    )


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


def coverage_warnings(model: FittedModel) -> list[ReportWarning]:
    """What the fitted model's data leave out: unvisited cells, untried pairs, clipped values.

    The report carries these, and the service's model summary shows the same messages.
    """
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
    return out


def _data_warnings(
    model: FittedModel, check: ModelCheck, method: Literal["full", "diagonal"]
) -> list[ReportWarning]:
    out = coverage_warnings(model)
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
