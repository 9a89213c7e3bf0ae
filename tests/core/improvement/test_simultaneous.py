"""The max-t selection correction and the candidates' ΔV covariance, against independent facts."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest
from scipy.stats import norm

from core import DirichletTransitions, Estimate, NormalRewards, TransitionCounts, fit
from core.improvement._adjoint import improvement_moments, policy_values
from core.improvement._guaranteed import guaranteed_improvements
from core.improvement._simultaneous import (
    ClaimTerms,
    improvement_covariance,
    max_t_xi,
    union_bound_xi,
)
from tests.core.improvement._random_mdp import random_mdp

# The Monte-Carlo error of the max-t quantile with the default draws (~0.003 at K ≤ 14).
_MC = 0.015


@pytest.mark.parametrize("xi", [0.0, 1.0, 2.0])
def test_one_candidate_needs_no_correction(xi):
    assert max_t_xi(xi, np.array([[4.0]])) == xi


@pytest.mark.parametrize("xi", [1.0, 2.0])
@pytest.mark.parametrize("k", [2, 9])
def test_identical_candidates_are_one_candidate(xi, k):
    sd = np.linspace(0.5, 3.0, k)
    assert max_t_xi(xi, np.outer(sd, sd)) == xi


@pytest.mark.parametrize("xi", [1.0, 2.0])
@pytest.mark.parametrize("k", [2, 5, 14])
def test_independent_candidates_give_the_sidak_correction(xi, k):
    sidak = float(norm.ppf(norm.cdf(xi) ** (1.0 / k)))
    assert max_t_xi(xi, np.diag(np.linspace(1.0, 2.0, k) ** 2)) == pytest.approx(sidak, abs=_MC)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("xi", [1.0, 2.0])
def test_the_max_t_correction_lies_between_xi_and_the_union_bound(seed, xi):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 15))
    factor = rng.normal(size=(k, int(rng.integers(1, k + 1))))
    cov = factor @ factor.T + np.diag(rng.random(k) * 0.01)
    c = max_t_xi(xi, cov)
    assert xi <= c <= union_bound_xi(xi, k)
    # Only the correlation matters: the same under a change of units of every ΔV.
    assert max_t_xi(xi, cov * 37.0**2) == pytest.approx(c, abs=1e-9)


def test_the_max_t_correction_matches_a_direct_monte_carlo_of_the_maximum():
    # Equicorrelated ρ = 0.8, K = 6: P(max ≤ c) by an independent draw of 400,000 vectors.
    k, rho, xi = 6, 0.8, 1.0
    cov = np.full((k, k), rho) + (1.0 - rho) * np.eye(k)
    c = max_t_xi(xi, cov)
    rng = np.random.default_rng(123)
    z = np.sqrt(rho) * rng.standard_normal((400_000, 1)) + np.sqrt(1.0 - rho) * (
        rng.standard_normal((400_000, k))
    )
    assert float(np.mean(z.max(axis=1) <= c)) == pytest.approx(norm.cdf(xi), abs=0.004)


def test_the_union_bound_splits_the_error_rate_over_the_candidates():
    assert union_bound_xi(1.0, 1) == 1.0
    np.testing.assert_allclose(norm.sf(union_bound_xi(2.0, 14)) * 14, norm.sf(2.0), rtol=1e-12)


def _model(seed: int) -> tuple[Estimate, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    s, a, n = 6, 3, 400
    counts = TransitionCounts.from_transitions(
        rng.integers(0, s, n),
        rng.integers(0, a, n),
        rng.integers(0, s, n),
        rng.normal(size=n),
        rng.random(n) < 0.05,
        n_states=s,
        n_actions=a,
    )
    est = fit(counts, DirichletTransitions(alpha=0.5), NormalRewards(0.5, 0.0, 2.0))
    return est, rng.dirichlet(np.ones(a), size=s), np.full(s, 1.0 / s)


def _terms(est, policies, d0, gamma):
    s, a = est.n_states, est.n_actions
    return [
        ClaimTerms(
            policy_values(est, p, gamma=gamma, start=d0), np.zeros(s, dtype=bool), np.zeros(s * a)
        )
        for p in policies
    ]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_covariance_of_two_claims_is_the_variance_of_their_difference(seed):
    # Var(ΔV_j − ΔV_k) = Var(V^πj − V^πk): improvement_moments of π_j against "behaviour" π_k.
    est, pi_b, d0 = _model(seed)
    gamma = 0.9
    rng = np.random.default_rng(100 + seed)
    policies = [rng.dirichlet(np.ones(est.n_actions), size=est.n_states) for _ in range(3)]
    old = policy_values(est, pi_b, gamma=gamma, start=d0)
    zero = np.zeros(est.n_pairs)
    cov = improvement_covariance(
        est,
        _terms(est, policies, d0, gamma),
        old,
        gamma=gamma,
        behaviour_visits=None,
        unseen_variance=zero,
    )
    for j, pj in enumerate(policies):
        own = improvement_moments(est, pj, pi_b, gamma=gamma, start=d0)
        assert cov[j, j] == pytest.approx(own.variance, rel=1e-10)
        for k in range(j + 1, 3):
            diff = improvement_moments(est, pj, policies[k], gamma=gamma, start=d0).variance
            assert cov[j, j] + cov[k, k] - 2.0 * cov[j, k] == pytest.approx(diff, rel=1e-8)
    assert np.all(np.linalg.eigvalsh(cov) > -1e-12 * np.abs(cov).max())


def test_the_behaviour_estimate_covariance_matches_monte_carlo_over_action_counts():
    # A known model: only π̂_b is uncertain. Candidate 0 defers in cells 0 and 1 (the true π_b
    # acts there), candidate 1 in cell 2; the claim is V^{acting(π̂_b)} − V^{π̂_b}.
    rng = np.random.default_rng(7)
    s, a, gamma, n = 4, 3, 0.85, 2000
    p = rng.dirichlet(np.ones(s + 1), size=s * a)
    r = rng.normal(size=(s * a, s + 1))
    est = Estimate.from_dense(p, r, np.zeros_like(r), np.zeros(s * a), n_actions=a)
    pi_b = rng.dirichlet(np.ones(a) * 3.0, size=s)
    tables = [rng.dirichlet(np.ones(a), size=s) for _ in range(2)]
    defers = [np.array([True, True, False, False]), np.array([False, False, True, False])]
    d0 = np.full(s, 1.0 / s)

    def acting(table, deferred, behaviour):
        return np.where(deferred[:, None], behaviour, table)

    old = policy_values(est, pi_b, gamma=gamma, start=d0)
    terms = [
        ClaimTerms(
            policy_values(est, acting(t, d, pi_b), gamma=gamma, start=d0), d, np.zeros(s * a)
        )
        for t, d in zip(tables, defers, strict=True)
    ]
    cov = improvement_covariance(
        est,
        terms,
        old,
        gamma=gamma,
        behaviour_visits=np.full(s, float(n)),
        unseen_variance=np.zeros(s * a),
    )
    draws = 3000
    claims = np.empty((draws, 2))
    for i in range(draws):
        hat = np.array([rng.multinomial(n, pi_b[c]) / n for c in range(s)])
        base = policy_values(est, hat, gamma=gamma, start=d0).start_value
        for j, (t, d) in enumerate(zip(tables, defers, strict=True)):
            new = policy_values(est, acting(t, d, hat), gamma=gamma, start=d0).start_value
            claims[i, j] = new - base
    sample = np.cov(claims.T)
    corr = sample[0, 1] / np.sqrt(sample[0, 0] * sample[1, 1])
    model_corr = cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])
    tolerance = 3.0 * np.sqrt(2.0 / (draws - 1)) + 0.02
    np.testing.assert_allclose(np.diag(cov), np.diag(sample), rtol=tolerance)
    assert model_corr == pytest.approx(corr, abs=4.0 * (1.0 - corr**2) / np.sqrt(draws) + 0.02)


def test_the_unseen_mass_part_is_the_product_of_the_exposures():
    est, pi_b, d0 = _model(3)
    gamma = 0.9
    old = policy_values(est, pi_b, gamma=gamma, start=d0)
    rng = np.random.default_rng(9)
    terms = _terms(est, [pi_b, pi_b], d0, gamma)  # no Dirichlet, reward or π̂_b part
    exposures = [rng.normal(size=est.n_pairs) for _ in terms]
    terms = [ClaimTerms(t.new, t.deferred, e) for t, e in zip(terms, exposures, strict=True)]
    var_m = rng.random(est.n_pairs) * 0.01
    cov = improvement_covariance(
        est, terms, old, gamma=gamma, behaviour_visits=None, unseen_variance=var_m
    )
    e0, e1 = exposures
    np.testing.assert_allclose(
        cov, [[e0 @ (var_m * e0), e0 @ (var_m * e1)], [e0 @ (var_m * e1), e1 @ (var_m * e1)]]
    )


@pytest.mark.parametrize("seed", [1, 4])
def test_the_method_s_max_t_xi_is_never_above_the_union_bound_and_spread_never_shrinks_sigma(
    seed,
):
    rng = np.random.default_rng(seed)
    mdp = random_mdp(rng)
    batch = mdp.sample(rng, 20, 30)
    run = partial(guaranteed_improvements, batch, gamma=mdp.gamma, xis=[1.0, 2.0], start=mdp.start)
    union = run(correction="union", spread=False)
    max_t = run(correction="max-t", spread=False)
    spread = run(correction="max-t", spread=True)
    for u, m, w in zip(union, max_t, spread, strict=True):
        k = len(u.candidates)
        assert k >= 2
        assert u.xi_corrected == pytest.approx(union_bound_xi(u.xi, k), rel=1e-12)
        assert u.xi <= m.xi_corrected <= u.xi_corrected
        # Same candidates, same E; the bound moves only through ξ_K and σ.
        for cu, cm, cw in zip(u.candidates, m.candidates, w.candidates, strict=True):
            assert cm.expected == cu.expected == cw.expected
            assert cm.sigma == cu.sigma <= cw.sigma
            assert cm.guaranteed == pytest.approx(cm.expected - m.xi_corrected * cm.sigma)
            assert cw.guaranteed == pytest.approx(cw.expected - w.xi_corrected * cw.sigma)
