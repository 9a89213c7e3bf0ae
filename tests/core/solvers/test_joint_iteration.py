"""The joint iteration (eqs. 16–18) against the literal Algorithm 1 on small random MDPs."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from core.solvers import Status, evaluate, solve
from core.solvers._evaluation import Values
from core.solvers._joint import JointOutcome, run_joint
from tests.core.solvers import literal_algorithm1 as literal
from tests.core.solvers._mdps import random_mdp


def _mdp(seed: int):
    return random_mdp(np.random.default_rng(seed), 2, 2, alpha=0.5, max_count=4)


@pytest.mark.parametrize("seed", range(6))
def test_deterministic_limits_equal_the_literal_algorithm_to_1e_8(seed: int) -> None:
    mdp = _mdp(seed)
    q, sigma, pi = literal.joint_iteration(
        mdp.p, mdp.r, mdp.var_r, mdp.cov_scale, -0.5, 0.8, sweeps=600
    )
    if not np.all((pi == 0) | (pi == 1)):
        pytest.fail(f"the literal limit is stochastic for seed {seed}: {pi}")
    result = solve(mdp.estimate, xi=-0.5, gamma=0.8)
    np.testing.assert_array_equal(result.policy, pi)
    np.testing.assert_allclose(result.q.ravel(), q, atol=1e-8, rtol=0)
    np.testing.assert_allclose(result.sigma_q.ravel(), sigma, atol=1e-8, rtol=0)


@pytest.mark.parametrize("seed", range(6))
def test_stochastic_limits_match_the_literal_schedule(seed: int) -> None:
    mdp = _mdp(seed)
    xi = 2.0
    result = solve(mdp.estimate, xi=xi, gamma=0.8)
    assert result.converged, result.message
    # The returned Q and σQ are the literal covariance fixed point of the returned π ...
    q, cov_q = literal.policy_evaluation(
        mdp.p, mdp.r, mdp.var_r, mdp.cov_scale, result.policy, 0.8, sweeps=300
    )
    np.testing.assert_allclose(result.q.ravel(), q, atol=1e-8, rtol=0)
    np.testing.assert_allclose(result.sigma_q.ravel(), np.sqrt(np.diag(cov_q)), atol=1e-8)
    # ... and π is where the literal 1/t schedule goes.
    _, _, pi = literal.joint_iteration(mdp.p, mdp.r, mdp.var_r, mdp.cov_scale, xi, 0.8, 3000)
    np.testing.assert_allclose(result.policy, pi, atol=5e-3)


def test_residuals_are_the_fixed_point_violation_of_each_iteration() -> None:
    mdp = _mdp(3)
    seen: list[tuple[int, float]] = []
    result = solve(mdp.estimate, xi=2.0, gamma=0.8, callback=lambda i, r: seen.append((i, r)))
    assert [i for i, _ in seen] == list(range(1, result.nit + 1))
    np.testing.assert_array_equal(result.residuals, [r for _, r in seen])
    assert result.residuals[-1] <= 1e-8 < result.residuals[0]
    qu = result.q_u
    used = result.policy > 0
    assert np.max(qu.max(axis=1) - np.where(used, qu, np.inf).min(axis=1)) <= 1e-8


def test_a_raising_callback_cancels_the_solve() -> None:
    class Cancelled(Exception):
        pass

    def cancel(iteration: int, residual: float) -> None:
        if iteration == 2:
            raise Cancelled

    with pytest.raises(Cancelled):
        solve(_mdp(3).estimate, xi=2.0, gamma=0.8, callback=cancel)


def test_the_budget_ends_the_solve_with_the_max_iterations_status() -> None:
    result = solve(_mdp(3).estimate, xi=2.0, gamma=0.8, max_iter=3)
    assert not result.converged
    assert result.status == Status.MAX_ITERATIONS
    assert result.message == "Maximum number of iterations has been exceeded."
    assert result.nit == 3
    np.testing.assert_allclose(result.policy.sum(axis=1), 1.0)


def _oscillating_case() -> tuple:
    for seed in range(40):
        mdp = _mdp(seed)
        result = solve(mdp.estimate, xi=2.0, gamma=0.8, policy="deterministic")
        if result.status == Status.OSCILLATING:
            return mdp, result
    pytest.fail("no oscillating case among the seeds")


def test_deterministic_policy_iteration_detects_oscillation_and_returns_the_best_policy() -> None:
    mdp, result = _oscillating_case()
    assert not result.converged
    assert result.message.startswith("Oscillating")
    assert set(np.unique(result.policy)) <= {0.0, 1.0}
    d0 = np.full(2, 0.5)

    def start_value(policy: np.ndarray) -> float:
        ev = evaluate(mdp.estimate, policy, gamma=0.8)
        return float(d0 @ (policy * (ev.q - 2.0 * ev.sigma_q)).sum(axis=1))

    best = start_value(result.policy)
    for a0 in range(2):
        for a1 in range(2):
            other = np.eye(2)[[a0, a1]]
            assert start_value(other) <= best + 1e-12
    # The stochastic joint iteration resolves the oscillation by mixing.
    mixed = solve(mdp.estimate, xi=2.0, gamma=0.8)
    assert mixed.converged
    assert np.any((mixed.policy > 0) & (mixed.policy < 1))


@pytest.mark.parametrize("policy", ["deterministic", "stochastic"])
@pytest.mark.parametrize("method", ["full", "diagonal"])
def test_a_warm_start_at_the_fixed_point_ends_after_one_evaluation(
    method: str, policy: str
) -> None:
    cold_evaluations = []
    for seed in range(6):
        mdp = _mdp(seed)
        kwargs = {"xi": -0.5, "gamma": 0.8, "method": method, "policy": policy}
        cold = solve(mdp.estimate, **kwargs)
        if not cold.converged or not set(np.unique(cold.policy)) <= {0.0, 1.0}:
            continue  # an oscillation (DUIPI) or a mixed fixed point: tested below
        warm = solve(mdp.estimate, initial_policy=cold.policy, **kwargs)
        assert warm.converged
        assert warm.nit == 1
        np.testing.assert_array_equal(warm.policy, cold.policy)
        np.testing.assert_allclose(warm.q_u, cold.q_u, atol=1e-12, rtol=0)
        cold_evaluations.append(cold.nit)
    assert len(cold_evaluations) >= 3
    assert max(cold_evaluations) > 1


def test_a_warm_start_decides_between_self_consistent_policies() -> None:
    # Table 1 at ξ = −3 has two deterministic fixed points (see test_table1); a warm start
    # at either one stays there, where the two default starts would pick one of them.
    from tests.core.solvers._paper import GAMMA, table1_estimate

    estimate = table1_estimate()
    for start in (np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([[0.0, 1.0], [1.0, 0.0]])):
        warm = solve(estimate, xi=-3.0, gamma=GAMMA, policy="deterministic", initial_policy=start)
        assert warm.converged
        assert warm.nit == 1
        np.testing.assert_array_equal(warm.policy, start)


def test_a_warm_start_from_a_mixed_policy_mixes_again_to_the_same_point() -> None:
    mdp, _ = _oscillating_case()
    cold = solve(mdp.estimate, xi=2.0, gamma=0.8)
    assert np.any((cold.policy > 0) & (cold.policy < 1))
    # Its start is the mixed policy's largest-probability action per state.
    warm = solve(mdp.estimate, xi=2.0, gamma=0.8, initial_policy=cold.policy)
    assert warm.converged, warm.message
    np.testing.assert_allclose(warm.policy, cold.policy, atol=1e-7)


def _values(q: np.ndarray) -> Values:
    """Made-up evaluation values with ``Q = q`` ``(S, 2)``, V its row maxima, no variance."""
    flat = q.ravel()
    return Values(flat, np.zeros_like(flat), q.max(axis=1), np.zeros(q.shape[0]), 0.0, 0.0)


def _deterministic_run(
    evaluator: Callable[[np.ndarray, bool], Values], first_qu: np.ndarray
) -> JointOutcome:
    """The deterministic schedule on a made-up evaluator, every action allowed, ξ = 1."""
    n_states = first_qu.shape[0]
    return run_joint(
        evaluator,
        np.ones(first_qu.shape, dtype=bool),
        xi=1.0,
        schedule="deterministic",
        tol=1e-9,
        max_iter=1000,
        start=np.full(n_states, 1.0 / n_states),
        first_qu=lambda: first_qu,
        callback=None,
        sensitivity=lambda *args: pytest.fail("deterministic runs need no derivatives"),
    )


def test_policy_iteration_that_stops_improving_without_a_cycle_is_oscillating() -> None:
    # A made-up evaluator whose greedy policy counts up in binary (never the same policy
    # twice in 2¹² steps) while every start value is lower than the one before.
    from core.solvers._schedules import STALL_POLICIES

    n_states = 12
    weights = 2 ** np.arange(n_states)
    calls: list[int] = []

    def evaluator(pi_flat: np.ndarray, need_sigma: bool) -> Values:
        idx = pi_flat.reshape(n_states, 2).argmax(axis=1)
        following = (int(idx @ weights) + 1) // weights % 2
        q = np.zeros((n_states, 2))
        q[np.arange(n_states), following] = 1.0
        q -= 10.0 * len(calls)
        calls.append(len(calls))
        return _values(q)

    outcome = _deterministic_run(evaluator, np.zeros((n_states, 2)))
    assert outcome.status == Status.OSCILLATING
    # The first evaluation is the best; the run ends after STALL_POLICIES without progress.
    assert len(outcome.residuals) == 1 + STALL_POLICIES
    np.testing.assert_array_equal(outcome.pi[:, 0], np.ones(n_states))


def test_a_second_start_that_joins_the_first_run_ends_there() -> None:
    # A made-up evaluator over 4 states whose greedy policy (as a number in binary) follows
    # 0 -> 1 -> 2 -> 3 -> 0 (the tie start's cycle) and 8 -> 9 -> 2 (the second start's path
    # into it); start values rise with every evaluation, so no stall rule ends a run.
    n_states = 4
    weights = 2 ** np.arange(n_states)
    successor = {0: 1, 1: 2, 2: 3, 3: 0, 8: 9, 9: 2}
    evaluated: list[int] = []

    def bits(number: int) -> np.ndarray:
        return number // weights % 2

    def evaluator(pi_flat: np.ndarray, need_sigma: bool) -> Values:
        number = int(pi_flat.reshape(n_states, 2).argmax(axis=1) @ weights)
        q = np.zeros((n_states, 2))
        q[np.arange(n_states), bits(successor[number])] = 1.0
        q += 10.0 * len(evaluated)
        evaluated.append(number)
        return _values(q)

    first_qu = np.zeros((n_states, 2))
    first_qu[np.arange(n_states), bits(8)] = 1.0
    outcome = _deterministic_run(evaluator, first_qu)
    assert outcome.status == Status.OSCILLATING
    # Retracing from 2 would have evaluated 2, 3, 0 and 1 again.
    assert evaluated == [0, 1, 2, 3, 8, 9]


def _grid_estimate(side: int, n: int, seed: int):
    """Scattered transitions on a side×side grid; action 2k / 2k+1 pushes axis k up / down."""
    from core.counts import TransitionCounts
    from core.estimate import DirichletTransitions, MeanRewards, fit

    rng = np.random.default_rng(seed)
    xy = rng.integers(0, side, size=(n, 2))
    action = rng.integers(0, 4, size=n)
    axis, sign = action // 2, np.where(action % 2 == 0, 1, -1)
    u = rng.random(n)
    push = np.where(u < 0.1, -1, np.where(u < 0.3, 0, 1)) * sign
    drift = np.where(rng.random(n) < 0.1, rng.choice([-1, 1], n), 0)
    step = np.zeros((n, 2), dtype=np.int64)
    step[np.arange(n), axis] = push
    step[np.arange(n), 1 - axis] = drift
    nxt = np.clip(xy + step, 0, side - 1)
    centre = (side - 1) // 2
    reward = -np.abs(xy - centre).sum(axis=1) / (2 * (side - 1)) + rng.normal(0, 0.1, n)
    counts = TransitionCounts.from_transitions(
        xy[:, 0] * side + xy[:, 1],
        action,
        nxt[:, 0] * side + nxt[:, 1],
        reward,
        np.zeros(n, dtype=bool),
        n_states=side * side,
        n_actions=4,
    )
    return fit(counts, DirichletTransitions(1.0 / side**2), MeanRewards())


# Sparse grid data on which df-sane, the root finder used before Newton's method, did not
# reach the fixed point in 600 evaluations. "iterative": the policy systems (and the
# derivatives' systems) solved by the iteration used from ITERATIVE_MIN_STATES states on.
@pytest.mark.parametrize(
    ("seed", "method", "iterative"),
    [(3, "diagonal", False), (9, "full", False), (3, "diagonal", True)],
)
def test_stochastic_fixed_points_on_sparse_grid_data_are_reached_and_verified(
    seed: int, method: str, iterative: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    import core.solvers._evaluation as evaluation_module

    if iterative:
        monkeypatch.setattr(evaluation_module, "ITERATIVE_MIN_STATES", 0)
    est = _grid_estimate(5, 100, seed)
    tol, xi = 1e-6, 1.0
    result = solve(est, xi=xi, gamma=0.95, method=method, tol=tol, max_iter=600)
    assert result.converged
    pi = result.policy
    assert np.all(pi >= 0.0)
    np.testing.assert_allclose(pi.sum(axis=1), 1.0, atol=1e-12)
    assert np.sum(pi.max(axis=1) < 1.0 - 1e-9) > 0  # a stochastic policy indeed
    # The fixed point of eqs. 17–18, checked on an independent evaluation of the returned π:
    # every action with π > 0 has maximal Q_u among the allowed ones, to within tol.
    check = evaluate(est, pi, gamma=0.95, method=method)
    qu = check.q - xi * check.sigma_q
    best = np.where(result.allowed, qu, -np.inf).max(axis=1)
    worst_used = np.where(pi > 0.0, qu, np.inf).min(axis=1)
    assert np.max(best - worst_used) <= tol


@pytest.mark.parametrize("method", ["diagonal", "full"])
def test_the_linear_model_of_q_u_is_exact_to_first_order(method: str) -> None:
    """The model the harmonic fallback steps on: Q_u at π, and its change to O(h²)."""
    from core.solvers import _evaluation, _sensitivity
    from core.solvers._joint_driver import Driver
    from core.solvers._prepared import prepare
    from core.solvers._schedules import LinearModel

    est = _grid_estimate(5, 100, 9)
    prep = prepare(est)
    values_of = getattr(_evaluation, f"{method}_values")
    sensitivity_of = getattr(_sensitivity, f"{method}_sensitivity")
    gamma, xi = 0.95, 1.0

    def evaluator(pi, need_sigma):
        return values_of(prep, pi, gamma, tol=1e-13)

    def sensitivity(pi, values, plus, minus, rows):
        return sensitivity_of(prep, pi, gamma, values, plus, minus, rows)

    allowed = np.ones((25, 4), dtype=bool)
    driver = Driver(evaluator, allowed, xi, 100, np.full(25, 1 / 25), None, sensitivity)
    rng = np.random.default_rng(0)
    pi = rng.dirichlet(np.ones(4), size=25)
    values, qu, _ = driver.evaluate(pi)
    model = LinearModel(driver, pi, values, qu)
    np.testing.assert_allclose(model.predict(pi), qu, atol=1e-12, rtol=0)
    direction = rng.dirichlet(np.ones(4), size=25) - pi  # stays in the simplex for h ≤ 1
    errors = []
    for h in (2e-3, 1e-3):
        moved = pi + h * direction
        exact = evaluator(moved.ravel(), True)
        exact_qu = (exact.q - xi * np.sqrt(exact.var_q)).reshape(25, 4)
        change = np.max(np.abs(exact_qu - qu))
        errors.append(np.max(np.abs(model.predict(moved) - exact_qu)))
        assert errors[-1] < 1e-2 * change
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.1)  # second order
