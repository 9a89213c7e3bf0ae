import numpy as np
import pytest

from core import DirichletTransitions, MeanRewards, fit
from core.improvement import Batch, empirical_behaviour
from core.validation import check_model, holdout, segment
from tests.core.validation._toy import ToyMDP, chunks, random_mdp, random_policy, simulate

GAMMA = 0.95


def _continuing(mdp: ToyMDP, pi, length: int, seed: int) -> Batch:
    return simulate(mdp, pi, np.array([0]), length, np.random.default_rng(seed), noise=0.3)


def _reshaped(batch: Batch, c: float, k: float) -> Batch:
    extra = np.where(batch.terminated, c * GAMMA / (1 - GAMMA), 0.0)
    return Batch.from_arrays(
        batch.state,
        batch.action,
        k * (batch.reward + c + extra),
        batch.next_state,
        batch.terminated,
        batch.episode,
        n_states=batch.n_states,
        n_actions=batch.n_actions,
    )


def _held_out_check(batch: Batch, horizon: int):
    split = holdout(batch, horizon, np.random.default_rng(0), every=3)
    est = fit(split.train.counts(), DirichletTransitions(0.0), MeanRewards())
    pi_b = empirical_behaviour(split.train)
    return check_model(est, pi_b, split.validation_units, gamma=GAMMA, sample="held-out")


@pytest.mark.parametrize(("c", "k"), [(10.0, 1.0), (-250.0, 1.0), (0.0, 3.0), (40.0, 0.01)])
def test_outcome_is_invariant_to_reward_offset_and_scale_on_a_continuing_log(c, k):
    rng = np.random.default_rng(2)
    mdp = random_mdp(rng, 6, 2, terminal=0.0)
    batch = _continuing(mdp, random_policy(rng, 6, 2), 3000, 4)
    base = _held_out_check(batch, 60)
    moved = _held_out_check(_reshaped(batch, c, k), 60)
    assert base.applicable
    assert base.units == moved.units > 10
    assert moved.passed == base.passed
    assert moved.z == pytest.approx(base.z, rel=1e-8, abs=1e-10)
    assert moved.predicted_sigma == pytest.approx(k * base.predicted_sigma, rel=1e-8)
    assert moved.observed_mean - k * base.observed_mean == pytest.approx(
        k * c * (1 - GAMMA**60) / (1 - GAMMA),
        rel=1e-3,  # mostly full 60-step segments
    )


def test_outcome_is_invariant_to_reward_offset_on_terminating_episodes():
    rng = np.random.default_rng(7)
    mdp = random_mdp(rng, 5, 2, terminal=0.3)  # every episode ends long before its horizon
    batch = simulate(mdp, random_policy(rng, 5, 2), rng.integers(0, 5, 600), 200, rng)
    assert batch.terminated.sum() == 600
    base = _held_out_check(batch, 200)
    for c, k in ((10.0, 1.0), (-50.0, 2.0)):
        moved = _held_out_check(_reshaped(batch, c, k), 200)
        assert moved.z == pytest.approx(base.z, rel=1e-6)
        assert moved.passed == base.passed


def _datasets(mdp: ToyMDP, pi, n_sets: int, per_set: int, length: int, seed: int):
    rng = np.random.default_rng(seed)
    big = simulate(mdp, pi, rng.integers(0, mdp.n_states, n_sets * per_set), length, rng, noise=1)
    return chunks(segment(big, length), per_set)


def test_true_model_passes_at_the_nominal_rate():
    rng = np.random.default_rng(11)
    mdp = random_mdp(rng, 5, 2, terminal=0.05)
    pi = random_policy(rng, 5, 2)
    exact = mdp.estimate()
    z = np.array(
        [
            check_model(exact, pi, units, gamma=GAMMA, sample="held-out").z
            for units in _datasets(mdp, pi, 400, 40, 30, 12)
        ]
    )
    # |z| > 1.96 in 5 % of data sets (t with 39 dof: 5.7 %); binomial 3σ band around it
    assert 8 <= int((np.abs(z) > 1.96).sum()) <= 38
    assert int((np.abs(z) > 3.0).sum()) <= 5  # nominal 0.27 %: about 1 of 400


def test_a_wrong_model_fails_and_the_true_one_passes():
    rng = np.random.default_rng(13)
    mdp = random_mdp(rng, 5, 2, terminal=0.05)
    other = random_mdp(rng, 5, 2, terminal=0.05)
    wrong = ToyMDP(0.6 * mdp.p + 0.4 * other.p, mdp.r, 2)
    pi = random_policy(rng, 5, 2)
    units = next(_datasets(mdp, pi, 1, 500, 30, 14))
    good = check_model(mdp.estimate(), pi, units, gamma=GAMMA, sample="held-out")
    bad = check_model(wrong.estimate(), pi, units, gamma=GAMMA, sample="held-out")
    assert good.passed
    assert not bad.passed
    assert "DISAGREES" in bad.description


def test_too_few_units_is_not_applicable():
    rng = np.random.default_rng(1)
    mdp = random_mdp(rng, 3, 2)
    units = next(_datasets(mdp, np.full((3, 2), 0.5), 1, 1, 10, 2))
    check = check_model(
        mdp.estimate(), np.full((3, 2), 0.5), units, gamma=GAMMA, sample="in-sample"
    )
    assert not check.applicable
    assert check.passed is None


def test_the_check_fails_on_a_coarse_grid_of_a_process_that_is_not_markov_on_it():
    # A ring of 6 fine states, moved on w.p. 0.9; reward 1 in fine states 2 and 3. The grid
    # sees pairs of fine states, and every 5-step episode starts in fine state 0: the grid's Markov
    # model mixes fine states 0 and 1 in cell 0 as the log visits them, which episodes that
    # always start at 0 do not.
    ring = np.zeros((6, 7))
    ring[np.arange(6), (np.arange(6) + 1) % 6] = 0.9
    ring[np.arange(6), np.arange(6)] = 0.1
    reward = np.zeros((6, 7))
    reward[:, [2, 3]] = 1.0
    fine = ToyMDP(ring, reward, 1)
    rng = np.random.default_rng(17)
    log = simulate(fine, np.ones((6, 1)), np.zeros(3000, dtype=np.int64), 5, rng, noise=0.1)
    coarse = Batch.from_arrays(
        log.state // 2,
        log.action,
        log.reward,
        log.next_state // 2,
        log.terminated,
        log.episode,
        n_states=3,
        n_actions=1,
    )
    split = holdout(coarse, 5, np.random.default_rng(0), every=3)
    est = fit(split.train.counts(), DirichletTransitions(0.0), MeanRewards())
    check = check_model(
        est, np.ones((3, 1)), split.validation_units, gamma=GAMMA, sample="held-out"
    )
    assert not check.passed
    assert abs(check.z) > 5
    # The same log on the fine grid, where it is Markov, passes.
    split = holdout(log, 5, np.random.default_rng(0), every=3)
    est = fit(split.train.counts(), DirichletTransitions(0.0), MeanRewards())
    check = check_model(
        est, np.ones((6, 1)), split.validation_units, gamma=GAMMA, sample="held-out"
    )
    assert check.passed
