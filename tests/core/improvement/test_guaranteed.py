"""SigmaQ's improvement method: verdicts, the kept operation, invariance, the result fields."""

from __future__ import annotations

import numpy as np
import pytest

from core.improvement import Batch, empirical_behaviour
from core.improvement._guaranteed import guaranteed_improvement, guaranteed_improvements
from tests.core.improvement._random_mdp import random_mdp


def _data(seed: int, episodes: int):
    rng = np.random.default_rng(seed)
    mdp = random_mdp(rng)
    return mdp, mdp.sample(rng, episodes, 30)


def _transformed(batch: Batch, *, shift: float, scale: float, gamma: float) -> Batch:
    """Rewards ``k (r + c)``, with ``c/(1−γ)`` in all on a terminating step: every value moves
    to ``k (V + c/(1−γ))`` and the decision problem is unchanged."""
    add = np.where(batch.terminated, shift / (1.0 - gamma), shift)
    return Batch.from_arrays(
        batch.state,
        batch.action,
        scale * (batch.reward + add),
        batch.next_state,
        batch.terminated,
        batch.episode,
        n_states=batch.n_states,
        n_actions=batch.n_actions,
    )


@pytest.mark.parametrize(("shift", "scale"), [(10.0, 1.0), (-250.0, 1.0), (0.0, 7.5), (3.0, 0.01)])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_policy_and_verdict_are_invariant_to_reward_shifts_and_scalings(seed, shift, scale):
    mdp, batch = _data(seed, 15)
    xis = [0.0, 1.0, 2.0]
    base = guaranteed_improvements(batch, gamma=mdp.gamma, xis=xis, start=mdp.start)
    moved = guaranteed_improvements(
        _transformed(batch, shift=shift, scale=scale, gamma=mdp.gamma),
        gamma=mdp.gamma,
        xis=xis,
        start=mdp.start,
    )
    for b, m in zip(base, moved, strict=True):
        assert m.verdict == b.verdict
        np.testing.assert_allclose(m.policy, b.policy, atol=1e-9)
        np.testing.assert_array_equal(m.deferred, b.deferred)
        # ΔV is a difference of values: the shift cancels, the scale multiplies.
        assert m.expected == pytest.approx(scale * b.expected, rel=1e-7, abs=1e-9 * scale)
        assert m.sigma == pytest.approx(scale * b.sigma, rel=1e-7, abs=1e-9 * scale)


def test_without_a_guaranteed_gain_today_s_operation_is_kept_exactly():
    mdp, batch = _data(4, 2)
    result = guaranteed_improvements(batch, gamma=mdp.gamma, xis=[3.0], start=mdp.start)[0]
    assert result.verdict in {"not-better", "collect-more-data"}
    np.testing.assert_array_equal(result.policy, empirical_behaviour(batch))
    assert result.deferred.all()
    assert (result.expected, result.sigma, result.guaranteed) == (0.0, 0.0, 0.0)
    assert result.threshold is None


def test_collect_more_data_names_the_pairs_behind_the_best_candidates_variance():
    mdp, batch = _data(5, 40)
    sure, unsure = guaranteed_improvements(
        batch, gamma=mdp.gamma, xis=[0.0, 200.0], start=mdp.start
    )
    assert sure.verdict == "deploy"
    assert sure.best is not None
    assert sure.best.expected > 0
    assert unsure.verdict == "collect-more-data"
    shares = [share for _, _, share in unsure.collect_more_data]
    assert 0 < len(shares) <= 10
    assert shares == sorted(shares, reverse=True)
    assert sum(shares) <= 1.0 + 1e-12
    for cell, action, _ in unsure.collect_more_data:
        assert 0 <= cell < batch.n_states
        assert 0 <= action < batch.n_actions


def test_a_deployed_answer_fills_the_shared_contract_consistently():
    mdp, batch = _data(6, 60)
    result = guaranteed_improvements(batch, gamma=mdp.gamma, xis=[1.0], start=mdp.start)[0]
    assert result.verdict == "deploy"
    contract = result.to_improvement()
    assert contract.guaranteed == pytest.approx(
        result.expected - result.xi_corrected * result.sigma
    )
    # The union-bound correction over the K candidates raises ξ.
    assert result.xi_corrected > result.xi
    assert 0.5 < contract.probability <= 1.0
    np.testing.assert_allclose(contract.policy.sum(axis=1), 1.0)
    behaviour = empirical_behaviour(batch)
    np.testing.assert_array_equal(result.policy[result.deferred], behaviour[result.deferred])
    assert not result.deferred.all()
    single = guaranteed_improvement(batch, gamma=mdp.gamma, xi=1.0, start=mdp.start)
    np.testing.assert_array_equal(single.policy, result.policy)


def test_held_out_scoring_builds_on_one_part_and_scores_on_the_other():
    mdp, batch = _data(7, 60)
    result = guaranteed_improvements(
        batch, gamma=mdp.gamma, xis=[1.0], start=mdp.start, holdout=0.5
    )[0]
    assert result.verdict in {"deploy", "not-better", "collect-more-data"}
    np.testing.assert_allclose(result.policy.sum(axis=1), 1.0)
    with pytest.raises(ValueError, match="holdout"):
        guaranteed_improvements(batch, gamma=mdp.gamma, xis=[1.0], holdout=0.7)
