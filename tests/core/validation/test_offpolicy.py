import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from core import DirichletTransitions, MeanRewards, fit
from core.errors import SpecError
from core.improvement import Batch
from core.validation import off_policy_value, predict, segment, smoothed_behaviour
from tests.core.validation._toy import ToyMDP, chunks, random_mdp, random_policy, simulate

GAMMA = 0.9


def _truth(mdp: ToyMDP, pi, units) -> float:
    """Mean over the units of the exact V^π_{h_e}(s_e), by plain dynamic programming."""
    table = np.array([mdp.truncated_values(pi, GAMMA, h) for h in range(units.horizon.max() + 1)])
    return float(table[units.horizon, units.start].mean())


def _setting(seed: int, terminal: float = 0.1):
    rng = np.random.default_rng(seed)
    mdp = random_mdp(rng, 4, 2, terminal=terminal)
    pi_b = 0.3 + 0.4 * rng.random((4, 2))
    pi_b /= pi_b.sum(axis=1, keepdims=True)
    return rng, mdp, pi_b, random_policy(rng, 4, 2)


def test_per_decision_is_is_unbiased_over_many_data_sets():
    rng, mdp, pi_b, pi = _setting(21)
    n_sets, per_set = 3000, 5
    batch = simulate(mdp, pi_b, rng.integers(0, 4, n_sets * per_set), 8, rng, noise=0.5)
    table = np.array([mdp.truncated_values(pi, GAMMA, h) for h in range(9)])
    errors = []
    for units in chunks(segment(batch, 8), per_set):
        est = off_policy_value(units, pi, pi_b, gamma=GAMMA, rng=rng, weighted=False, n_bootstrap=1)
        errors.append(est.value - table[units.horizon, units.start].mean())
    errors = np.array(errors)
    assert abs(errors.mean()) < 4 * errors.std(ddof=1) / math.sqrt(errors.size)


def test_weighted_is_is_consistent_and_on_policy_gives_the_observed_return():
    rng, mdp, pi_b, pi = _setting(22)
    batch = simulate(mdp, pi_b, rng.integers(0, 4, 20_000), 8, rng, noise=0.5)
    units = segment(batch, 8)
    est = off_policy_value(units, pi, pi_b, gamma=GAMMA, rng=rng, n_bootstrap=200)
    assert est.method == "pdwis"
    truth = _truth(mdp, pi, units)
    assert est.delta_low < est.delta < est.delta_high
    half = (est.delta_high - est.delta_low) / 2
    assert abs(est.value - truth) < 2 * half  # a 90 % interval, so ~3.3σ
    same = off_policy_value(units, pi_b, pi_b, gamma=GAMMA, rng=rng, n_bootstrap=50)
    assert same.value == pytest.approx(units.returns(GAMMA).mean(), rel=1e-12)
    assert same.delta == pytest.approx(0.0, abs=1e-12)
    assert same.delta_high - same.delta_low < 1e-9


def _deterministic(rng: np.random.Generator) -> ToyMDP:
    s, a = 5, 2
    p = np.zeros((s * a, s + 1))
    p[np.arange(s * a), rng.integers(0, s + 1, s * a)] = 1.0  # some pairs terminate
    return ToyMDP(p, rng.normal(size=p.shape), a)


def test_doubly_robust_equals_the_exact_models_value_on_a_deterministic_plant():
    rng = np.random.default_rng(3)
    mdp = _deterministic(rng)
    pi_b = np.full((5, 2), 0.5)
    pi = random_policy(rng, 5, 2)
    batch = simulate(mdp, pi_b, rng.integers(0, 5, 40), 12, rng)
    units = segment(batch, 12)
    dr = off_policy_value(units, pi, pi_b, gamma=GAMMA, rng=rng, estimate=mdp.estimate())
    model = predict(mdp.estimate(), [pi], GAMMA, units.start, units.horizon)
    assert dr.method == "dr"
    assert dr.value == pytest.approx(model.mean, abs=1e-10)
    assert dr.value == pytest.approx(_truth(mdp, pi, units), abs=1e-10)
    wis = off_policy_value(units, pi, pi_b, gamma=GAMMA, rng=rng)
    assert abs(wis.value - model.mean) > 1e-3  # IS alone is noisy here: DR is not a copy of it


