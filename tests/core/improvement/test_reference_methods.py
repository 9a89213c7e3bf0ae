"""Reference methods against hand-worked cases and plain value iteration on the ML model."""

import numpy as np
import pytest
import scipy.sparse as sp

from core.improvement import (
    REFERENCE_METHODS,
    Batch,
    approx_soft_spibb,
    basic_rl,
    pi_b_spibb,
    pi_leq_b_spibb,
    ramdp,
)
from core.improvement.soft_spibb import approx_soft_spibb_step, pair_errors
from core.improvement.spibb import pi_b_spibb_step, pi_leq_b_spibb_step
from core.simulators import WetChicken, sample_batch, wet_chicken_behaviour

# --- the projection steps, by hand -------------------------------------------------------


def test_pi_b_step_keeps_bootstrapped_mass_and_gives_the_rest_to_the_best_free_action():
    q = np.array([[1.0, 3.0, 2.0]])
    pi_b = np.array([[0.5, 0.3, 0.2]])
    boot = np.array([[False, True, False]])
    # action 1 is bootstrapped: keeps 0.3; the best free action (2, Q = 2) takes 0.7
    np.testing.assert_allclose(pi_b_spibb_step(q, pi_b, boot), [[0.0, 0.3, 0.7]])
    np.testing.assert_allclose(pi_leq_b_spibb_step(q, pi_b, boot), [[0.0, 0.3, 0.7]])


def test_pi_leq_b_may_drop_rare_actions_pi_b_may_not():
    q = np.array([[3.0, 1.0, 2.0]])
    pi_b = np.array([[0.2, 0.5, 0.3]])
    boot = np.array([[False, True, True]])
    # Π_b: the bootstrapped actions 1 and 2 keep 0.5 and 0.3; the free action 0 gets 0.2
    np.testing.assert_allclose(pi_b_spibb_step(q, pi_b, boot), [[0.2, 0.5, 0.3]])
    # Π≤b: the free action 0 is best, so it takes everything; the rare actions are dropped
    np.testing.assert_allclose(pi_leq_b_spibb_step(q, pi_b, boot), [[1.0, 0.0, 0.0]])


def test_pi_leq_b_keeps_better_bootstrapped_actions_at_their_behaviour_mass():
    q = np.array([[1.0, 4.0, 3.0, 2.0]])
    pi_b = np.array([[0.4, 0.1, 0.2, 0.3]])
    boot = np.array([[False, True, False, True]])
    # by Q: 1 (boot, keeps 0.1), 2 (free, takes 0.9); 3 and 0 get nothing
    np.testing.assert_allclose(pi_leq_b_spibb_step(q, pi_b, boot), [[0.0, 0.1, 0.9, 0.0]])
    # Π_b: 1 and 3 keep 0.1 and 0.3; the best free action 2 takes 0.6
    np.testing.assert_allclose(pi_b_spibb_step(q, pi_b, boot), [[0.0, 0.1, 0.6, 0.3]])


def test_all_bootstrapped_state_keeps_the_behaviour():
    q = np.array([[1.0, 2.0]])
    pi_b = np.array([[0.7, 0.3]])
    boot = np.ones((1, 2), dtype=bool)
    np.testing.assert_allclose(pi_b_spibb_step(q, pi_b, boot), pi_b)
    np.testing.assert_allclose(pi_leq_b_spibb_step(q, pi_b, boot), pi_b)


def test_soft_step_by_hand():
    q = np.array([[0.0, 1.0]])
    pi_b = np.array([[0.5, 0.5]])
    errors = np.array([[1.0, 1.0]])
    # budget 0.4: action 0 may give 0.4/(2·1) = 0.2, action 1 may take 0.2; e·|Δπ| = 0.4
    np.testing.assert_allclose(approx_soft_spibb_step(q, pi_b, pi_b, errors, 0.4), [[0.3, 0.7]])
    # an unvisited (infinite-error) action neither gives nor takes mass
    errors_inf = np.array([[np.inf, 1.0]])
    np.testing.assert_allclose(approx_soft_spibb_step(q, pi_b, pi_b, errors_inf, 0.4), pi_b)


def test_pair_errors():
    n = np.array([[0.0, 2.0], [8.0, 1.0]])
    e = pair_errors(n, delta=1.0)
    assert e[0, 0] == np.inf
    assert e[0, 1] == pytest.approx(np.sqrt(2 * np.log(8.0) / 2.0))


