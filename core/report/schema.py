"""The report of a solve: what `sigmaq solve` writes and what the HTTP API returns.

The schema (pydantic models, so that it is documented once and appears in the OpenAPI
document):

* :class:`Report` — the resolved spec, the grid as fitted (``dims``, ``actions``), the
  data's coverage, the model check, one :class:`Solution` per ξ, the percentile-performance
  curve (the paper's Fig. 2) and report-wide warnings.
* :class:`Solution` — for one ξ: per cell its bin ``index``, ``bounds``, ``visits``, whether
  it is ``deferred`` to the operators, and per action ``q``, ``sigma_q``, ``q_u = q − ξ·σQ``
  and ``probs = π(a|s)``; the ``summary`` (guaranteed and expected value of the start-state
  distribution for the new policy and the behaviour policy, evaluated the same way); the
  :class:`ImprovementInfo` block (the improvement over today's operation, its guarantee,
  its held-out validation and the verdict); convergence diagnostics; warnings.

Decision: a report always holds a *list* of solutions, one per ξ (one for a single ξ), so a
sweep and a single solve have one schema; ``solutions[i].xi`` says which is which.

Every number is finite; where a figure is undefined the field is ``null``.
:func:`policy_table` renders the policies as CSV, one row per (ξ, cell).
"""

from __future__ import annotations

import csv
import io
import math
from typing import Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
)

from core.errors import SpecError
from core.spec import PipelineSpec
from core.warning_codes import warning_message

__all__ = [
    "REPORT_VERSION",
    "ActionInfo",
    "CellPolicy",
    "CollectMore",
    "Convergence",
    "CoverageInfo",
    "CurvePoint",
    "DimInfo",
    "ImprovementInfo",
    "ModelCheckInfo",
    "PolicyValue",
    "Report",
    "ReportWarning",
    "Solution",
    "Summary",
    "finite",
    "policy_table",
    "report_warning",
]


REPORT_VERSION = 2
"""2: the improvement block, ``deferred`` cells and core.validation's model check (issue 11);
1: ``summary.guaranteed_gain``."""


def finite(x: float | None) -> float | None:
    """``x`` as a float if it is finite, else ``None`` (JSON has no NaN or infinity)."""
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class DimInfo(_Model):
    """One state dimension of the fitted grid."""

    name: str = Field(description="State key (log.state) of the dimension.")
    kind: str = Field(description="uniform, quantile, edges or discrete.")
    edges: list[float] | None = Field(
        default=None, description="Bin edges actually used (binned kinds); null when discrete."
    )
    values: list[float] | None = Field(
        default=None, description="The values, one cell each (discrete); null when binned."
    )
    note: str = Field(description="How the edges or values were obtained (e.g. robust range).")


class ActionInfo(_Model):
    """One action of the model."""

    index: int = Field(description="Action index used in the per-cell arrays.")
    value: float = Field(description="The logged action code, or the bin centre if binned.")
    label: str | None = Field(default=None, description="The log's label for the action.")
    bounds: tuple[float, float] | None = Field(
        default=None, description="(low, high) of the action bin; null for discrete actions."
    )


class CellPolicy(_Model):
    """The policy and its values in one cell; per-action lists follow ``Report.actions``."""

    cell: int = Field(description="Row-major cell id.")
    index: list[int] = Field(description="Bin index per dimension.")
    bounds: list[tuple[float, float]] = Field(
        description="(low, high) per dimension; (v, v) for a discrete value v."
    )
    visits: int = Field(description="Observed transitions from this cell.")
    deferred: bool = Field(
        description=(
            "Whether the policy leaves this cell to the operators: probs are their "
            "distribution estimated from the log (no data, or no supported improvement here)."
        )
    )
    action_visits: list[int] = Field(description="Observed transitions per action.")
    q: list[float] = Field(description="Q(s, a): expected discounted value.")
    sigma_q: list[float] = Field(description="σQ(s, a): its statistical uncertainty.")
    q_u: list[float] = Field(description="Q − ξ·σQ: the value guaranteed at level Φ(ξ).")
    probs: list[float] = Field(description="π(a|s).")
    action: int = Field(description="Suggested action index: highest π, lowest index on ties.")


