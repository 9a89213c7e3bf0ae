"""The scalable evaluations against dense linear algebra and the literal Algorithm 1."""

from __future__ import annotations

import numpy as np
import pytest

from core.solvers import _evaluation as evaluation_module
from core.solvers import evaluate
from tests.core.solvers import literal_algorithm1 as literal
from tests.core.solvers._mdps import DenseMDP, dense_evaluation, random_mdp

TOL = 1e-8
CASES = [(seed, alpha) for seed in range(4) for alpha in (0.0, 0.7)]


def _mdp(seed: int, alpha: float, n_states: int = 3, n_actions: int = 2) -> DenseMDP:
    return random_mdp(np.random.default_rng(seed), n_states, n_actions, alpha=alpha)


def _policy(seed: int, n_states: int, n_actions: int) -> np.ndarray:
    return np.random.default_rng(100 + seed).dirichlet(np.ones(n_actions), size=n_states)


@pytest.mark.parametrize(("seed", "alpha"), CASES)
def test_full_evaluation_equals_dense_m_u_mt(seed: int, alpha: float) -> None:
    mdp = _mdp(seed, alpha, n_states=4, n_actions=3)
    pi = _policy(seed, 4, 3)
    q, cov_q, big_pi = dense_evaluation(mdp, pi, 0.9)
    result = evaluate(mdp.estimate, pi, gamma=0.9)
    np.testing.assert_allclose(result.q.ravel(), q, atol=TOL, rtol=0)
    np.testing.assert_allclose(result.sigma_q.ravel() ** 2, np.diag(cov_q), atol=TOL, rtol=0)
    cov_v = big_pi @ cov_q @ big_pi.T
    np.testing.assert_allclose(result.sigma_v**2, np.diag(cov_v), atol=TOL, rtol=0)
    d0 = np.full(4, 0.25)
    assert result.start_expected == pytest.approx(d0 @ big_pi @ q, abs=TOL)
    assert result.start_sigma**2 == pytest.approx(d0 @ cov_v @ d0, abs=TOL)


def test_full_start_sigma_uses_the_covariance_across_states() -> None:
    mdp = _mdp(7, 0.5, n_states=4, n_actions=2)
    pi = _policy(7, 4, 2)
    d0 = np.array([0.1, 0.2, 0.3, 0.4])
    _, cov_q, big_pi = dense_evaluation(mdp, pi, 0.8)
    cov_v = big_pi @ cov_q @ big_pi.T
    result = evaluate(mdp.estimate, pi, gamma=0.8, start=d0)
    assert result.start_sigma == pytest.approx(np.sqrt(d0 @ cov_v @ d0), abs=TOL)
    assert result.start_sigma != pytest.approx(np.sqrt(d0**2 @ np.diag(cov_v)), abs=1e-3)
    assert result.start_guaranteed(2.0) == pytest.approx(
        result.start_expected - 2.0 * result.start_sigma, abs=1e-12
    )


@pytest.mark.parametrize(("seed", "alpha"), CASES[:4])
def test_full_evaluation_equals_literal_algorithm_1(seed: int, alpha: float) -> None:
    mdp = _mdp(seed, alpha, n_states=2, n_actions=2)
    pi = _policy(seed, 2, 2)
    q, cov_q = literal.policy_evaluation(
        mdp.p, mdp.r, mdp.var_r, mdp.cov_scale, pi, gamma=0.8, sweeps=250
    )
    result = evaluate(mdp.estimate, pi, gamma=0.8)
    np.testing.assert_allclose(result.q.ravel(), q, atol=TOL, rtol=0)
    np.testing.assert_allclose(result.sigma_q.ravel(), np.sqrt(np.diag(cov_q)), atol=TOL, rtol=0)


