import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from core import DirichletTransitions, NormalRewards, evaluate, fit, sample_mdps
from core.validation import logged_values, predict, segment, value_sequence
from tests.core.solvers._mdps import from_counts
from tests.core.validation._toy import random_mdp, random_policy, simulate

GAMMA = 0.9


def _counts_mdp(alpha: float):
    rng = np.random.default_rng(3)
    s, a = 6, 2
    counts = rng.integers(0, 4, size=(s * a, s + 1)).astype(float)
    counts[:, -1] = rng.integers(0, 2, size=s * a)
    mean = rng.normal(size=counts.shape)
    var = rng.uniform(0.1, 0.5, size=counts.shape)
    return from_counts(counts, mean, var, n_actions=a, alpha=alpha), rng


@pytest.mark.parametrize("alpha", [0.0, 0.7])
def test_long_horizon_equals_the_full_matrix_evaluation(alpha):
    # T → ∞: the finite-horizon occupancy sum becomes the adjoint of the full-matrix σ
    # (W-based, appendix eqs. 41–42), also with the sparse-plus-rank-one prior part.
    mdp, rng = _counts_mdp(alpha)
    s = mdp.n_states
    pi = random_policy(rng, s, mdp.n_actions)
    d0 = rng.dirichlet(np.ones(s))
    horizon = math.ceil(math.log(1e-17) / math.log(GAMMA))
    pred = predict(mdp.estimate, [pi], GAMMA, np.arange(s), np.full(s, horizon), weights=d0)
    ev = evaluate(mdp.estimate, pi, gamma=GAMMA, method="full", start=d0)
    assert_allclose(pred.mean, ev.start_expected, rtol=1e-10, atol=1e-12)
    assert_allclose(pred.sigma, ev.start_sigma, rtol=1e-10)
    assert_allclose(pred.per_start, ev.v, rtol=1e-10, atol=1e-12)


def test_truncated_values_equal_plain_dynamic_programming():
    rng = np.random.default_rng(0)
    mdp = random_mdp(rng, 7, 3)
    pi = random_policy(rng, 7, 3)
    seq = value_sequence(mdp.estimate(), pi, GAMMA, 12)
    for h in (0, 1, 5, 12):
        assert_allclose(seq[h, :7], mdp.truncated_values(pi, GAMMA, h), atol=1e-12)
    q, v = logged_values(mdp.estimate(), pi, GAMMA, [2, 4], [1, 0], [1, 6])
    assert_allclose(v, [mdp.truncated_values(pi, GAMMA, 1)[2], seq[6, 4]], atol=1e-12)
    v5 = np.append(mdp.truncated_values(pi, GAMMA, 5), 0.0)
    assert_allclose(q[1], mdp.p[4 * 3] @ (mdp.r[4 * 3] + GAMMA * v5), atol=1e-12)
    assert_allclose(q[0], mdp.p[2 * 3 + 1] @ mdp.r[2 * 3 + 1], atol=1e-12)


def test_prediction_matches_monte_carlo_rollouts_of_the_true_mdp():
    rng = np.random.default_rng(1)
    mdp = random_mdp(rng, 5, 2, terminal=0.03)
    pi = random_policy(rng, 5, 2)
    starts = rng.integers(0, 5, size=20_000)
    batch = simulate(mdp, pi, starts, 15, rng, noise=0.5)
    units = segment(batch, 15)
    assert units.n_units == starts.size
    returns = units.returns(GAMMA)
    pred = predict(mdp.estimate(), [pi], GAMMA, units.start, units.horizon)
    se = returns.std(ddof=1) / math.sqrt(returns.size)
    assert abs(returns.mean() - pred.mean) < 4 * se
    assert pred.sigma == 0.0  # the exact model has no parameter uncertainty


def _posterior_truncated(p, r, pis, coefs, gamma, starts, horizons):
    """Per posterior draw, Σ_j a_j mean_e V_{h_e}(s_e) by dense DP over all draws at once."""
    n_draws, rows, cols = p.shape
    s = cols - 1
    a = rows // s
    total = np.zeros(n_draws)
    for pi, coef in zip(pis, coefs, strict=True):
        v = np.zeros((n_draws, cols))
        out = np.zeros(n_draws)
        for h in range(horizons.max() + 1):
            hit = horizons == h
            out += v[:, starts[hit]].sum(axis=1)
            q = (p * (r + gamma * v[:, None, :])).sum(axis=2).reshape(n_draws, s, a)
            v = np.concatenate([(pi[None] * q).sum(axis=2), np.zeros((n_draws, 1))], axis=1)
        total += coef * out / starts.size
    return total


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_sigma_matches_monte_carlo_over_posterior_draws(alpha):
    rng = np.random.default_rng(5)
    mdp = random_mdp(rng, 4, 2, terminal=0.05)
    pi_b = np.full((4, 2), 0.5)
    batch = simulate(mdp, pi_b, rng.integers(0, 4, size=300), 20, rng, noise=1.0)
    counts = batch.counts()
    transitions, rewards = DirichletTransitions(alpha), NormalRewards(1.0, 0.0, 3.0)
    estimate = fit(counts, transitions, rewards)
    pi = random_policy(rng, 4, 2)
    starts = np.array([0, 1, 1, 3, 2])
    horizons = np.array([3, 10, 25, 7, 18])
    p, r = sample_mdps(counts, transitions, rewards, np.random.default_rng(6), 8000)
    for pis, coefs in (([pi], [1.0]), ([pi, pi_b], [1.0, -1.0])):
        pred = predict(estimate, pis, GAMMA, starts, horizons, coefficients=coefs)
        draws = _posterior_truncated(p, r, pis, coefs, GAMMA, starts, horizons)
        # First order: with ~ 6000 transitions the posterior is close to normal; the MC
        # standard deviation of 8000 draws is itself uncertain by ~ 1 %.
        assert_allclose(pred.sigma, draws.std(), rtol=0.05)
        assert abs(pred.mean - draws.mean()) < 0.1 * draws.std() + 4 * draws.std() / 90