def test_doubly_robust_with_a_wrong_model_is_still_consistent():
    rng, mdp, pi_b, pi = _setting(24)
    other = random_mdp(rng, 4, 2, terminal=0.1)
    wrong = ToyMDP(0.5 * mdp.p + 0.5 * other.p, mdp.r + 0.5, 2)
    batch = simulate(mdp, pi_b, rng.integers(0, 4, 20_000), 8, rng, noise=0.5)
    units = segment(batch, 8)
    dr = off_policy_value(
        units, pi, pi_b, gamma=GAMMA, rng=rng, estimate=wrong.estimate(), n_bootstrap=200
    )
    truth = _truth(mdp, pi, units)
    model = predict(wrong.estimate(), [pi], GAMMA, units.start, units.horizon).mean
    half = (dr.delta_high - dr.delta_low) / 2
    assert abs(dr.value - truth) < 2 * half < abs(model - truth)


def test_smoothed_behaviour_is_positive_and_close_to_the_frequencies():
    batch = Batch.from_arrays(
        [0] * 9 + [1], [0] * 6 + [1] * 3 + [0], np.zeros(10), [0] * 10, n_states=3, n_actions=3
    )
    b = smoothed_behaviour(batch)
    assert_allclose(b.sum(axis=1), 1.0)
    assert b.min() > 0.0
    # cell 0: n = (6, 3, 0), pooled u = (8, 4, 1) / 13
    assert_allclose(b[0], (np.array([6, 3, 0]) + np.array([8, 4, 1]) / 13) / 10)
    assert_allclose(b[2], np.array([8, 4, 1]) / 13)  # unvisited cell: the pooled frequencies


def test_zero_behaviour_probability_at_a_logged_action_is_refused():
    rng, mdp, pi_b, pi = _setting(1)
    units = segment(simulate(mdp, pi_b, np.array([0, 1]), 5, rng), 5)
    zero = pi_b.copy()
    zero[units.state[0], units.action[0]] = 0.0
    with pytest.raises(SpecError, match="probability 0"):
        off_policy_value(units, pi, zero, gamma=GAMMA, rng=rng)


@pytest.mark.parametrize(("c", "k"), [(10.0, 1.0), (-300.0, 0.5)])
def test_gain_estimates_are_invariant_to_reward_offset_and_scale_on_a_continuing_log(c, k):
    rng, mdp, pi_b, pi = _setting(31, terminal=0.0)
    batch = simulate(mdp, pi_b, np.array([0]), 4000, rng, noise=0.5)
    moved_batch = Batch.from_arrays(
        batch.state,
        batch.action,
        k * (batch.reward + c),
        batch.next_state,
        n_states=4,
        n_actions=2,
    )
    results = []
    for b in (batch, moved_batch):
        units = segment(b, 10)
        est = fit(b.counts(), DirichletTransitions(0.0), MeanRewards())
        results.append(
            [
                off_policy_value(units, pi, pi_b, gamma=GAMMA, rng=np.random.default_rng(0), **kw)
                for kw in ({}, {"estimate": est})
            ]
        )
    for base, moved in zip(*results, strict=True):
        assert moved.delta == pytest.approx(k * base.delta, rel=1e-9)
        assert moved.delta_low == pytest.approx(k * base.delta_low, rel=1e-9)
        assert moved.delta_high == pytest.approx(k * base.delta_high, rel=1e-9)


def test_a_policy_the_log_never_shows_has_no_estimate_and_an_infinite_interval():
    rng, mdp, _, _ = _setting(2)
    batch = simulate(mdp, np.eye(2)[[0] * 4], rng.integers(0, 4, 50), 6, rng)
    units = segment(batch, 6)
    est = off_policy_value(
        units, np.eye(2)[[1] * 4], smoothed_behaviour(batch), gamma=GAMMA, rng=rng
    )
    assert math.isnan(est.value)
    assert math.isnan(est.delta)
    assert est.delta_low == -math.inf
    assert est.delta_high == math.inf
    assert est.effective_units == 0.0
