"""Serving a solved policy: look plant states up in a report's solution.

:class:`PolicyLookup` turns one solution of a :class:`~core.report.Report` into arrays once, so
that many ``act`` queries never walk the report's cells again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.errors import SpecError
from core.grid import Grid
from core.report import Report

__all__ = ["PolicyLookup", "Suggestion", "act"]


@dataclass(frozen=True)
class Suggestion:
    """What the policy suggests in one looked-up state.

    Attributes:
        cell: The state's grid cell (row-major id).
        index: Its bin index per dimension, length ``d``.
        clipped: Whether a value lay outside the grid (clipped to the border).
        probs: π(a|cell) per action, length ``A``.
        action: The suggested action index: highest π, lowest index on ties.
        action_value: The suggested action's logged code (or bin centre).
        q: Q(cell, a) per action, length ``A``.
        sigma_q: σQ(cell, a) per action, length ``A``.
        q_u: Q − ξσQ per action, length ``A``.
    """

    cell: int
    index: tuple[int, ...]
    clipped: bool
    probs: list[float]
    action: int
    action_value: float
    q: list[float]
    sigma_q: list[float]
    q_u: list[float]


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

    def lookup(self, states: ArrayLike) -> list[Suggestion]:
        """Look states up: one :class:`Suggestion` per state, in order.

        Raises:
            SpecError: Bad states (shape or values the grid rejects).
        """
        x = np.asarray(states, dtype=np.float64)
        if x.ndim == 1:
            x = x.reshape(1, -1)
        cells, clipped = self.grid.locate(x)
        return [
            Suggestion(
                cell=int(c),
                index=tuple(self.grid.cell_index(int(c))),
                clipped=bool(clipped[i]),
                probs=self.probs[c].tolist(),
                action=int(self.best[c]),
                action_value=self.action_values[int(self.best[c])],
                q=self.q[c].tolist(),
                sigma_q=self.sigma_q[c].tolist(),
                q_u=self.q_u[c].tolist(),
            )
            for i, c in enumerate(cells.tolist())
        ]


def act(
    report: Report, grid: Grid, states: ArrayLike, *, xi: float | None = None
) -> list[Suggestion]:
    """Look states up in a report's policy.

    Args:
        report: A report of a model fitted on ``grid``.
        grid: The grid.
        states: Shape ``(n, d)`` (or ``(d,)`` for one state), one value per grid dimension
            in the grid's order.
        xi: Which solution of the report (required when it holds several).

    Returns:
        One :class:`Suggestion` per state, in order.

    Raises:
        SpecError: Bad states, or ``xi`` not in the report.
    """
    return PolicyLookup.from_report(report, grid, xi=xi).lookup(states)


# --- helpers ------------------------------------------------------------------------------
