"""Calibration: does Q − ξσQ bound the true Q^π of posterior-sampled MDPs with rate Φ(ξ)?"""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.calibration import exact_q
from core.counts import TransitionCounts
from core.estimate import DirichletTransitions, NormalRewards, fit, sample_mdps
from core.solvers import solve

S, A, GAMMA = 3, 2, 0.9
TRANSITIONS = DirichletTransitions(1.0)
REWARDS = NormalRewards(1.0, 0.0, 10.0)


@pytest.fixture(scope="module")
def data() -> tuple:
    # 150 transitions per pair of a random MDP whose rewards are centred on 0: enough data
    # for the normal reading of σQ, and values of both signs (DUIPI's per-pair variance
    # Σp(1−p)d² is not shift invariant, docs/decisions.md#d9; with centred values the dropped
    # correlations between pairs are what separates it from the full matrix).
    rng = np.random.default_rng(1)
    p_true = rng.dirichlet(np.full(S, 0.7), size=S * A)
    r_true = rng.normal(size=(S * A, S))
    rows = np.repeat(np.arange(S * A), 150)
    nxt = np.array([rng.choice(S, p=p_true[r]) for r in rows])
    counts = TransitionCounts.from_transitions(
        rows // A,
        rows % A,
        nxt,
        r_true[rows, nxt] + rng.normal(size=rows.size),
        np.zeros(rows.size, dtype=bool),
        n_states=S,
        n_actions=A,
    )
    p, r = sample_mdps(counts, TRANSITIONS, REWARDS, np.random.default_rng(2), 4000)
    return fit(counts, TRANSITIONS, REWARDS), p, r


def _coverage(data: tuple, xi: float, method: str) -> float:
    est, p, r = data
    result = solve(est, xi=xi, gamma=GAMMA, method=method)
    return float((exact_q(p, r, result.policy, GAMMA) >= result.q_u.ravel()).mean())


@pytest.mark.parametrize("xi", [0.5, 1.0, 2.0])
def test_full_matrix_bounds_hold_at_the_nominal_rate(data: tuple, xi: float) -> None:
    nominal = 0.5 * math.erfc(-xi / math.sqrt(2.0))
    assert _coverage(data, xi, "full") == pytest.approx(nominal, abs=0.03)


@pytest.mark.parametrize("xi", [0.5, 1.0, 2.0])
def test_duipi_bounds_hold_less_often_than_full_matrix_ones(data: tuple, xi: float) -> None:
    assert _coverage(data, xi, "diagonal") < _coverage(data, xi, "full")
