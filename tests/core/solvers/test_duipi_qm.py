"""DUIPI-QM (section 7.2): the modified backup, its warning and divergence detection."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

from core.solvers import QModificationWarning, Status, evaluate, solve
from tests.core.solvers._mdps import random_mdp

MDP = random_mdp(np.random.default_rng(4), 4, 2, alpha=0.5)


def test_warns_when_abs_xi_plus_gamma_reaches_one() -> None:
    msg = (
        "DUIPI-QM with |xi| + gamma = 1.1 >= 1 may diverge (paper section 7.2); "
        "divergence is detected and reported"
    )
    with pytest.warns(QModificationWarning, match=f"^{re.escape(msg)}$") as record:
        solve(MDP.estimate, xi=-0.2, gamma=0.9, method="diagonal-qm")
    assert record[0].filename == __file__
    assert issubclass(QModificationWarning, RuntimeWarning)


def test_no_warning_inside_the_condition() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = solve(MDP.estimate, xi=-0.05, gamma=0.9, method="diagonal-qm")
    assert result.converged


@pytest.mark.filterwarnings("ignore::core.solvers.QModificationWarning")
def test_divergence_is_detected_and_reported() -> None:
    result = solve(MDP.estimate, xi=-3.0, gamma=0.95, method="diagonal-qm", max_iter=100_000)
    assert result.status == Status.DIVERGED
    assert not result.converged
    assert result.message.startswith("Diverged")
    assert result.nit < 100_000
    assert np.all(np.isfinite(result.q))
    assert np.all(np.isfinite(result.sigma_q))
    np.testing.assert_allclose(result.policy.sum(axis=1), 1.0)


def test_converged_q_is_the_fixed_point_of_the_modified_backup() -> None:
    xi, gamma = -0.05, 0.9
    result = solve(MDP.estimate, xi=xi, gamma=gamma, method="diagonal-qm", tol=1e-12)
    assert result.converged
    p, r = MDP.p, MDP.r
    qu = result.q - xi * result.sigma_q
    a = qu.argmax(axis=1)
    rows = np.arange(MDP.n_states)
    v = np.append(qu[rows, a], 0.0)
    var_v = np.append(result.sigma_q[rows, a] ** 2, 0.0)
    d = r + gamma * v
    q = (p * d).sum(axis=1)
    var_p = MDP.cov_scale[:, None] * p * (1.0 - p)
    var_q = ((gamma * p) ** 2 * var_v + d**2 * var_p + p**2 * MDP.var_r).sum(axis=1)
    np.testing.assert_allclose(result.q.ravel(), q, atol=1e-9, rtol=0)
    np.testing.assert_allclose(result.sigma_q.ravel() ** 2, var_q, atol=1e-9, rtol=0)
    np.testing.assert_array_equal(result.policy, np.eye(2)[a])
    assert result.policy_kind == "deterministic"


def test_the_evaluation_gives_the_real_q_of_the_chosen_policy() -> None:
    result = solve(MDP.estimate, xi=-0.05, gamma=0.9, method="diagonal-qm")
    real = evaluate(MDP.estimate, result.policy, gamma=0.9)
    np.testing.assert_allclose(result.evaluation.q, real.q, atol=1e-12)
    np.testing.assert_allclose(result.evaluation.sigma_q, real.sigma_q, atol=1e-12)
    # The modified Q carries the uncertainty bonus, so it is not the policy's value.
    assert np.all(result.q > real.q)


def test_qm_at_xi_zero_is_value_iteration() -> None:
    qm = solve(MDP.estimate, xi=0.0, gamma=0.9, method="diagonal-qm", tol=1e-12)
    plain = solve(MDP.estimate, xi=0.0, gamma=0.9, method="diagonal")
    np.testing.assert_array_equal(qm.policy, plain.policy)
    np.testing.assert_allclose(qm.q, plain.q, atol=1e-9)
    np.testing.assert_allclose(qm.sigma_q, plain.sigma_q, atol=1e-9)


def _riverswim_estimate(steps: int, seed: int):
    """An estimate from ``steps`` uniformly random RiverSwim actions."""
    from core import TransitionCounts
    from core.estimate import DirichletTransitions, NormalRewards, fit
    from core.simulators import RiverSwim

    sim, rng = RiverSwim(), np.random.default_rng(seed)
    state = sim.reset(rng)
    rows = []
    for _ in range(steps):
        action = int(rng.integers(2))
        nxt, reward, terminated = sim.step(state, action, rng)
        rows.append((state, action, nxt, reward, terminated))
        state = nxt
    s, a, n, r, t = (np.array(col) for col in zip(*rows, strict=True))
    counts = TransitionCounts.from_transitions(s, a, n, r, t, n_states=6, n_actions=2)
    return fit(counts, DirichletTransitions(0.3), NormalRewards(0.1, 0.0, 1e4))


def test_a_limit_cycle_of_the_greedy_policy_stops_the_run_as_oscillating() -> None:
    # On these data the modified backup settles on a period-4 orbit: without the detection
    # the run went to its cap of 500 sweeps with the residuals 415.57, 228.78, 122.81, 63.98
    # repeating.
    est = _riverswim_estimate(20, seed=2)
    result = solve(est, xi=-0.049, gamma=0.95, method="diagonal-qm", tol=0.2, max_iter=500)
    assert result.status == Status.OSCILLATING
    assert result.message.startswith("Oscillating")
    assert result.nit < 200  # detected (102 sweeps), not run to the cap
    tail = result.residuals[-8:]
    np.testing.assert_allclose(tail[4:], tail[:4], rtol=2e-3)
    assert np.min(result.residuals) > 0.2  # never converged
    # The guarantee is the exact evaluation of the returned deterministic policy.
    exact = evaluate(est, result.policy, gamma=0.95)
    np.testing.assert_allclose(result.evaluation.q, exact.q, atol=1e-9, rtol=0)
    np.testing.assert_allclose(result.evaluation.sigma_q, exact.sigma_q, atol=1e-9, rtol=0)
