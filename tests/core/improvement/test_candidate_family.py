"""The candidate families of SigmaQ's method: Approx-Soft-SPIBB against the reference
implementation, the pessimistic-model candidates by hand."""

import numpy as np

from core import TransitionCounts
from core.improvement import approx_soft_spibb, empirical_behaviour, guaranteed_improvements
from core.improvement._candidates import soft_spibb_policy, spibb_policy
from core.improvement._model import fit_observed
from core.improvement._pessimistic import pessimistic_q, pessimistic_spibb_policy
from core.improvement.soft_spibb import pair_errors
from core.simulators import WetChicken, sample_batch, wet_chicken_behaviour


def _batch():
    return sample_batch(
        WetChicken(), wet_chicken_behaviour(), steps=20_000, rng=np.random.default_rng(3)
    )


def test_a_soft_candidate_equals_the_reference_policy_on_the_same_model():
    batch = _batch()
    # With π̂_b no policy puts mass on an untried pair, and elsewhere the α = 0 model is the
    # maximum-likelihood one (the two differ only on untried pairs).
    pi_b = empirical_behaviour(batch)
    visits = batch.action_counts()
    model = fit_observed(batch.counts(), alpha=0.0, gamma=0.95)
    for epsilon in (0.5, 2.0):
        ours = soft_spibb_policy(model, pi_b, pair_errors(visits), epsilon, gamma=0.95)
        theirs = approx_soft_spibb(batch, gamma=0.95, behaviour=pi_b, epsilon=epsilon).policy
        assert not np.allclose(ours, pi_b)  # the budget let it move
        np.testing.assert_allclose(ours, theirs, atol=1e-9)


def test_the_family_scores_both_ladders_and_corrects_for_all_of_them():
    batch = _batch()
    pi_b = wet_chicken_behaviour()
    start = np.zeros(25)
    start[0] = 1.0
    (res,) = guaranteed_improvements(
        batch,
        gamma=0.95,
        xis=[1.0],
        behaviour=pi_b,
        start=start,
        bootstrap=0,
        thresholds=(5, 50),
        epsilons=(0.5, 2.0),
        correction="union",
    )
    eps = sorted(c.epsilon for c in res.candidates if c.epsilon is not None)
    assert eps == [0.5, 2.0]
    assert all(c.threshold == 0 for c in res.candidates if c.epsilon is not None)
    families = {c.family for c in res.candidates}
    assert families <= {"pi-leq-b-spibb", "pessimistic-spibb", "approx-soft-spibb"}
    assert "approx-soft-spibb" in families
    k = len(res.candidates)
    assert k >= 3
    # ξ_K is the union bound over every scored candidate: 1 − Φ(ξ_K) = (1 − Φ(1))/K.
    from scipy.stats import norm

    np.testing.assert_allclose(norm.sf(res.xi_corrected) * k, norm.sf(1.0), rtol=1e-9)


# --- the candidates built on the pessimistic model ---------------------------------------


def _one_pair_counts():
    # One cell, one action, 4 self-loops with rewards 1, 2, 3, 2 (mean 2).
    return TransitionCounts.from_transitions(
        [0, 0, 0, 0],
        [0, 0, 0, 0],
        [0, 0, 0, 0],
        [1.0, 2.0, 3.0, 2.0],
        [False] * 4,
        n_states=1,
        n_actions=1,
    )


def test_the_pessimistic_backup_by_hand():
    est = fit_observed(_one_pair_counts(), alpha=0.5, gamma=0.9)
    pi = np.ones((1, 1))
    # V = (1 − m)(r + γ V) + m w  ⇒  V = ((1 − m) r + m w) / (1 − γ (1 − m)); Q = V here.
    for m, w in ((0.0, 0.0), (0.3, -5.0), (1.0, 7.0)):
        q = pessimistic_q(est, pi, np.array([m]), w, gamma=0.9)
        expected = ((1 - m) * 2.0 + m * w) / (1 - 0.9 * (1 - m))
        np.testing.assert_allclose(q, [[expected]], rtol=1e-12)


def test_no_unseen_mass_gives_the_plain_candidate():
    batch = _batch()
    pi_b = wet_chicken_behaviour()
    model = fit_observed(batch.counts(), alpha=0.5, gamma=0.95)
    n = batch.action_counts()
    boot = n < 5
    plain = spibb_policy(model, pi_b, boot, gamma=0.95)
    zero = np.zeros(n.size)
    np.testing.assert_array_equal(
        pessimistic_spibb_policy(model, pi_b, boot, zero, 0.0, gamma=0.95), plain
    )


def test_a_heavy_charge_on_a_thin_pair_makes_the_candidate_leave_it():
    batch = _batch()
    pi_b = wet_chicken_behaviour()
    model = fit_observed(batch.counts(), alpha=0.5, gamma=0.95)
    n = batch.action_counts()
    boot = np.zeros_like(n, dtype=bool)
    plain = spibb_policy(model, pi_b, boot, gamma=0.95)
    # Charge everything the plain greedy policy uses in cell 0 at a value far below any.
    mass = np.zeros(n.size)
    used = np.flatnonzero(plain[0] > 0)
    mass[used] = 1.0
    out = pessimistic_spibb_policy(model, pi_b, boot, mass, -1e3, gamma=0.95)
    assert np.all(out[0, used] == 0.0)
    np.testing.assert_allclose(out.sum(axis=1), 1.0)
