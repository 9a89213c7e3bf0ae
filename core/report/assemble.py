"""Report assembly: from solver results and the fitted model to the :class:`Report` fields.

Every figure and warning a report shows is worded here, so "change the report" is this module
(and :mod:`core.report.schema` for its fields).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

from core.grid import Grid
from core.report.schema import (
    ActionInfo,
    CellPolicy,
    CollectMore,
    Convergence,
    CoverageInfo,
    CurvePoint,
    DimInfo,
    ImprovementInfo,
    ModelCheckInfo,
    PolicyValue,
    Report,
    ReportWarning,
    Solution,
    Summary,
    finite,
    report_warning,
)
from core.report.verdict import verdict
from core.solvers import Evaluation, SolveResult
from core.spec import PipelineSpec, SolveSpec
from core.validation import ModelCheck

if TYPE_CHECKING:
    from core.fitted import FittedModel
    from core.improvement_stage import Outcome, Stage

__all__ = ["Solved", "assemble_report", "coverage_warnings"]


@dataclass(frozen=True, eq=False)
class Solved:
    """One ξ's policy with its values, whichever objective chose it.

    Attributes:
        xi: ξ.
        policy: Shape ``(S, A)``.
        q: Shape ``(S, A)``; Q (the solver's, or the evaluation's).
        sigma_q: Shape ``(S, A)``.
        q_u: Shape ``(S, A)``; ``q − ξ σQ``.
        evaluation: The evaluation of ``policy`` held fixed.
        converged: Whether the solver met its tolerance (True without a solver).
        status: The solver's status code (0 without a solver).
        message: The solver's status message, or how the policy was chosen.
        nit: Outer iterations (0 without a solver).
        residual: Last residual, None without iterations.
    """

    xi: float
    policy: NDArray[np.float64]
    q: NDArray[np.float64]
    sigma_q: NDArray[np.float64]
    q_u: NDArray[np.float64]
    evaluation: Evaluation
    converged: bool
    status: int
    message: str
    nit: int
    residual: float | None

    @classmethod
    def from_result(cls, r: SolveResult) -> Solved:
        """A certain-optimal solve's result."""
        residual = finite(float(r.residuals[-1])) if r.nit else None
        return cls(
            r.xi, r.policy, r.q, r.sigma_q, r.q_u, r.evaluation,
            r.converged, r.status, r.message, r.nit, residual,
        )  # fmt: skip

    @classmethod
    def from_evaluation(
        cls, xi: float, policy: NDArray[np.float64], ev: Evaluation, method: str
    ) -> Solved:
        """A policy chosen by an improvement method, with its evaluation's Q and σQ."""
        message = f"chosen by the improvement method {method!r}, evaluated exactly ({ev.method})"
        return cls(
            xi, policy, ev.q, ev.sigma_q, ev.q - xi * ev.sigma_q, ev,
            True, 0, message, 0, finite(ev.residual),
        )  # fmt: skip


_EXAMPLES = 5
"""How many example cells a warning names."""

_MASS = 1e-9
"""π(a|s) above this counts as the policy using the action (below it is solver rounding)."""