def _dense_duipi(mdp: DenseMDP, pi: np.ndarray, gamma: float, sweeps: int) -> tuple:
    """Eqs. 26–30 iterated densely from Q = σQ = 0 for a fixed π."""
    p, r = mdp.p, mdp.r
    n_states = mdp.n_states
    q = np.zeros(p.shape[0])
    var_q = np.zeros(p.shape[0])
    for _ in range(sweeps):
        v = np.append((pi * q.reshape(n_states, -1)).sum(axis=1), 0.0)
        var_v = np.append((pi**2 * var_q.reshape(n_states, -1)).sum(axis=1), 0.0)
        d = r + gamma * v
        var_p = mdp.cov_scale[:, None] * p * (1.0 - p)  # the diagonal of Cov(P)
        q = (p * d).sum(axis=1)
        var_q = ((gamma * p) ** 2 * var_v + d**2 * var_p + p**2 * mdp.var_r).sum(axis=1)
    return q, var_q, v[:-1], var_v[:-1]


@pytest.mark.parametrize("iterative", [False, True])
@pytest.mark.parametrize(("seed", "alpha"), CASES)
def test_diagonal_evaluation_equals_dense_iteration_of_eqs_27_to_30(
    seed: int, alpha: float, iterative: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    if iterative:  # the warm-started iteration used from ITERATIVE_MIN_STATES states on
        monkeypatch.setattr(evaluation_module, "DENSE_SOLVE_MAX_STATES", 0)
        monkeypatch.setattr(evaluation_module, "ITERATIVE_MIN_STATES", 0)
    mdp = _mdp(seed, alpha, n_states=4, n_actions=3)
    pi = _policy(seed, 4, 3)
    q, var_q, v, var_v = _dense_duipi(mdp, pi, 0.85, sweeps=400)
    result = evaluate(mdp.estimate, pi, gamma=0.85, method="diagonal")
    np.testing.assert_allclose(result.q.ravel(), q, atol=TOL, rtol=0)
    np.testing.assert_allclose(result.sigma_q.ravel() ** 2, var_q, atol=TOL, rtol=0)
    np.testing.assert_allclose(result.v, v, atol=TOL, rtol=0)
    np.testing.assert_allclose(result.sigma_v**2, var_v, atol=TOL, rtol=0)
    d0 = np.full(4, 0.25)
    assert result.start_sigma**2 == pytest.approx(d0**2 @ var_v, abs=TOL)
    assert result.residual <= 1e-10


def test_diagonal_sigma_is_smaller_than_full_where_pairs_share_successors() -> None:
    # Two actions of one state lead to the same successors: the full covariance sees the
    # shared uncertainty of V, DUIPI drops the cross terms (docs/decisions.md#d9).
    mdp = _mdp(11, 1.0, n_states=3, n_actions=2)
    pi = _policy(11, 3, 2)
    full = evaluate(mdp.estimate, pi, gamma=0.95)
    diagonal = evaluate(mdp.estimate, pi, gamma=0.95, method="diagonal")
    assert np.all(diagonal.sigma_v < full.sigma_v)


def test_row_blocks_of_p_w_give_the_unblocked_sigma(monkeypatch: pytest.MonkeyPatch) -> None:
    import core.solvers._evaluation as evaluation_module

    mdp = _mdp(3, 0.4, n_states=5, n_actions=3)
    pi = _policy(3, 5, 3)
    whole = evaluate(mdp.estimate, pi, gamma=0.9)
    # One row of P·W per block (8 bytes × 5 states).
    monkeypatch.setattr(evaluation_module, "_G_BLOCK_BYTES", 40)
    blocked = evaluate(mdp.estimate, pi, gamma=0.9)
    np.testing.assert_allclose(blocked.sigma_q, whole.sigma_q, atol=1e-13, rtol=0)
    _, cov_q, _ = dense_evaluation(mdp, pi, 0.9)
    np.testing.assert_allclose(blocked.sigma_q.ravel() ** 2, np.diag(cov_q), atol=TOL, rtol=0)


@pytest.mark.parametrize(("seed", "alpha"), CASES)
def test_the_sparse_lu_inverse_gives_dense_m_u_mt(
    seed: int, alpha: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    factorised: list[int] = []
    splu = evaluation_module.spla.splu

    def counting_splu(matrix, *args, **kwargs):
        factorised.append(matrix.shape[0])
        return splu(matrix, *args, **kwargs)

    monkeypatch.setattr(evaluation_module, "DENSE_SOLVE_MAX_STATES", 0)
    monkeypatch.setattr(evaluation_module, "_SPARSE_INVERSE_MAX_FILL", 2.0)
    monkeypatch.setattr(evaluation_module.spla, "splu", counting_splu)
    mdp = _mdp(seed, alpha, n_states=5, n_actions=2)
    pi = _policy(seed, 5, 2)
    q, cov_q, big_pi = dense_evaluation(mdp, pi, 0.9)
    result = evaluate(mdp.estimate, pi, gamma=0.9)
    assert factorised == [5]
    np.testing.assert_allclose(result.q.ravel(), q, atol=TOL, rtol=0)
    np.testing.assert_allclose(result.sigma_q.ravel() ** 2, np.diag(cov_q), atol=TOL, rtol=0)
    cov_v = big_pi @ cov_q @ big_pi.T
    np.testing.assert_allclose(result.sigma_v**2, np.diag(cov_v), atol=TOL, rtol=0)
    d0 = np.full(5, 0.2)
    assert result.start_sigma**2 == pytest.approx(d0 @ cov_v @ d0, abs=TOL)


@pytest.mark.parametrize("method", ["diagonal", "full"])
@pytest.mark.parametrize("dense", [True, False])
@pytest.mark.parametrize(("seed", "alpha"), CASES)
def test_sensitivities_equal_central_differences_of_the_evaluation(
    seed: int, alpha: float, dense: bool, method: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from core.solvers import _sensitivity
    from core.solvers._prepared import prepare

    if not dense:
        monkeypatch.setattr(evaluation_module, "DENSE_SOLVE_MAX_STATES", 0)
        monkeypatch.setattr(evaluation_module, "_SPARSE_INVERSE_MAX_FILL", 2.0)
    values_of = getattr(evaluation_module, f"{method}_values")
    mdp = _mdp(seed, alpha, n_states=5, n_actions=3)
    prep = prepare(mdp.estimate)
    pi = _policy(seed, 5, 3).ravel()
    values = values_of(prep, pi, 0.9, tol=1e-13)
    plus = np.array([0 * 3 + 1, 2 * 3 + 0, 4 * 3 + 2, 4 * 3 + 0])
    minus = np.array([0 * 3 + 2, 2 * 3 + 1, 4 * 3 + 0, 4 * 3 + 1])
    rows = np.array([0, 1, 2, 7, 12, 13, 14, 6])
    sensitivity = getattr(_sensitivity, f"{method}_sensitivity")
    found = sensitivity(prep, pi, 0.9, values, plus, minus, rows)
    assert found is not None
    dq, dvar_q = found
    assert dq.shape == dvar_q.shape == (rows.size, plus.size)
    h = 1e-6
    for j in range(plus.size):
        move = np.zeros_like(pi)
        move[plus[j]], move[minus[j]] = h, -h
        up = values_of(prep, pi + move, 0.9, tol=1e-13)
        down = values_of(prep, pi - move, 0.9, tol=1e-13)
        central_q = (up.q - down.q)[rows] / (2 * h)
        central_var = (up.var_q - down.var_q)[rows] / (2 * h)
        np.testing.assert_allclose(dq[:, j], central_q, atol=1e-7, rtol=0)
        np.testing.assert_allclose(dvar_q[:, j], central_var, atol=1e-7, rtol=0)


def test_row_blocks_of_g_give_the_unblocked_full_sensitivity(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from core.solvers import _sensitivity
    from core.solvers._prepared import prepare

    mdp = _mdp(2, 0.7, n_states=5, n_actions=3)
    prep = prepare(mdp.estimate)
    pi = _policy(2, 5, 3).ravel()
    values = evaluation_module.full_values(prep, pi, 0.9, tol=1e-13)
    plus, minus = np.array([1, 6, 14]), np.array([2, 7, 12])
    rows = np.arange(15)
    whole = _sensitivity.full_sensitivity(prep, pi, 0.9, values, plus, minus, rows)
    monkeypatch.setattr(_sensitivity, "_BLOCK_BYTES", 8)  # one row of G per block
    blocked = _sensitivity.full_sensitivity(prep, pi, 0.9, values, plus, minus, rows)
    for a, b in zip(whole, blocked, strict=True):
        np.testing.assert_allclose(b, a, atol=1e-13, rtol=0)


@pytest.mark.parametrize("dense", [True, False])
def test_the_policy_inverse_is_reused_only_for_its_own_policy_and_gamma(
    dense: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    from core.solvers._prepared import prepare

    if not dense:
        monkeypatch.setattr(evaluation_module, "DENSE_SOLVE_MAX_STATES", 0)
        monkeypatch.setattr(evaluation_module, "_SPARSE_INVERSE_MAX_FILL", 2.0)
    mdp = _mdp(4, 0.6, n_states=5, n_actions=3)
    prep = prepare(mdp.estimate)
    first, second = _policy(4, 5, 3), _policy(5, 5, 3)
    # The sequence of a Newton step: evaluate, differentiate at the same π, evaluate another.
    for pi, gamma in [(first, 0.9), (first, 0.9), (second, 0.9), (first, 0.9), (first, 0.8)]:
        _, _, big_pi = dense_evaluation(mdp, pi, gamma)
        expected = np.linalg.inv(np.eye(5) - gamma * big_pi @ mdp.p[:, :5])
        found = evaluation_module.policy_inverse(prep, pi.ravel(), gamma)
        np.testing.assert_allclose(found, expected, atol=1e-12, rtol=0)
    reused = evaluation_module.policy_inverse(prep, first.ravel(), 0.8)
    assert reused is evaluation_module.policy_inverse(prep, first.ravel().copy(), 0.8)


def test_lu_factorisations_are_reused_only_for_their_own_policy(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from core.solvers._prepared import prepare
    from core.solvers._sensitivity import diagonal_sensitivity

    monkeypatch.setattr(evaluation_module, "DENSE_SOLVE_MAX_STATES", 0)
    mdp = _mdp(6, 0.5, n_states=5, n_actions=3)
    first, second = _policy(6, 5, 3).ravel(), _policy(7, 5, 3).ravel()
    plus, minus, rows = np.array([1, 6, 14]), np.array([2, 7, 12]), np.arange(15)
    fresh = prepare(mdp.estimate)
    values = evaluation_module.diagonal_values(fresh, first, 0.9, tol=1e-13)
    expected = diagonal_sensitivity(fresh, first, 0.9, values, plus, minus, rows)
    # The same derivatives after the cache has moved on to another policy (and back).
    reused = prepare(mdp.estimate)
    evaluation_module.diagonal_values(reused, first, 0.9, tol=1e-13)
    evaluation_module.diagonal_values(reused, second, 0.9, tol=1e-13)
    found = diagonal_sensitivity(reused, first, 0.9, values, plus, minus, rows)
    for a, b in zip(expected, found, strict=True):
        np.testing.assert_allclose(b, a, atol=1e-13, rtol=0)
    assert np.array_equal(reused.factors["value"].weight, first)


@pytest.mark.parametrize("method", ["diagonal", "full"])
def test_dense_and_sparse_operators_give_the_same_evaluation(
    method: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from core.solvers import _prepared

    mdp = _mdp(8, 0.5, n_states=5, n_actions=3)
    pi = _policy(8, 5, 3).ravel()
    values_of = getattr(evaluation_module, f"{method}_values")
    dense_prep = _prepared.prepare(mdp.estimate)
    assert dense_prep.P.dense is not None
    monkeypatch.setattr(_prepared, "_DENSE_OPERATOR_MAX_ENTRIES", 0)
    sparse_prep = _prepared.prepare(mdp.estimate)
    assert sparse_prep.P.dense is None
    dense = values_of(dense_prep, pi, 0.9, tol=1e-13)
    sparse = values_of(sparse_prep, pi, 0.9, tol=1e-13)
    for field in ("q", "var_q", "v", "var_v"):
        np.testing.assert_allclose(getattr(dense, field), getattr(sparse, field), atol=1e-13)
    _, cov_q, _ = dense_evaluation(mdp, pi.reshape(5, 3), 0.9)
    if method == "full":
        np.testing.assert_allclose(dense.var_q, np.diag(cov_q), atol=TOL, rtol=0)
