"""Cells the data supports for no action: DUIPI at ξ ≠ 0 keeps them deterministic.

Regression for a suspected cause of DUIPI's non-convergence on sparse data: in such a cell
every action is allowed and identical, and under eq. 30 mixing them lowers σV. The check
below shows that the lower σV does not create mixed states: the identical actions have
bitwise equal Q_u whatever π is, so the fixed-point condition holds on the lowest-index
action and the greedy tie rule keeps it.
"""

from __future__ import annotations

import numpy as np
import pytest

from core.counts import TransitionCounts
from core.estimate import DirichletTransitions, NormalRewards, fit
from core.solvers import evaluate, solve


def _estimate():
    # State 2 is reached (from states 0 and 1) but never left in the data.
    s = np.array([0, 0, 0, 1, 1, 1, 0, 1])
    a = np.array([0, 1, 0, 0, 1, 1, 1, 0])
    ns = np.array([1, 2, 0, 2, 0, 1, 2, 0])
    r = np.array([1.0, 0.5, 0.2, 0.0, 1.0, 0.3, 0.7, 0.1])
    counts = TransitionCounts.from_transitions(
        s, a, ns, r, np.zeros(s.size, dtype=bool), n_states=3, n_actions=3
    )
    return fit(counts, DirichletTransitions(0.0), NormalRewards(0.3, 0.0, 1.0))


def test_the_reproduction_has_one_cell_without_any_supported_action() -> None:
    supported = np.asarray(_estimate().supported).reshape(3, 3)
    np.testing.assert_array_equal(supported.any(axis=1), [True, True, False])


def test_under_eq_30_mixing_identical_actions_lowers_sigma_v() -> None:
    est = _estimate()
    lowest = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    mixed = lowest.copy()
    mixed[2] = 1.0 / 3.0
    one = evaluate(est, lowest, gamma=0.9, method="diagonal")
    spread = evaluate(est, mixed, gamma=0.9, method="diagonal")
    assert spread.sigma_v[2] < one.sigma_v[2]


@pytest.mark.parametrize("xi", [-1.0, 1.0, 2.0])
def test_duipi_plays_the_lowest_action_in_an_unsupported_cell(xi: float) -> None:
    result = solve(_estimate(), xi=xi, gamma=0.9, method="diagonal")
    assert result.converged
    np.testing.assert_array_equal(result.policy[2], [1.0, 0.0, 0.0])
    # The three actions are the same self-loop, so their Q_u agree exactly.
    assert np.ptp(result.q_u[2]) == 0.0
