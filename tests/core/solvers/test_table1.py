"""Paper section 8.1, Table 1: certain-optimal policies of the two-state MDP for each ξ."""

from __future__ import annotations

import numpy as np
import pytest

from core.solvers import evaluate, solve
from tests.core.solvers import literal_algorithm1 as literal
from tests.core.solvers._paper import GAMMA, TABLE_1, table1_dense, table1_estimate

# Table 1's performance column is the value of state 1, so state 1 is the start state;
# it ranks self-consistent policies where several exist (ξ ≤ −3, docs/decisions.md#d4).
STATE_1 = np.array([1.0, 0.0])


def _performance(result) -> float:
    return (1.0 - GAMMA) * float(result.policy[0] @ result.q_u[0])


def test_the_dense_reference_matches_the_fitted_estimate() -> None:
    p, r, var_r, cov_scale = table1_dense()
    est = table1_estimate()
    np.testing.assert_allclose(est.P.toarray(), p, atol=1e-14)
    np.testing.assert_allclose(est.r_mean, (p * r).sum(axis=1), atol=1e-14)
    np.testing.assert_allclose(est.p2_var_r, (p * p * var_r).sum(axis=1), atol=1e-14)
    np.testing.assert_allclose(est.cov_scale, cov_scale, atol=1e-14)


@pytest.mark.parametrize("xi", sorted(TABLE_1, reverse=True))
def test_full_stochastic_policies_reproduce_table_1(xi: float) -> None:
    result = solve(table1_estimate(), xi=xi, gamma=GAMMA, start=STATE_1)
    *policy, performance = TABLE_1[xi]
    assert result.converged, result.message
    np.testing.assert_allclose(result.policy.ravel(), policy, atol=0.03)
    assert _performance(result) == pytest.approx(performance, abs=0.005 if xi == 0 else 0.1)


@pytest.mark.parametrize("xi", [4.0, 1.0, 2.0 / 3.0, -1.0, -3.0])
def test_fast_policy_is_a_fixed_point_of_the_literal_algorithm_1(xi: float) -> None:
    p, r, var_r, cov_scale = table1_dense()
    result = solve(table1_estimate(), xi=xi, gamma=GAMMA, start=STATE_1)
    # The literal covariance iteration of the returned π gives the same Q and σQ ...
    q, cov_q = literal.policy_evaluation(p, r, var_r, cov_scale, result.policy, GAMMA, sweeps=1500)
    np.testing.assert_allclose(result.q.ravel(), q, atol=1e-8, rtol=0)
    np.testing.assert_allclose(result.sigma_q.ravel(), np.sqrt(np.diag(cov_q)), atol=1e-8)
    # ... and every action π plays has maximal Q − ξσQ there (the limit of eq. 18).
    qu = (q - xi * np.sqrt(np.diag(cov_q))).reshape(2, 2)
    for s in range(2):
        used = result.policy[s] > 0
        assert qu[s, used].min() >= qu[s].max() - 1e-8


@pytest.mark.parametrize("xi", [2.0, 2.0 / 3.0, -3.0])
def test_fast_policy_equals_the_literal_harmonic_limit(xi: float) -> None:
    p, r, var_r, cov_scale = table1_dense()
    _, _, pi = literal.joint_iteration(p, r, var_r, cov_scale, xi, GAMMA, sweeps=4000)
    result = solve(table1_estimate(), xi=xi, gamma=GAMMA, start=STATE_1)
    # The harmonic schedule moves π by 1/t: after 4000 sweeps it is within ~1e-3.
    np.testing.assert_allclose(result.policy, pi, atol=5e-3)


@pytest.mark.parametrize("xi", [3.0, 1.0, 0.0, -2.0])
def test_fast_and_harmonic_schedules_reach_the_same_policy(xi: float) -> None:
    fast = solve(table1_estimate(), xi=xi, gamma=GAMMA)
    harmonic = solve(table1_estimate(), xi=xi, gamma=GAMMA, schedule="harmonic", max_iter=4000)
    np.testing.assert_allclose(fast.policy, harmonic.policy, atol=2e-3)
    assert fast.nit < 100 < harmonic.nit or harmonic.converged


def test_both_deterministic_policies_are_self_consistent_at_xi_minus_3() -> None:
    # docs/decisions.md#d4: with ξ < 0 several deterministic fixed points exist; the start state
    # decides which one the fast schedule returns, and state 1 picks the paper's.
    for policy in (np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([[0.0, 1.0], [1.0, 0.0]])):
        ev = evaluate(table1_estimate(), policy, gamma=GAMMA)
        qu = ev.q + 3.0 * ev.sigma_q
        assert np.array_equal(qu.argmax(axis=1), policy.argmax(axis=1))
    uniform = solve(table1_estimate(), xi=-3.0, gamma=GAMMA)
    assert np.array_equal(uniform.policy, [[1.0, 0.0], [1.0, 0.0]])