def assemble_report(
    model: FittedModel,
    solve: SolveSpec,
    *,
    description: str,
    solved: list[Solved],
    zero: Evaluation | None,
    behaviour: Evaluation,
    stage: Stage,
    start_text: str,
    start_warnings: list[ReportWarning],
) -> Report:
    """The report of a fitted model's solves.

    Args:
        model: The fitted model.
        solve: The solve spec the results were computed with.
        description: The estimator's description (:attr:`core.estimate.Estimate.description`).
        solved: One policy per ξ of ``solve``, in its order.
        zero: The evaluation of the ξ = 0 certain-optimal policy (None with objective
            "improvement").
        behaviour: The evaluation of the behaviour policy, same method and start.
        stage: The improvement stage (claims, validations, model check), one outcome per ξ.
        start_text: How the start-state distribution was chosen.
        start_warnings: Warnings raised while choosing it.

    Returns:
        The report.

    Raises:
        ValueError: A solver figure is not finite (a solver bug).
    """
    method = behaviour.method
    check = stage.model_check
    solutions = [
        _solution(model, r, o, zero, behaviour, start_text, stage.method)
        for r, o in zip(solved, stage.outcomes, strict=True)
    ]
    curve = [
        CurvePoint(
            xi=r.xi,
            confidence=float(ndtr(r.xi)),
            guaranteed=_f(r.evaluation.start_guaranteed(r.xi)),
            expected=_f(r.evaluation.start_expected),
            sigma=_f(r.evaluation.start_sigma),
        )
        for r in solved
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


def _improvement(model: FittedModel, outcome: Outcome, method: str) -> ImprovementInfo:
    c = outcome.choice
    word, reason, status, text = verdict(outcome)
    more = [
        CollectMore(cell=s, index=list(model.grid.cell_index(s)), action=a, share=_f(share))
        for s, a, share in c.collect_more
    ]
    # The figures describe what is recommended. A claim the held-out data contradict is
    # rejected and every cell handed back to the operators: ΔV = 0 exactly, and the rejected
    # claim's figures stay only in the reason, named as such.
    rejected = status == "contradicted" and bool(c.deferred.all())
    if c.confounded:
        held = np.asarray(c.confounded, dtype=np.int64)
        reason += (
            f" {held.size} cells are left to the operators because their action there depends "
            "on where in the cell the plant is, which the grid does not show; a bin edge where "
            f"the operators switch (cells {_examples(model, held)}) would let the model "
            "describe them."
        )
    return ImprovementInfo(
        method=method,
        verdict=word,
        verdict_reason=reason,
        xi=c.xi,
        xi_corrected=_f(c.xi_corrected),
        corrected=c.corrected,
        expected=0.0 if rejected else _f(c.expected),
        sigma=0.0 if rejected else _f(c.sigma),
        probability=0.0 if rejected else _f(c.probability),
        guaranteed=0.0 if rejected else _f(c.guaranteed),
        validated=status,
        validation=text,
        deferred_cells=int(c.deferred.sum()),
        collect_more=more if word == "collect-more-data" else [],
        confounded_cells=list(c.confounded),
    )


def _solution(
    model: FittedModel,
    r: Solved,
    outcome: Outcome,
    zero: Evaluation | None,
    behaviour: Evaluation,
    start_text: str,
    method: str,
) -> Solution:
    grid, cov = model.grid, model.coverage
    pi = np.asarray(r.policy)
    best = np.argmax(pi, axis=1)
    deferred = outcome.choice.deferred
    improvement = _improvement(model, outcome, method)
    cells = [
        CellPolicy(
            cell=s,
            index=list(grid.cell_index(s)),
            bounds=grid.bounds(s),
            visits=int(cov.cell_visits[s]),
            deferred=bool(deferred[s]),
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
        confidence=float(ndtr(r.xi)),
        start=start_text,
        evaluation=r.evaluation.method,
        solved=solved,
        expectation_optimal=None if zero is None else _value("expectation-optimal", zero, r.xi),
        behaviour=base,
    )
    warnings = []
    untried = np.flatnonzero(((pi > _MASS) & cov.untried).any(axis=1))
    if untried.size:
        warnings.append(
            report_warning(
                "untried-actions",
                f"in {untried.size} visited cell(s) the policy uses an action never tried "
                "there (its value rests on the prior only), e.g. cells "
                + _examples(model, untried),
            )
        )
    if not r.converged:
        warnings.append(
            report_warning(
                "not-converged", f"the solver did not converge at ξ = {r.xi:g}: {r.message}"
            )
        )
    if improvement.verdict != "deploy":
        found = f"at ξ = {r.xi:g}: {improvement.verdict_reason}"
        warnings.append(
            report_warning("contradicted", found)
            if improvement.validated == "contradicted"
            else report_warning("no-gain", found)
        )
    return Solution(
        xi=r.xi,
        confidence=float(ndtr(r.xi)),
        cells=cells,
        summary=summary,
        improvement=improvement,
        convergence=Convergence(
            converged=r.converged,
            status=r.status,
            message=r.message,
            iterations=r.nit,
            residual=r.residual,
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
        episodes=check.units,
        observed_mean=finite(check.observed_mean),
        observed_se=finite(check.residual_se),
        predicted=finite(check.predicted_mean),
        predicted_sigma=finite(check.predicted_sigma),
        z=finite(check.z),
        z_critical=check.z_critical,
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
            report_warning(
                "unvisited",
                f"{unvisited} of {model.grid.n_cells} cells have no data and "
                f"{int(cov.untried.sum())} (cell, action) pairs were never tried in visited "
                f"cells; {cov.unvisited_neighbours.size} unvisited cells border the data",
            )
        )
    if t.clipped_rows or t.clipped_successors or t.clipped_actions:
        per_dim = ", ".join(
            f"{d.name}: {int(n)}" for d, n in zip(model.grid.dims, t.clipped, strict=True) if n
        )
        out.append(
            report_warning(
                "clipped",
                f"{t.clipped_rows} row(s) had state values outside the grid and were "
                f"clipped to the border cells ({per_dim or 'none'}); "
                f"{t.clipped_successors} successor(s) and {t.clipped_actions} action(s) "
                "were clipped",
            )
        )
    return out


def _data_warnings(
    model: FittedModel, check: ModelCheck, method: Literal["full", "diagonal"]
) -> list[ReportWarning]:
    out = coverage_warnings(model)
    if not check.applicable:
        out.append(report_warning("no-model-check", "model check " + check.description))
    elif not check.passed:
        out.append(report_warning("model-check", check.description))
    if method == "diagonal":
        out.append(
            report_warning(
                "diagonal-evaluation",
                "the policies were evaluated with diagonal propagation (the grid is too "
                "large for the full covariance): σ ignores correlations and is too small "
                "to guarantee anything",
            )
        )
    return out