# --- whole methods on a hand-worked two-state batch -------------------------------------


def _hand_batch() -> Batch:
    """State 0: a0 → state 1 (r 0, 10×), a1 → end (r 0.5, 10×).
    State 1: a0 → end (r 1, 10×), a1 → end (r 3, 2×)."""
    rows = [(0, 0, 0.0, 1, False)] * 10 + [(0, 1, 0.5, 0, True)] * 10
    rows += [(1, 0, 1.0, 0, True)] * 10 + [(1, 1, 3.0, 0, True)] * 2
    s, a, r, n, t = (np.array(c) for c in zip(*rows, strict=True))
    return Batch.from_arrays(s, a, r, n, t, np.arange(len(rows)), n_states=2, n_actions=2)


UNIFORM = np.full((2, 2), 0.5)


def test_hand_batch_basic_rl():
    # γ = 0.5: Q(1, 1) = 3; Q(0, 0) = 0.5·3 = 1.5 > Q(0, 1) = 0.5
    pi = basic_rl(_hand_batch(), gamma=0.5, behaviour=UNIFORM).policy
    np.testing.assert_allclose(pi, [[1.0, 0.0], [0.0, 1.0]])


def test_hand_batch_pi_b_spibb():
    # N∧ = 5: (1, 1) is bootstrapped (2 visits) and keeps 0.5; (1, 0) takes 0.5: V(1) = 2;
    # then Q(0, 0) = 0.5·2 = 1 > 0.5.
    pi = pi_b_spibb(_hand_batch(), gamma=0.5, behaviour=UNIFORM, n_wedge=5).policy
    np.testing.assert_allclose(pi, [[1.0, 0.0], [0.5, 0.5]])


def test_hand_batch_pi_leq_b_spibb():
    # (1, 1) has the higher Q and is bootstrapped: it keeps 0.5, the free (1, 0) takes 0.5
    pi = pi_leq_b_spibb(_hand_batch(), gamma=0.5, behaviour=UNIFORM, n_wedge=5).policy
    np.testing.assert_allclose(pi, [[1.0, 0.0], [0.5, 0.5]])
    # with π_b(1, 1) = 0.1 it keeps only 0.1
    pi_b = np.array([[0.5, 0.5], [0.9, 0.1]])
    pi = pi_leq_b_spibb(_hand_batch(), gamma=0.5, behaviour=pi_b, n_wedge=5).policy
    np.testing.assert_allclose(pi, [[1.0, 0.0], [0.9, 0.1]])


def test_hand_batch_ramdp_penalises_the_rare_pair():
    # κ = 6: 3 − 6/√2 ≈ −1.24 < 1 − 6/√10 ≈ −0.90, so the rare pair is avoided;
    # κ = 4: 3 − 4/√2 ≈ 0.17 > 1 − 4/√10 ≈ −0.26, so it is still chosen
    pi = ramdp(_hand_batch(), gamma=0.5, behaviour=UNIFORM, kappa=6.0).policy
    np.testing.assert_allclose(pi[1], [1.0, 0.0])
    pi = ramdp(_hand_batch(), gamma=0.5, behaviour=UNIFORM, kappa=4.0).policy
    np.testing.assert_allclose(pi[1], [0.0, 1.0])


# --- limits on a Wet Chicken batch -------------------------------------------------------


@pytest.fixture(scope="module")
def wet_batch() -> Batch:
    return sample_batch(
        WetChicken(), wet_chicken_behaviour(), steps=3000, rng=np.random.default_rng(4)
    )


def test_infinite_n_wedge_returns_the_behaviour(wet_batch):
    pi_b = wet_chicken_behaviour()
    for method in (pi_b_spibb, pi_leq_b_spibb):
        pi = method(wet_batch, gamma=0.95, behaviour=pi_b, n_wedge=1e12).policy
        np.testing.assert_allclose(pi, pi_b, atol=1e-15)


def test_zero_n_wedge_is_basic_rl(wet_batch):
    pi_b = wet_chicken_behaviour()
    reference = basic_rl(wet_batch, gamma=0.95, behaviour=pi_b).policy
    for method in (pi_b_spibb, pi_leq_b_spibb):
        np.testing.assert_allclose(
            method(wet_batch, gamma=0.95, behaviour=pi_b, n_wedge=0).policy, reference
        )


