"""The result objects: frozen arrays, allowed actions, the reported evaluation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import core.solvers as solvers
import core.solvers._solve as solve_module
from core.solvers import STATUS_MESSAGES, Status, evaluate, solve
from tests.core.solvers._mdps import random_mdp

MDP = random_mdp(np.random.default_rng(2), 4, 3, alpha=0.3)


def test_the_public_names_are_sorted_constants_classes_functions() -> None:
    def kind(name: str) -> tuple[int, str]:
        return (0 if name.isupper() else 1 if name[0].isupper() else 2, name)

    assert solvers.__all__ == sorted(solvers.__all__, key=kind)


def test_every_status_has_one_message() -> None:
    assert set(STATUS_MESSAGES) == set(Status)
    assert len(set(STATUS_MESSAGES.values())) == len(Status)


def test_results_are_frozen_and_their_arrays_read_only() -> None:
    result = solve(MDP.estimate, xi=1.0, gamma=0.9)
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.xi = 2.0  # type: ignore[misc]
    for name in ("q", "sigma_q", "q_u", "policy", "v", "sigma_v", "residuals", "allowed"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(result, name)[...] = 0
    with pytest.raises(ValueError, match="read-only"):
        result.evaluation.q[0, 0] = 1.0


def test_result_fields_are_consistent() -> None:
    result = solve(MDP.estimate, xi=1.5, gamma=0.9)
    np.testing.assert_allclose(result.q_u, result.q - 1.5 * result.sigma_q, atol=0)
    np.testing.assert_allclose(result.v, (result.policy * result.q).sum(axis=1), atol=1e-10)
    assert result.confidence == pytest.approx(0.5 * math.erfc(-1.5 / math.sqrt(2)))
    assert (result.xi, result.gamma, result.method, result.policy_kind) == (
        1.5,
        0.9,
        "full",
        "stochastic",
    )
    assert result.nit == result.residuals.size
    # For the full method the guarantee is the method's own evaluation.
    np.testing.assert_allclose(result.evaluation.sigma_q, result.sigma_q, atol=1e-12)


def test_the_policy_never_uses_a_disallowed_action() -> None:
    allowed = np.ones((4, 3), dtype=bool)
    allowed[:, 0] = False
    allowed[2] = [False, False, True]
    for method in ("full", "diagonal", "diagonal-qm"):
        result = solve(MDP.estimate, xi=0.05, gamma=0.9, allowed=allowed, method=method)
        assert np.all(result.policy[~allowed] == 0.0)
        np.testing.assert_array_equal(result.allowed, allowed)
        assert result.policy[2, 2] == 1.0


def test_default_allowed_actions_come_from_the_supported_pairs() -> None:
    supported = np.ones(12, dtype=bool)
    supported[[0, 1]] = False  # state 0 keeps action 2 only
    supported[[3, 4, 5]] = False  # state 1 has no supported action: all are allowed
    est = dataclasses.replace(MDP.estimate, supported=supported)
    result = solve(est, xi=0.5, gamma=0.9)
    expected = supported.reshape(4, 3).copy()
    expected[1] = True
    np.testing.assert_array_equal(result.allowed, expected)
    assert result.policy[0, 2] == 1.0


def test_auto_reports_a_full_evaluation_up_to_the_size_limit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    result = solve(MDP.estimate, xi=1.0, gamma=0.9, method="diagonal")
    assert result.evaluation.method == "full"
    real = evaluate(MDP.estimate, result.policy, gamma=0.9)
    np.testing.assert_allclose(result.evaluation.sigma_q, real.sigma_q, atol=1e-12)
    assert result.evaluation.start_sigma == pytest.approx(real.start_sigma, abs=1e-12)
    monkeypatch.setattr(solve_module, "FULL_EVALUATION_MAX_STATES", 3)
    beyond = solve(MDP.estimate, xi=1.0, gamma=0.9, method="diagonal")
    assert beyond.evaluation.method == "diagonal"
    chosen = solve(MDP.estimate, xi=1.0, gamma=0.9, report_evaluation="diagonal")
    assert chosen.evaluation.method == "diagonal"


def test_start_distribution_enters_the_start_guarantee() -> None:
    d0 = np.array([0.7, 0.1, 0.1, 0.1])
    result = solve(MDP.estimate, xi=1.0, gamma=0.9, start=d0)
    assert result.evaluation.start_expected == pytest.approx(d0 @ result.evaluation.v)
    assert result.evaluation.start_guaranteed(1.0) == pytest.approx(
        result.evaluation.start_expected - result.evaluation.start_sigma
    )
