"""Invariants on random small MDPs (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.solvers import evaluate, solve
from tests.core.solvers._mdps import from_counts

SETTINGS = settings(max_examples=25, deadline=None)


@st.composite
def problems(draw: st.DrawFn) -> tuple:
    n_states = draw(st.integers(1, 4))
    n_actions = draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n, m = n_states * n_actions, n_states + 1
    counts = rng.integers(0, 5, size=(n, m)) * (rng.random((n, m)) < 0.6)
    counts[counts.sum(axis=1) == 0, 0] = 1
    mean = rng.normal(size=(n, m))
    alpha = draw(st.sampled_from([0.0, 0.5]))
    return counts.astype(float), mean, n_actions, alpha


def _mdp(counts, mean, n_actions, alpha, scale: float = 1.0):
    # Frequentist-like data scaled by k: P̂ and R̂ stay, their variances shrink.
    return from_counts(
        scale * counts, mean, 1.0 / (scale * counts + 1.0), n_actions=n_actions, alpha=alpha
    )


@pytest.mark.filterwarnings("ignore::core.solvers.QModificationWarning")
@SETTINGS
@given(
    problems(),
    st.sampled_from([-1.0, 0.0, 0.7, 2.0]),
    st.sampled_from(["full", "diagonal", "diagonal-qm"]),
)
def test_policies_are_distributions_and_sigmas_are_non_negative(problem, xi, method) -> None:
    mdp = _mdp(*problem)
    result = solve(mdp.estimate, xi=xi, gamma=0.7, method=method)
    assert np.all(result.policy >= 0.0)
    np.testing.assert_allclose(result.policy.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(result.policy[~result.allowed] == 0.0)
    assert np.all(result.sigma_q >= 0.0)
    assert np.all(result.evaluation.sigma_q >= 0.0)
    assert result.evaluation.start_sigma >= 0.0


@SETTINGS
@given(problems(), st.sampled_from([2.0, 10.0]), st.sampled_from(["full", "diagonal"]))
def test_more_data_of_the_same_mdp_gives_smaller_sigma(problem, k, method) -> None:
    counts, mean, n_actions, _ = problem
    small = _mdp(counts, mean, n_actions, 0.0)
    large = _mdp(counts, mean, n_actions, 0.0, scale=k)
    n_states = counts.shape[1] - 1
    pi = np.random.default_rng(0).dirichlet(np.ones(n_actions), size=n_states)
    before = evaluate(small.estimate, pi, gamma=0.8, method=method)
    after = evaluate(large.estimate, pi, gamma=0.8, method=method)
    np.testing.assert_allclose(after.q, before.q, atol=1e-10)
    assert np.all(after.sigma_q <= before.sigma_q + 1e-12)
    assert np.all(after.sigma_q.max() < before.sigma_q.max())
    # At ξ = 0 the solved policy does not depend on σ, so the same holds for the solve.
    solved_before = solve(small.estimate, xi=0.0, gamma=0.8, method=method)
    solved_after = solve(large.estimate, xi=0.0, gamma=0.8, method=method)
    np.testing.assert_array_equal(solved_after.policy, solved_before.policy)
    assert np.all(solved_after.sigma_q <= solved_before.sigma_q + 1e-12)