class PolicyValue(_Model):
    """Value of one policy from the start-state distribution."""

    policy: str = Field(description="'solved', 'expectation-optimal' (ξ = 0) or 'behaviour'.")
    expected: float = Field(description="Expected value d0ᵀV.")
    sigma: float = Field(description="Its statistical σ.")
    guaranteed: float = Field(description="expected − ξ·sigma, at this solution's ξ.")
    method: str = Field(description="Evaluation: 'full' covariance or 'diagonal' (no guarantee).")


class Summary(_Model):
    """Headline figures of one solution."""

    xi: float = Field(description="ξ of this solution.")
    confidence: float = Field(description="Φ(ξ): nominal confidence under the normal reading.")
    start: str = Field(description="The start-state distribution used.")
    evaluation: str = Field(
        description=(
            "How all three policies were evaluated: 'full' (full-matrix covariance, a "
            "guarantee) or 'diagonal' (DUIPI propagation, too small a σ to promise anything)."
        )
    )
    solved: PolicyValue = Field(description="The policy solved for at this ξ.")
    expectation_optimal: PolicyValue | None = Field(
        description="The ξ = 0 certain-optimal policy (null with objective 'improvement')."
    )
    behaviour: PolicyValue = Field(description="The behaviour policy estimated from the log.")


class CollectMore(_Model):
    """A (cell, action) pair where more logged data would raise the guaranteed ΔV most."""

    cell: int = Field(description="Row-major cell id.")
    index: list[int] = Field(description="Bin index per dimension.")
    action: int = Field(description="Action index.")
    share: float = Field(description="The pair's share of Var ΔV, in [0, 1].")


class ImprovementInfo(_Model):
    """The improvement ``ΔV = V^π − V^πb`` over today's operation, and what to do about it.

    ΔV is the start-distribution value of the recommended policy minus the operators'
    (estimated from the log), both from one model, so that their common errors cancel.
    """

    method: str = Field(
        description="Improvement method (solve.improvement.method), or 'certain-optimal'."
    )
    verdict: Literal["deploy", "not-better", "collect-more-data"] = Field(
        description=(
            "'deploy': the guaranteed ΔV is positive and the held-out data do not contradict "
            "it; 'not-better': keep today's operation; 'collect-more-data': a gain is expected "
            "but not guaranteed: log more where collect_more says."
        )
    )
    verdict_reason: str = Field(description="Why, in one or two sentences with the figures.")
    xi: float = Field(description="ξ of this solution.")
    xi_corrected: float = Field(
        description="The ξ the guarantee uses after the selection correction (= xi if none)."
    )
    corrected: bool = Field(
        description=(
            "Whether the guarantee is corrected for choosing the policy on the same data "
            "(SigmaQ's method); reference methods and certain-optimal policies are not."
        )
    )
    expected: float = Field(
        description=(
            "E[ΔV] (reward units, discounted, from the start) of the recommended policy; this "
            "and the next three are 0 when a contradicted claim was rejected and today's "
            "operation kept (the rejected claim's figures are in verdict_reason)."
        )
    )
    sigma: float = Field(description="σ(ΔV), first order, operators' estimation error included.")
    probability: float = Field(description="P(ΔV > 0) = Φ(E/σ) under the normal reading.")
    guaranteed: float = Field(description="The lower bound E[ΔV] − xi_corrected·σ(ΔV).")
    validated: Literal["validated", "not-validated", "contradicted"] = Field(
        description="The model-free check of ΔV on held-out episodes/segments of the log."
    )
    validation: str = Field(
        description="The off-policy estimate of ΔV and its interval on the held-out units."
    )
    deferred_cells: int = Field(description="Cells left to the operators.")
    collect_more: list[CollectMore] = Field(
        description="Where more data would raise the bound most (with 'collect-more-data')."
    )
    confounded_cells: list[int] = Field(
        default_factory=list,
        description=(
            "Row-major cell ids where the operators' action depends on where in the cell the "
            "plant is (a within-cell test of the log): the cell model there is confounded, so "
            "SigmaQ's method leaves these cells to the operators. A bin edge where the "
            "operators switch would let the model describe them."
        ),
    )


