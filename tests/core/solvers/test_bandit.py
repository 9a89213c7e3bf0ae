"""The bandit of Fig. 2 (left): one state, two arms, the certain-optimal mixing."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from core.counts import TransitionCounts
from core.estimate import DirichletTransitions, NormalRewards, fit
from core.solvers import solve

GAMMA = 0.9
# The paper gives no arm data. Arm 0: 20 pulls averaging 0.9; arm 1: 3 pulls averaging
# 1.3, the better mean with the larger uncertainty, so that certainty costs value.
PULLS = (20, 3)
AVERAGE = (0.9, 1.3)


def _estimate():
    actions = np.repeat([0, 1], PULLS)
    rewards = np.repeat(AVERAGE, PULLS)
    counts = TransitionCounts.from_transitions(
        np.zeros(actions.size, dtype=int),
        actions,
        np.zeros(actions.size, dtype=int),
        rewards,
        np.zeros(actions.size, dtype=bool),
        n_states=1,
        n_actions=2,
    )
    return fit(counts, DirichletTransitions(1.0), NormalRewards(1.0, 0.0, 1.0))


def _posterior() -> tuple[np.ndarray, np.ndarray]:
    """Normal posterior of each arm's mean (σ₀ = 1, prior N(0, 1)); P is a certain loop."""
    n = np.array(PULLS, dtype=float)
    return n * np.array(AVERAGE) / (n + 1.0), 1.0 / (n + 1.0)


def _qu_gap(p0: float, xi: float) -> float:
    """Q_u(arm 0) − Q_u(arm 1) of the policy (p0, 1 − p0), in closed form.

    With a certain self-loop, Q_a = r_a + k πᵀr with k = γ / (1 − γ), so
    Var(Q_a) = σ_a² (1 + 2kπ_a) + k² Σ_b π_b² σ_b².
    """
    mean, var = _posterior()
    pi = np.array([p0, 1.0 - p0])
    k = GAMMA / (1.0 - GAMMA)
    q = mean + k * (pi @ mean)
    sigma = np.sqrt(var * (1.0 + 2.0 * k * pi) + k**2 * (pi**2 @ var))
    qu = q - xi * sigma
    return float(qu[0] - qu[1])


@pytest.mark.parametrize("xi", [2.0, 1.0, 2.0 / 3.0])
def test_certain_optimal_mixing_solves_the_closed_form_indifference(xi: float) -> None:
    result = solve(_estimate(), xi=xi, gamma=GAMMA)
    assert result.converged
    root = brentq(_qu_gap, 0.0, 1.0, args=(xi,), xtol=1e-14)
    assert result.policy[0, 0] == pytest.approx(root, abs=1e-8)
    # Brute force over the mixing probability: the gap changes sign at the same place.
    grid = np.linspace(0.0, 1.0, 20001)
    gaps = np.array([_qu_gap(p, xi) for p in grid])
    crossing = grid[np.flatnonzero(np.diff(np.sign(gaps)))[0]]
    assert result.policy[0, 0] == pytest.approx(crossing, abs=1e-4)
    assert 0.0 < result.policy[0, 0] < 1.0


@pytest.mark.parametrize(("xi", "arm"), [(0.0, 1), (-2.0 / 3.0, 1), (-2.0, 1)])
def test_expectation_and_competition_policies_pull_one_arm(xi: float, arm: int) -> None:
    result = solve(_estimate(), xi=xi, gamma=GAMMA)
    assert result.converged
    np.testing.assert_array_equal(result.policy, np.eye(2)[[arm]])
    assert _qu_gap(float(arm == 0), xi) * (1 if arm == 0 else -1) >= 0


def test_more_certainty_shifts_mass_to_the_well_known_arm() -> None:
    mixes = [solve(_estimate(), xi=xi, gamma=GAMMA).policy[0, 0] for xi in (2 / 3, 1, 2)]
    assert mixes[0] < mixes[1] < mixes[2]