def test_ramdp_without_penalty_is_basic_rl(wet_batch):
    reference = basic_rl(wet_batch, gamma=0.95).policy
    np.testing.assert_allclose(ramdp(wet_batch, gamma=0.95, kappa=0.0).policy, reference)


def test_soft_spibb_zero_budget_returns_the_behaviour(wet_batch):
    pi_b = wet_chicken_behaviour()
    pi = approx_soft_spibb(wet_batch, gamma=0.95, behaviour=pi_b, epsilon=0.0).policy
    np.testing.assert_allclose(pi, pi_b)


def test_soft_spibb_respects_its_budget(wet_batch):
    pi_b = wet_chicken_behaviour()
    pi = approx_soft_spibb(wet_batch, gamma=0.95, behaviour=pi_b, epsilon=0.7).policy
    n = np.zeros((25, 5))
    np.add.at(n, (wet_batch.state, wet_batch.action), 1.0)
    e = pair_errors(n)
    moved = np.abs(pi - pi_b)
    spent = (np.where(moved > 0, e, 0.0) * moved).sum(axis=1)
    assert np.all(spent <= 0.7 + 1e-12)
    assert not np.allclose(pi, pi_b)  # it did move
    np.testing.assert_allclose(pi.sum(axis=1), 1.0)


def test_default_behaviour_is_the_empirical_one(wet_batch):
    from core.improvement import empirical_behaviour

    a = pi_b_spibb(wet_batch, gamma=0.95, n_wedge=10).policy
    b = pi_b_spibb(wet_batch, gamma=0.95, n_wedge=10, behaviour=empirical_behaviour(wet_batch))
    np.testing.assert_array_equal(a, b.policy)


# --- basic RL against plain value iteration on the ML model, at thousands of cells -------


def _random_batch(rng, n_states, n_actions, n):
    s = rng.integers(n_states, size=n)
    a = rng.integers(n_actions, size=n)
    nxt = (s * 7 + a * 13 + rng.integers(4, size=n)) % n_states  # a few successors per pair
    r = rng.normal(size=n) + (nxt % 5)
    t = rng.random(n) < 0.02
    return Batch.from_arrays(s, a, r, nxt, t, np.zeros(n), n_states=n_states, n_actions=n_actions)


def test_basic_rl_matches_value_iteration_on_the_ml_model():
    n_states, n_actions, gamma = 2000, 3, 0.9
    batch = _random_batch(np.random.default_rng(0), n_states, n_actions, 12_000)
    pairs = batch.state * n_actions + batch.action
    n = np.bincount(pairs, minlength=n_states * n_actions).astype(float)
    live = ~batch.terminated
    p = sp.coo_matrix(
        (np.ones(live.sum()), (pairs[live], batch.next_state[live])),
        shape=(n_states * n_actions, n_states),
    ).tocsr()
    p = sp.diags(1.0 / np.maximum(n, 1.0)) @ p
    r = np.bincount(pairs, weights=batch.reward, minlength=n.size) / np.maximum(n, 1.0)
    v = np.zeros(n_states)
    for _ in range(400):  # 0.9^400 ≈ 5e-19
        v = (r + gamma * (p @ v)).reshape(n_states, n_actions).max(axis=1)
    pi = basic_rl(batch, gamma=gamma).policy
    # the value of basic RL's policy on the same model equals the optimum
    r_pi = (pi.ravel() * r).reshape(n_states, n_actions).sum(axis=1)
    w = sp.csr_matrix(
        (pi.ravel(), (np.repeat(np.arange(n_states), n_actions), np.arange(pi.size))),
        shape=(n_states, pi.size),
    )
    v_pi = np.zeros(n_states)
    p_pi = w @ p
    for _ in range(400):
        v_pi = r_pi + gamma * (p_pi @ v_pi)
    np.testing.assert_allclose(v_pi, v, atol=1e-8)


def test_registry_names_and_signature(wet_batch):
    assert set(REFERENCE_METHODS) >= {"basic-rl", "pi-b-spibb", "pi-leq-b-spibb", "soft-spibb"}
    for method in REFERENCE_METHODS.values():
        out = method(wet_batch, gamma=0.95, n_wedge=8, epsilon=0.5, kappa=0.1)
        np.testing.assert_allclose(out.policy.sum(axis=1), 1.0)
        assert out.guaranteed is None
