"""Solves and evaluations run with one BLAS thread and restore the libraries' settings."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from core.solvers import evaluate, solve
from tests.core.solvers._mdps import random_mdp


def _blas_threads() -> list[int]:
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


def test_a_solve_runs_with_one_blas_thread_and_restores_the_setting() -> None:
    mdp = random_mdp(np.random.default_rng(0), 3, 2, alpha=0.5, max_count=4)
    inside: list[list[int]] = []
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        if not before:
            pytest.fail("no BLAS library is loaded: numpy and scipy bring OpenBLAS")
        solve(mdp.estimate, xi=1.0, gamma=0.9, callback=lambda i, r: inside.append(_blas_threads()))
        after = _blas_threads()
    assert inside
    assert all(threads == [1] * len(before) for threads in inside)
    assert after == before


def test_an_evaluation_restores_the_blas_setting() -> None:
    mdp = random_mdp(np.random.default_rng(1), 3, 2, alpha=0.5, max_count=4)
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        evaluate(mdp.estimate, np.full((3, 2), 0.5), gamma=0.9)
        assert _blas_threads() == before
