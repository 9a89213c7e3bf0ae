"""ξ = 0 is ordinary expectation-optimal control: against a value iteration written here."""

from __future__ import annotations

import numpy as np
import pytest

import core.solvers._evaluation as evaluation_module
from core.counts import TransitionCounts
from core.estimate import DirichletTransitions, Estimate, NormalRewards, fit
from core.solvers import solve


def _random_estimate(seed: int, alpha: float, n_states: int = 12, n_actions: int = 3) -> Estimate:
    rng = np.random.default_rng(seed)
    size = 8 * n_states * n_actions
    state = rng.integers(0, n_states, size)
    action = rng.integers(0, n_actions, size)
    # Sparse successors: each state reaches itself and two neighbours.
    next_state = (state + rng.integers(-1, 2, size)) % n_states
    terminated = rng.random(size) < 0.05
    reward = rng.normal(size=size) + 0.3 * action
    counts = TransitionCounts.from_transitions(
        state, action, next_state, reward, terminated, n_states=n_states, n_actions=n_actions
    )
    return fit(counts, DirichletTransitions(alpha), NormalRewards(1.0, 0.0, 1.0))


def _value_iteration(est: Estimate, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Plain dense value iteration to machine precision; ties to the lowest action."""
    p = est.P.toarray()
    s_count, n_actions = est.n_states, est.n_actions
    q = np.zeros(est.n_pairs)
    for _ in range(5000):
        v = np.append(q.reshape(s_count, n_actions).max(axis=1), 0.0)
        q_new = est.r_mean + gamma * p @ v
        if np.max(np.abs(q_new - q)) < 1e-13:
            break
        q = q_new
    q = q.reshape(s_count, n_actions)
    return q, np.argmax(q, axis=1)


CASES = [(seed, alpha) for seed in range(3) for alpha in (0.0, 0.5)]


@pytest.mark.parametrize("method", ["full", "diagonal"])
@pytest.mark.parametrize("policy", ["stochastic", "deterministic"])
@pytest.mark.parametrize(("seed", "alpha"), CASES)
def test_xi_zero_gives_the_value_iteration_policy_and_q(
    seed: int, alpha: float, method: str, policy: str
) -> None:
    est = _random_estimate(seed, alpha)
    assert est.P.sparse.nnz < est.n_pairs * (est.n_states + 1) / 2  # sparse indeed
    assert est.P.toarray()[:, -1].sum() > 0  # some pairs terminate
    q_vi, greedy = _value_iteration(est, 0.9)
    result = solve(est, xi=0.0, gamma=0.9, method=method, policy=policy)
    assert result.converged
    expected = np.zeros_like(result.policy)
    expected[np.arange(est.n_states), greedy] = 1.0
    np.testing.assert_array_equal(result.policy, expected)
    np.testing.assert_allclose(result.q, q_vi, atol=1e-8, rtol=0)
    np.testing.assert_allclose(result.q_u, result.q, atol=0)


def test_xi_zero_ties_go_to_the_lowest_action_index() -> None:
    est = _random_estimate(5, 0.0, n_states=6, n_actions=2)
    # Duplicate every action: the Q-values of a pair of twins are exactly equal.
    twin = _twin_actions(est)
    result = solve(twin, xi=0.0, gamma=0.9)
    chosen = result.policy.argmax(axis=1)
    assert np.all(chosen % 2 == 0)


def _twin_actions(est: Estimate) -> Estimate:
    import scipy.sparse as sp

    from core.estimate import SparseRankOne

    def twice(x: np.ndarray) -> np.ndarray:
        return np.repeat(x, 2, axis=0)

    def op(o: SparseRankOne) -> SparseRankOne:
        return SparseRankOne.from_sparse(
            sp.csr_array(twice(o.sparse.toarray())), twice(o.row_weight), o.col_support
        )

    return Estimate(
        n_states=est.n_states,
        n_actions=2 * est.n_actions,
        P=op(est.P),
        PR=op(est.PR),
        P2=op(est.P2),
        P2R=op(est.P2R),
        r_mean=twice(est.r_mean),
        r2_mean=twice(est.r2_mean),
        p2r2=twice(est.p2r2),
        p2_var_r=twice(est.p2_var_r),
        cov_scale=twice(est.cov_scale),
        visits=twice(est.visits),
        supported=twice(est.supported),
        description="twins",
    )


@pytest.mark.parametrize("alpha", [0.0, 0.5])
def test_the_sparse_lu_path_gives_the_dense_answer(
    alpha: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    est = _random_estimate(9, alpha, n_states=20)
    dense = solve(est, xi=1.0, gamma=0.95, method="diagonal", policy="deterministic")
    monkeypatch.setattr(evaluation_module, "DENSE_SOLVE_MAX_STATES", 0)
    sparse = solve(est, xi=1.0, gamma=0.95, method="diagonal", policy="deterministic")
    np.testing.assert_array_equal(sparse.policy, dense.policy)
    np.testing.assert_allclose(sparse.q, dense.q, atol=1e-9, rtol=0)
    np.testing.assert_allclose(sparse.sigma_q, dense.sigma_q, atol=1e-9, rtol=0)


def _iterative(monkeypatch: pytest.MonkeyPatch) -> None:
    """Send every policy system of the diagonal method through the warm-started iteration."""
    monkeypatch.setattr(evaluation_module, "DENSE_SOLVE_MAX_STATES", 0)
    monkeypatch.setattr(evaluation_module, "ITERATIVE_MIN_STATES", 0)


@pytest.mark.parametrize(("seed", "alpha"), CASES)
def test_xi_zero_on_the_iterative_path_gives_the_value_iteration_policy_and_q(
    seed: int, alpha: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    est = _random_estimate(seed, alpha, n_states=30)
    q_vi, greedy = _value_iteration(est, 0.9)
    _iterative(monkeypatch)
    result = solve(est, xi=0.0, gamma=0.9, method="diagonal", policy="deterministic", tol=1e-9)
    assert result.converged
    np.testing.assert_array_equal(result.policy.argmax(axis=1), greedy)
    # V is iterated to a residual of tol / 10, so Q is within 1 / (1 − γ) of that.
    np.testing.assert_allclose(result.q, q_vi, atol=1e-10 / (1 - 0.9), rtol=0)


@pytest.mark.parametrize("alpha", [0.0, 0.5])
@pytest.mark.parametrize("xi", [1.0, -1.0])
def test_the_iterative_path_gives_the_direct_answer(
    alpha: float, xi: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Every evaluation after the first starts from the previous policy's solution: the
    # answer must not depend on that start beyond the tolerance.
    est = _random_estimate(9, alpha, n_states=40)
    direct = solve(est, xi=xi, gamma=0.95, method="diagonal", policy="deterministic", tol=1e-9)
    _iterative(monkeypatch)
    iterated = solve(est, xi=xi, gamma=0.95, method="diagonal", policy="deterministic", tol=1e-9)
    assert iterated.nit > 1
    assert iterated.status == direct.status
    np.testing.assert_array_equal(iterated.policy, direct.policy)
    # V is iterated to a residual of tol / 10, so Q is within 1 / (1 − γ) of that; σ until
    # its own error bound is below tol / 10.
    np.testing.assert_allclose(iterated.q, direct.q, atol=1e-10 / (1 - 0.95), rtol=0)
    np.testing.assert_allclose(iterated.sigma_q, direct.sigma_q, atol=1e-10 / (1 - 0.95), rtol=0)
