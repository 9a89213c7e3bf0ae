"""Deferral: a deferred cell is run by the operators, so the TRUE π_b acts there."""

from __future__ import annotations

import numpy as np
import pytest

from core.improvement import Improvement, empirical_behaviour, guaranteed_improvements
from tests.core.improvement._random_mdp import random_mdp


def test_acting_replaces_exactly_the_deferred_rows_by_the_true_behaviour():
    policy = np.array([[0.5, 0.5], [1.0, 0.0], [0.2, 0.8]])
    true_b = np.array([[0.9, 0.1], [0.3, 0.7], [0.6, 0.4]])
    imp = Improvement(policy=policy, deferred=np.array([True, False, True]))
    np.testing.assert_array_equal(imp.acting(true_b), [[0.9, 0.1], [1.0, 0.0], [0.6, 0.4]])


def test_a_method_without_deferral_acts_as_returned():
    policy = np.array([[0.5, 0.5], [1.0, 0.0]])
    out = Improvement(policy=policy).acting(np.full((2, 2), 0.5))
    np.testing.assert_array_equal(out, policy)


def test_acting_rejects_a_behaviour_of_another_shape():
    imp = Improvement(policy=np.full((2, 2), 0.5), deferred=np.array([True, False]))
    with pytest.raises(ValueError, match="must match"):
        imp.acting(np.full((3, 2), 0.5))


def test_keeping_today_s_operation_with_an_estimated_behaviour_is_zero_gain_exactly():
    # With π̂_b estimated from 2 episodes, π̂_b ≠ π_b; the kept answer must still be worth
    # exactly V^πb once its deferred cells are run by the operators.
    rng = np.random.default_rng(4)
    mdp = random_mdp(rng)
    batch = mdp.sample(rng, 2, 30)
    result = guaranteed_improvements(batch, gamma=mdp.gamma, xis=[3.0], start=mdp.start)[0]
    assert result.verdict != "deploy"
    estimated = empirical_behaviour(batch)
    assert not np.allclose(estimated, mdp.behaviour)
    imp = result.to_improvement()
    assert mdp.value(imp.acting(mdp.behaviour)) == mdp.value(mdp.behaviour)
    assert abs(mdp.value(imp.policy) - mdp.value(mdp.behaviour)) > 1e-9


def test_a_deployed_answer_defers_only_the_cells_where_it_is_the_operators_distribution():
    rng = np.random.default_rng(0)
    mdp = random_mdp(rng)
    batch = mdp.sample(rng, 400, 30)
    result = guaranteed_improvements(batch, gamma=mdp.gamma, xis=[0.0], start=mdp.start)[0]
    assert result.verdict == "deploy"
    imp = result.to_improvement()
    assert imp.deferred is not None
    assert not imp.deferred.all()
    acting = imp.acting(mdp.behaviour)
    np.testing.assert_array_equal(acting[~imp.deferred], result.policy[~imp.deferred])
    np.testing.assert_array_equal(acting[imp.deferred], mdp.behaviour[imp.deferred])
