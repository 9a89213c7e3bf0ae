"""The observed-successor model and the Π≤b-SPIBB candidates on hand-worked cases."""

from __future__ import annotations

import numpy as np
import pytest

from core import TransitionCounts
from core.improvement._candidates import constrained_greedy, spibb_policy
from core.improvement._model import fit_observed
from core.improvement._optimism import resample_counts


def _counts() -> TransitionCounts:
    # Cell 0, action 0: 3× to cell 1 (r = 1, 2, 3), 1× terminal (r = 5). Cell 1, action 1:
    # 2× to cell 0 (r = −1, −1). Untried: (0, 1), (1, 0).
    return TransitionCounts.from_transitions(
        [0, 0, 0, 0, 1, 1],
        [0, 0, 0, 0, 1, 1],
        [1, 1, 1, 0, 0, 0],
        [1.0, 2.0, 3.0, 5.0, -1.0, -1.0],
        [False, False, False, True, False, False],
        n_states=2,
        n_actions=2,
    )


def test_the_prior_sits_on_observed_successors_only():
    est = fit_observed(_counts(), alpha=0.5, gamma=0.9)
    p = est.P.toarray()
    # Row (0, 0): successors {1, terminal}, N = 4, m = 2: (3.5/5, 1.5/5); no mass on cell 0.
    np.testing.assert_allclose(p[0], [0.0, 0.7, 0.3])
    assert est.cov_scale[0] == pytest.approx(1.0 / 6.0)
    np.testing.assert_allclose(p[3], [1.0, 0.0, 0.0])  # (1, 1): N = 2, one successor
    assert est.r_mean[0] == pytest.approx(0.7 * 2.0 + 0.3 * 5.0)
    # Pooled noise: the triple (0,0)→1 has variance 1 with 2 dof, (1,1)→0 has 0 with 1 dof.
    assert est.p2_var_r[0] == pytest.approx(0.7**2 * (2.0 / 3.0) / 3.0 + 0.3**2 * (2.0 / 3.0))


def test_an_untried_pair_is_a_certain_self_loop_at_the_smallest_continuing_reward():
    est = fit_observed(_counts(), alpha=0.5, gamma=0.9)
    p = est.P.toarray()
    np.testing.assert_allclose(p[1], [1.0, 0.0, 0.0])  # (0, 1) stays in cell 0
    np.testing.assert_allclose(p[2], [0.0, 1.0, 0.0])  # (1, 0) stays in cell 1
    # Continuing triple means: 2 (cell 0 → 1) and −1 (cell 1 → 0); the terminating 5 is not
    # a per-step reward.
    np.testing.assert_allclose(est.r_mean[[1, 2]], -1.0)
    assert est.cov_scale[1] == 0.0
    assert est.p2_var_r[1] == 0.0


def test_the_constrained_greedy_step_caps_bootstrapped_pairs_at_the_behaviour():
    q = np.array([[3.0, 2.0, 1.0], [1.0, 2.0, 3.0], [0.0, 0.0, 0.0]])
    behaviour = np.array([[0.2, 0.5, 0.3], [0.6, 0.3, 0.1], [0.1, 0.2, 0.7]])
    boot = np.array([[True, False, False], [False, True, True], [True, True, True]])
    out = constrained_greedy(q, behaviour, boot)
    # Cell 0: best action 0 is bootstrapped (≤ 0.2), the rest to action 1.
    # Cell 1: actions 2 and 1 are bootstrapped (0.1, 0.3), the rest to action 0.
    # Cell 2: everything bootstrapped keeps the behaviour.
    np.testing.assert_allclose(out, [[0.2, 0.8, 0.0], [0.6, 0.3, 0.1], [0.1, 0.2, 0.7]])


def test_spibb_without_bootstrapping_is_the_greedy_optimum_of_the_model():
    est = fit_observed(_counts(), alpha=0.0, gamma=0.9)
    behaviour = np.full((2, 2), 0.5)
    policy = spibb_policy(est, behaviour, np.zeros((2, 2), dtype=bool), gamma=0.9)
    # Plain value iteration on the dense model picks the same actions.
    p, r = est.P.toarray(), est.r_mean
    v = np.zeros(3)
    for _ in range(2000):
        v[:2] = (r + 0.9 * p @ v).reshape(2, 2).max(axis=1)
    best = (r + 0.9 * p @ v).reshape(2, 2).argmax(axis=1)
    np.testing.assert_array_equal(policy, np.eye(2)[best])


def test_the_bootstrap_redraws_each_pair_s_total_over_its_observed_successors():
    counts = _counts()
    rng = np.random.default_rng(0)
    draws = [resample_counts(counts, alpha=0.5, rng=rng) for _ in range(4000)]
    for d in draws[:50]:
        np.testing.assert_array_equal(d.pair_counts(), counts.pair_counts())
        assert set(zip(d.rows(), d.indices, strict=True)) <= set(
            zip(counts.rows(), counts.indices, strict=True)
        )
    # Row (0, 0): 4 draws over {cell 1, terminal} with p = (0.7, 0.3) (α = 0.5 per successor).
    to_cell_1 = [d.count[(d.rows() == 0) & (d.indices == 1)].sum() for d in draws]
    assert np.mean(to_cell_1) == pytest.approx(4 * 0.7, abs=0.05)
