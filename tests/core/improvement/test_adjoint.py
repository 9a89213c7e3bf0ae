"""The adjoint first-order moments against the full-matrix evaluation and Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

from core import (
    DirichletTransitions,
    Estimate,
    MeanRewards,
    NormalRewards,
    TransitionCounts,
    evaluate,
    fit,
    sample_mdps,
)
from core.improvement._adjoint import improvement_moments, policy_values, start_variance


def _random_counts(rng: np.random.Generator, s: int, a: int, n: int, terminal: float):
    state = rng.integers(0, s, n)
    action = rng.integers(0, a, n)
    succ = rng.integers(0, s, n)
    reward = rng.normal(size=n) + 0.3 * succ
    term = rng.random(n) < terminal
    return TransitionCounts.from_transitions(
        state, action, succ, reward, term, n_states=s, n_actions=a
    )


def _dense_value(p: np.ndarray, r: np.ndarray, pi: np.ndarray, gamma: float, d0: np.ndarray):
    """``d0ᵀ V^π`` of a dense MDP by numpy (``p``, ``r``: (S*A, S+1), terminal last)."""
    s, a = pi.shape
    p_pi = np.einsum("sa,sak->sk", pi, p.reshape(s, a, s + 1))[:, :s]
    r_pi = np.einsum("sa,sa->s", pi, (p * r).sum(axis=1).reshape(s, a))
    return float(d0 @ np.linalg.solve(np.eye(s) - gamma * p_pi, r_pi))


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("terminal", [0.0, 0.15])
@pytest.mark.parametrize("rewards", [MeanRewards(), NormalRewards(0.5, 0.0, 2.0)])
def test_start_variance_equals_the_full_matrix_start_sigma(alpha, terminal, rewards):
    rng = np.random.default_rng(7)
    counts = _random_counts(rng, 14, 3, 300, terminal)
    est = fit(counts, DirichletTransitions(alpha), rewards)
    pi = rng.dirichlet(np.ones(3), size=14)
    d0 = rng.dirichlet(np.ones(14))
    reference = evaluate(est, pi, gamma=0.93, method="full", start=d0)
    expected, variance = start_variance(est, pi, gamma=0.93, start=d0)
    assert expected == pytest.approx(reference.start_expected, rel=1e-10)
    assert variance == pytest.approx(reference.start_sigma**2, rel=1e-10)


def test_the_iterative_solve_of_large_grids_matches_the_direct_one(monkeypatch):
    rng = np.random.default_rng(3)
    counts = _random_counts(rng, 30, 2, 500, 0.05)
    est = fit(counts, DirichletTransitions(0.2), MeanRewards())
    pi = rng.dirichlet(np.ones(2), size=30)
    d0 = rng.dirichlet(np.ones(30))
    direct = start_variance(est, pi, gamma=0.95, start=d0)
    monkeypatch.setattr("core.improvement._linear._DIRECT_MAX_STATES", 10)
    monkeypatch.setattr("core.improvement._linear._DENSE_MAX_STATES", 10)
    iterated = start_variance(est, pi, gamma=0.95, start=d0)
    assert iterated == pytest.approx(direct, rel=1e-9)


def test_the_improvement_of_the_behaviour_over_itself_is_exactly_zero():
    rng = np.random.default_rng(11)
    counts = _random_counts(rng, 10, 3, 200, 0.1)
    est = fit(counts, DirichletTransitions(1.0), MeanRewards())
    pi_b = rng.dirichlet(np.ones(3), size=10)
    d0 = rng.dirichlet(np.ones(10))
    visits = rng.integers(1, 50, 10).astype(float)
    mom = improvement_moments(
        est,
        pi_b,
        pi_b,
        gamma=0.9,
        start=d0,
        behaviour_visits=visits,
        deferred=np.ones(10, dtype=bool),
    )
    assert mom.expected == 0.0
    assert mom.variance == 0.0
    assert not mom.pair_variance.any()


def test_the_improvement_variance_matches_monte_carlo_over_posterior_mdps():
    rng = np.random.default_rng(5)
    s, a, gamma = 5, 2, 0.9
    # A well-sampled MDP (~1,500 transitions per pair), where the linearisation is accurate.
    true_p = rng.dirichlet(np.ones(s + 1) * 2.0, size=s * a)
    n = 15_000
    state = rng.integers(0, s, n)
    action = rng.integers(0, a, n)
    rows = state * a + action
    succ = np.array([rng.choice(s + 1, p=true_p[r]) for r in rows])
    reward = 0.5 * np.minimum(succ, s - 1) + rng.normal(size=n)
    counts = TransitionCounts.from_transitions(
        state, action, np.minimum(succ, s - 1), reward, succ == s, n_states=s, n_actions=a
    )
    transitions, rewards = DirichletTransitions(0.5), MeanRewards()
    est = fit(counts, transitions, rewards)
    pi = rng.dirichlet(np.ones(a), size=s)
    pi_b = rng.dirichlet(np.ones(a), size=s)
    d0 = np.full(s, 1.0 / s)
    mom = improvement_moments(est, pi, pi_b, gamma=gamma, start=d0)
    draws = 4000
    p_draws, r_draws = sample_mdps(counts, transitions, rewards, rng, draws)
    delta = np.array(
        [
            _dense_value(p_draws[k], r_draws[k], pi, gamma, d0)
            - _dense_value(p_draws[k], r_draws[k], pi_b, gamma, d0)
            for k in range(draws)
        ]
    )
    # Sampling error of a variance from K draws: relative s.e. √(2/(K−1)) ≈ 2.2 %.
    tolerance = 3.0 * np.sqrt(2.0 / (draws - 1)) + 0.02
    assert mom.variance == pytest.approx(delta.var(ddof=1), rel=tolerance)
    assert mom.expected == pytest.approx(delta.mean(), abs=4.0 * delta.std() / np.sqrt(draws))
    # The correlation of the two values is what makes σ(ΔV) small.
    _, var_new = start_variance(est, pi, gamma=gamma, start=d0)
    assert mom.variance < var_new


def test_the_behaviour_estimate_term_matches_monte_carlo_over_multinomial_action_counts():
    rng = np.random.default_rng(2)
    s, a, gamma = 4, 3, 0.85
    p = rng.dirichlet(np.ones(s + 1), size=s * a)
    r = rng.normal(size=(s * a, s + 1))
    # A known model (cov_scale 0, no reward noise): only π̂_b is uncertain.
    est = Estimate.from_dense(p, r, np.zeros_like(r), np.zeros(s * a), n_actions=a)
    pi_b = rng.dirichlet(np.ones(a) * 3.0, size=s)
    pi = rng.dirichlet(np.ones(a), size=s)
    d0 = np.full(s, 1.0 / s)
    n_cell = np.full(s, 2000.0)
    mom = improvement_moments(est, pi, pi_b, gamma=gamma, start=d0, behaviour_visits=n_cell)
    draws = 3000
    values = np.empty(draws)
    for k in range(draws):
        hat = np.array([rng.multinomial(2000, pi_b[i]) / 2000.0 for i in range(s)])
        values[k] = _dense_value(p, r, pi, gamma, d0) - _dense_value(p, r, hat, gamma, d0)
    tolerance = 3.0 * np.sqrt(2.0 / (draws - 1)) + 0.02
    assert mom.variance == pytest.approx(values.var(ddof=1), rel=tolerance)
    assert mom.behaviour_variance.sum() == pytest.approx(mom.variance)


def test_the_occupancy_sums_to_the_discounted_horizon_without_termination():
    rng = np.random.default_rng(4)
    counts = _random_counts(rng, 8, 2, 200, 0.0)
    est = fit(counts, DirichletTransitions(0.0), MeanRewards())
    pi = rng.dirichlet(np.ones(2), size=8)
    values = policy_values(est, pi, gamma=0.8, start=np.full(8, 1 / 8))
    assert values.occupancy.sum() == pytest.approx(1.0 / (1.0 - 0.8), rel=1e-12)