class Convergence(_Model):
    """How the solver ended."""

    converged: bool = Field(description="Whether the solver met its tolerance.")
    status: int = Field(description="The solver's status code.")
    message: str = Field(description="The solver's status message.")
    iterations: int = Field(description="Outer iterations.")
    residual: float | None = Field(description="Last residual (null if none).")


class ReportWarning(_Model):
    """Something the reader of the report should know."""

    code: str = Field(
        description=(
            "untried-actions, unvisited, clipped, not-converged, model-check, "
            "no-model-check, diagonal-evaluation, no-gain, contradicted, start "
            "(docs/warnings.md: meaning and remedy of each)"
        )
    )
    message: str = Field(description="What and where, in words, then 'What to do: ...'.")


def report_warning(code: str, detail: str) -> ReportWarning:
    """A report warning whose message is ``detail`` followed by the code's remedy.

    Raises:
        KeyError: ``code`` is not in :data:`core.warning_codes.WARNING_CODES`.
    """
    return ReportWarning(code=code, message=warning_message(code, detail))


class Solution(_Model):
    """The recommended policy for one ξ."""

    xi: float = Field(description="ξ of this solution.")
    confidence: float = Field(description="Φ(ξ).")
    cells: list[CellPolicy] = Field(description="One entry per cell, in cell-id order.")
    summary: Summary = Field(description="Headline figures.")
    improvement: ImprovementInfo = Field(description="Improvement over today's operation.")
    convergence: Convergence = Field(description="Solver diagnostics.")
    warnings: list[ReportWarning] = Field(description="Warnings about this solution.")


class CurvePoint(_Model):
    """One point of the percentile-performance curve (paper Fig. 2)."""

    xi: float = Field(description="ξ.")
    confidence: float = Field(description="Φ(ξ).")
    guaranteed: float = Field(description="Guaranteed start value of the ξ-policy.")
    expected: float = Field(description="Its expected start value.")
    sigma: float = Field(description="Its σ.")


class CoverageInfo(_Model):
    """How well the log covers the grid."""

    rows: int = Field(description="Rows read from the log.")
    transitions: int = Field(description="Transitions counted (fitted episodes).")
    dropped_rows: int = Field(description="Rows without a transition (dropped by rule).")
    episodes: int = Field(description="Episodes in the log.")
    held_out_episodes: int = Field(description="Episodes left out of the fit for the check.")
    cells: int = Field(description="Cells of the grid.")
    visited_cells: int = Field(description="Cells with at least one transition.")
    pairs_untried: int = Field(description="(cell, action) pairs never tried in visited cells.")
    unvisited_neighbours: int = Field(description="Unvisited cells adjacent to visited ones.")
    clipped: dict[str, int] = Field(description="State values outside the edges, per dimension.")
    clipped_rows: int = Field(description="Rows with at least one clipped state value.")
    clipped_successors: int = Field(description="Transitions with a clipped successor value.")
    clipped_actions: int = Field(description="Continuous actions outside the action bins.")


