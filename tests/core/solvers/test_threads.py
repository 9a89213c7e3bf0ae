"""Solves and evaluations beyond 64 states run with one BLAS thread and restore the setting."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from core.solvers import evaluate, solve
from tests.core.solvers._mdps import random_mdp

# Just above the size up to which solves run without the limit (core.solvers._threads).
_LIMITED_STATES = 65


def _blas_threads() -> list[int]:
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


def _threads_seen_by_the_callback(n_states: int) -> tuple[list[int], list[list[int]], list[int]]:
    mdp = random_mdp(np.random.default_rng(0), n_states, 2, alpha=0.5, max_count=4)
    inside: list[list[int]] = []
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        if not before:
            pytest.fail("no BLAS library is loaded: numpy and scipy bring OpenBLAS")
        solve(
            mdp.estimate,
            xi=1.0,
            gamma=0.9,
            method="diagonal",
            callback=lambda i, r: inside.append(_blas_threads()),
        )
        after = _blas_threads()
    assert inside
    return before, inside, after


def test_a_solve_runs_with_one_blas_thread_and_restores_the_setting() -> None:
    before, inside, after = _threads_seen_by_the_callback(_LIMITED_STATES)
    assert all(threads == [1] * len(before) for threads in inside)
    assert after == before


def test_a_small_solve_leaves_the_blas_setting_alone() -> None:
    before, inside, after = _threads_seen_by_the_callback(_LIMITED_STATES - 1)
    assert before == [2] * len(before)
    assert all(threads == before for threads in inside)
    assert after == before


def test_the_estimate_may_be_passed_by_keyword() -> None:
    mdp = random_mdp(np.random.default_rng(2), _LIMITED_STATES, 2, alpha=0.5, max_count=4)
    inside: list[list[int]] = []
    with threadpool_limits(limits=2, user_api="blas"):
        result = solve(
            estimate=mdp.estimate,
            xi=1.0,
            gamma=0.9,
            method="diagonal",
            callback=lambda i, r: inside.append(_blas_threads()),
        )
    assert result.converged
    assert inside
    assert all(set(threads) == {1} for threads in inside)
    evaluation = evaluate(estimate=mdp.estimate, policy=result.policy, gamma=0.9)
    np.testing.assert_allclose(evaluation.q, result.evaluation.q, rtol=1e-12)


def test_an_evaluation_restores_the_blas_setting() -> None:
    mdp = random_mdp(np.random.default_rng(1), _LIMITED_STATES, 2, alpha=0.5, max_count=4)
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        evaluate(mdp.estimate, np.full((_LIMITED_STATES, 2), 0.5), gamma=0.9)
        assert _blas_threads() == before
