import numpy as np
import pytest

from core import DirichletTransitions, MeanRewards, fit
from core.improvement import Batch
from core.validation import (
    Claim,
    OffPolicyValue,
    claim_on_units,
    holdout,
    improvement_status,
    predict,
    segment,
    smoothed_behaviour,
    validate,
)
from tests.core.validation._toy import random_mdp, simulate


def _ope(low: float, high: float, units: int = 40) -> OffPolicyValue:
    return OffPolicyValue("dr", 10.0, 9.0, (low + high) / 2, low, high, 0.9, units, 30, 20.0)


@pytest.mark.parametrize(
    ("claim", "interval", "status"),
    [
        (Claim(2.0, 0.5, 1.0), (0.4, 3.0), "validated"),  # data show a gain, claim inside
        (Claim(2.0, 0.5, 1.0), (0.1, 0.9), "contradicted"),  # data rule out the guarantee
        (Claim(2.0, 0.5, 1.0), (-3.0, -0.5), "contradicted"),  # a loss where a gain is claimed
        (Claim(2.0, 0.5, 1.0), (-1.0, 4.0), "not-validated"),  # too wide to tell
        (Claim(0.5, 1.0, -1.5), (-2.0, -0.2), "contradicted"),  # loss vs an expected gain
        (Claim(-0.5, 0.2, -0.9), (-0.8, -0.1), "not-validated"),  # no gain claimed, none seen
        (Claim(0.3, 0.4, -0.5), (0.2, 5.0), "validated"),  # data alone show the gain
    ],
)
def test_status_rules_on_constructed_cases(claim, interval, status):
    found, text = improvement_status(claim, _ope(*interval))
    assert found == status
    assert text.lower().startswith(status.replace("-", " "))
    assert f"{interval[0]:+.4g}" in text


def test_too_few_held_out_units_cannot_validate():
    found, text = improvement_status(Claim(5.0, 0.1, 4.8), _ope(4.0, 6.0, units=1))
    assert found == "not-validated"
    assert "only 1" in text


def test_validate_runs_end_to_end_on_a_held_out_split():
    rng = np.random.default_rng(4)
    mdp = random_mdp(rng, 4, 2, terminal=0.0)
    pi_b = np.full((4, 2), 0.5)
    batch = simulate(mdp, pi_b, np.array([0]), 20_000, rng, noise=0.3)  # one continuing log
    split = holdout(batch, 20, rng)
    est = fit(split.train.counts(), DirichletTransitions(0.0), MeanRewards())
    q = np.array([mdp.truncated_values(np.eye(2)[[a] * 4], 0.95, 20) for a in (0, 1)])
    better = 0.8 * np.eye(2)[q.argmax(axis=0)] + 0.1  # mostly the better constant action
    result = validate(est, better, split, gamma=0.95, xi=2.0, rng=rng)
    assert result.model_check.applicable
    assert result.model_check.passed
    assert 3 <= result.horizon <= 20
    assert result.doubly_robust.horizon == result.horizon
    assert result.doubly_robust.effective_units >= 30
    pi_hat = smoothed_behaviour(split.train)
    short = segment(split.validation, result.horizon)
    claim = claim_on_units(est, better, pi_hat, short, gamma=0.95, xi=2.0)
    assert claim == result.claim
    both = (
        predict(est, [better], 0.95, short.start, short.horizon).mean
        - predict(est, [pi_hat], 0.95, short.start, short.horizon).mean
    )
    assert claim.expected == pytest.approx(both, rel=1e-12)
    assert result.status in ("validated", "not-validated")  # the model is right
    assert result.description.lower().startswith(result.status.replace("-", " "))


def test_validate_says_so_when_the_log_never_shows_the_policys_actions():
    rng = np.random.default_rng(5)
    mdp = random_mdp(rng, 4, 2, terminal=0.0)
    batch = simulate(mdp, np.eye(2)[[0] * 4], np.array([0]), 3000, rng)  # always action 0
    split = holdout(batch, 20, rng)
    est = fit(split.train.counts(), DirichletTransitions(1.0), MeanRewards())
    result = validate(est, np.eye(2)[[1] * 4], split, gamma=0.95, xi=1.0, rng=rng)
    assert result.status == "not-validated"
    assert result.horizon == 0
    assert result.doubly_robust is None


def test_validation_outcome_is_invariant_to_reward_offset_and_scale():
    rng = np.random.default_rng(8)
    mdp = random_mdp(rng, 4, 2, terminal=0.0)
    batch = simulate(mdp, np.full((4, 2), 0.5), np.array([0]), 8000, rng, noise=0.3)
    policy = 0.8 * np.eye(2)[rng.integers(0, 2, 4)] + 0.1
    results = []
    for c, k in ((0.0, 1.0), (25.0, 1.0), (-7.0, 4.0)):
        moved = Batch.from_arrays(
            batch.state,
            batch.action,
            k * (batch.reward + c),
            batch.next_state,
            n_states=4,
            n_actions=2,
        )
        split = holdout(moved, 20, np.random.default_rng(1))
        est = fit(split.train.counts(), DirichletTransitions(0.0), MeanRewards())
        result = validate(est, policy, split, gamma=0.95, xi=1.0, rng=np.random.default_rng(2))
        results.append((k, result))
    _, base = results[0]
    for k, result in results[1:]:
        assert result.status == base.status
        assert result.horizon == base.horizon
        assert result.model_check.z == pytest.approx(base.model_check.z, rel=1e-8)
        assert result.claim.expected == pytest.approx(k * base.claim.expected, rel=1e-8)
        assert result.claim.sigma == pytest.approx(k * base.claim.sigma, rel=1e-8)
        assert result.doubly_robust.delta_low == pytest.approx(
            k * base.doubly_robust.delta_low, rel=1e-8
        )