class ModelCheckInfo(_Model):
    """Model check: the behaviour policy's held-out truncated returns against the model.

    core.validation.check_model: the model's finite-horizon prediction for the same starts
    and horizons; no allowance, so a reward offset cannot hide a misfit.
    """

    applicable: bool = Field(description="Whether there were at least two held-out units.")
    passed: bool | None = Field(description="Null when not applicable.")
    sample: str = Field(description="'held-out' (the units were left out of the fit).")
    episodes: int = Field(description="Held-out episodes or segments compared.")
    observed_mean: float | None = Field(description="Mean observed truncated discounted return.")
    observed_se: float | None = Field(description="Standard error of the mean residual.")
    predicted: float | None = Field(description="The model's mean prediction.")
    predicted_sigma: float | None = Field(description="Its statistical σ.")
    z: float | None = Field(description="(observed − predicted) / sqrt(σ² + se²).")
    z_critical: float = Field(description="The test passes when |z| ≤ this.")
    gamma: float = Field(description="Discount used.")
    description: str = Field(description="The test and its outcome in words.")


class Report(_Model):
    """A SigmaQ policy report (the same object over the CLI and the HTTP API)."""

    version: int = Field(
        default=REPORT_VERSION,
        description="Report schema version (2: improvement block; 1 had guaranteed_gain).",
    )
    spec: PipelineSpec = Field(description="The specification as resolved (defaults filled).")
    estimator: str = Field(description="The estimator in words.")
    dims: list[DimInfo] = Field(description="The grid's dimensions, in cell-index order.")
    actions: list[ActionInfo] = Field(description="The actions, in index order.")
    coverage: CoverageInfo = Field(description="The log's coverage of the grid.")
    model_check: ModelCheckInfo = Field(description="Does the model reproduce the log?")
    solutions: list[Solution] = Field(description="One solution per ξ, in the order given.")
    curve: list[CurvePoint] = Field(description="Percentile performance per ξ (Fig. 2).")
    warnings: list[ReportWarning] = Field(description="Warnings about data and model.")

    def solution(self, xi: float | None = None) -> Solution:
        """The solution for ``xi``; with ``None`` the only one.

        Raises:
            SpecError: ``xi`` is not in the report, or ``None`` with several solutions.
        """
        if xi is None:
            if len(self.solutions) == 1:
                return self.solutions[0]
            msg = f"the report holds several ξ {[s.xi for s in self.solutions]!r}; choose one"
            raise SpecError(msg)
        for s in self.solutions:
            if s.xi == xi:
                return s
        msg = (
            f"the report has no solution for ξ = {xi!r}; it has {[s.xi for s in self.solutions]!r}"
        )
        raise SpecError(msg)


def policy_table(report: Report) -> str:
    """The policies as CSV text, one row per (ξ, cell).

    Columns: ``xi``, ``cell``, per dimension ``<name>.index``, ``<name>.low``,
    ``<name>.high``, ``visits``, ``deferred`` (1: left to the operators, whose estimated
    distribution the ``p`` columns then hold), per action ``p[<value>]`` and ``q_u[<value>]``,
    ``action`` (the suggested action's index, as in the JSON table), ``action_value`` (its
    logged value) and ``action_q_u``.
    """
    names = [d.name for d in report.dims]
    labels = [_action_label(a) for a in report.actions]
    header = ["xi", "cell"]
    for n in names:
        header += [f"{n}.index", f"{n}.low", f"{n}.high"]
    header += ["visits", "deferred", *(f"p[{x}]" for x in labels), *(f"q_u[{x}]" for x in labels)]
    header += ["action", "action_value", "action_q_u"]
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    for sol in report.solutions:
        for c in sol.cells:
            row: list[object] = [repr(sol.xi), c.cell]
            for i, (lo, hi) in zip(c.index, c.bounds, strict=True):
                row += [i, repr(lo), repr(hi)]
            row += [c.visits, int(c.deferred), *map(repr, c.probs), *map(repr, c.q_u)]
            row += [c.action, labels[c.action], repr(c.q_u[c.action])]
            writer.writerow(row)
    return out.getvalue()


def _action_label(a: ActionInfo) -> str:
    return a.label if a.label is not None else f"{a.value:g}"
