"""solve and evaluate reject bad arguments with SolverError naming the actual value."""

from __future__ import annotations

import re

import numpy as np
import pytest

import core.solvers._validation as validation_module
from core.errors import SolverError
from core.solvers import evaluate, solve
from tests.core.solvers._mdps import random_mdp

EST = random_mdp(np.random.default_rng(0), 3, 2).estimate


def _raises(msg: str):
    return pytest.raises(SolverError, match=f"^{re.escape(msg)}$")


@pytest.mark.parametrize(
    ("kwargs", "msg"),
    [
        ({"gamma": 1.0}, "gamma must lie in the open interval (0, 1), got 1.0"),
        ({"gamma": 0}, "gamma must lie in the open interval (0, 1), got 0"),
        ({"gamma": float("nan")}, "gamma must lie in the open interval (0, 1), got nan"),
        ({"xi": float("inf")}, "xi must be a finite number, got inf"),
        ({"xi": "1"}, "xi must be a finite number, got '1'"),
        ({"tol": 0.0}, "tol must be a positive finite number, got 0.0"),
        ({"tol": -1e-3}, "tol must be a positive finite number, got -0.001"),
        ({"max_iter": 0}, "max_iter must be an integer of at least 1, got 0"),
        ({"max_iter": 2.5}, "max_iter must be an integer of at least 1, got 2.5"),
        (
            {"method": "dense"},
            "method must be one of 'full', 'diagonal', 'diagonal-qm', got 'dense'",
        ),
        (
            {"policy": "greedy"},
            "policy must be one of 'stochastic', 'deterministic', got 'greedy'",
        ),
        (
            {"report_evaluation": "none"},
            "report_evaluation must be one of 'auto', 'full', 'diagonal', got 'none'",
        ),
        (
            {"schedule": "fastest"},
            "schedule must be one of 'auto', 'fast', 'harmonic', got 'fastest'",
        ),
        (
            {"schedule": "harmonic", "policy": "deterministic"},
            "schedule='harmonic' applies to stochastic policies of the full or diagonal "
            "method, got policy='deterministic' and method='full'",
        ),
        (
            {"allowed": np.ones((3, 3), dtype=bool)},
            "allowed must have shape (S, A) = (3, 2), got (3, 3)",
        ),
        (
            {"allowed": np.ones((3, 2))},
            "allowed must be a boolean array, got dtype 'float64'",
        ),
        (
            {"allowed": np.array([[True, True], [False, False], [False, False]])},
            "allowed must allow at least one action in every state, "
            "found none in state 1 (2 state(s) in all)",
        ),
        ({"start": np.ones(2) / 2}, "start must have shape (S,) = (3,), got (2,)"),
        (
            {"start": np.array([1.5, -0.5, 0.0])},
            "start must be finite and non-negative, found minimum -0.5",
        ),
        ({"start": np.array([0.5, 0.25, 0.125])}, "start must sum to 1, got a sum of 0.875"),
        (
            {"initial_policy": np.ones((2, 2)) / 2},
            "initial_policy must have shape (S, A) = (3, 2), got (2, 2)",
        ),
        (
            {"initial_policy": np.array([[1.0, 0.0], [0.5, 0.6], [0.0, 1.0]])},
            "initial_policy rows must sum to 1, row 1 sums to 1.1",
        ),
        (
            {"initial_policy": np.full((3, 2), 0.5), "schedule": "harmonic"},
            "initial_policy applies to the fast and deterministic schedules of the full or "
            "diagonal method, got schedule='harmonic' and method='full'",
        ),
        (
            {"initial_policy": np.full((3, 2), 0.5), "method": "diagonal-qm"},
            "initial_policy applies to the fast and deterministic schedules of the full or "
            "diagonal method, got schedule='auto' and method='diagonal-qm'",
        ),
    ],
)
def test_solve_rejects_bad_arguments(kwargs: dict, msg: str) -> None:
    arguments = {"xi": 1.0, "gamma": 0.9} | kwargs
    with _raises(msg):
        solve(EST, **arguments)


@pytest.mark.parametrize(
    ("kwargs", "msg"),
    [
        ({"gamma": 1.5}, "gamma must lie in the open interval (0, 1), got 1.5"),
        ({"method": "diagonal-qm"}, "method must be one of 'full', 'diagonal', got 'diagonal-qm'"),
        ({"policy": np.ones((3, 3)) / 3}, "policy must have shape (S, A) = (3, 2), got (3, 3)"),
        (
            {"policy": np.array([[1.0, 0.0], [0.5, 0.6], [0.0, 1.0]])},
            "policy rows must sum to 1, row 1 sums to 1.1",
        ),
        (
            {"policy": np.array([[1.5, -0.5], [0.5, 0.5], [0.0, 1.0]])},
            "policy must be finite and non-negative, found minimum -0.5",
        ),
    ],
)
def test_evaluate_rejects_bad_arguments(kwargs: dict, msg: str) -> None:
    arguments = {"policy": np.full((3, 2), 0.5), "gamma": 0.9} | kwargs
    with _raises(msg):
        evaluate(EST, arguments.pop("policy"), **arguments)


def test_full_matrix_beyond_the_size_limit_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(validation_module, "FULL_EVALUATION_MAX_STATES", 2)
    msg = (
        "method='full' needs S <= 2 states (dense S×S work within ~2 GB), got S = 3; "
        "use the diagonal method or evaluation"
    )
    with _raises(msg) as info:
        solve(EST, xi=1.0, gamma=0.9)
    assert info.value.fields["limit"] == 2
    with _raises(msg.replace("method='full'", "report_evaluation='full'")):
        solve(EST, xi=1.0, gamma=0.9, method="diagonal", report_evaluation="full")
    with _raises(msg.replace("method='full'", "a full-matrix evaluation")):
        evaluate(EST, np.full((3, 2), 0.5), gamma=0.9)


def test_errors_carry_the_argument_and_value_as_fields() -> None:
    with pytest.raises(SolverError) as info:
        solve(EST, xi=1.0, gamma=2.0)
    assert info.value.fields == {"argument": "gamma", "found": "2.0"}
