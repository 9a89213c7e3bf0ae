"""Which candidate with a positive bound is deployed (core.improvement._choice.decide)."""

from __future__ import annotations

import numpy as np
import pytest

from core.improvement._choice import Candidate, decide

_S, _A = 3, 2
_BEHAVIOUR = np.full((_S, _A), 0.5)
_VISITS = np.full((_S, _A), 10.0)


def _scored(threshold: int, expected: float, sigma: float, action: int):
    """A candidate that takes ``action`` in every cell, with its score and per-pair shares."""
    policy = np.zeros((_S, _A))
    policy[:, action] = 1.0
    score = Candidate(threshold, expected, 0.0, 0.0, sigma, float("nan"))
    return score, policy, np.zeros(_S, dtype=bool), np.full((_S, _A), sigma**2 / (_S * _A))


# At ξ_K = 2 the sure candidate's bound is 1.0 − 0.2 = 0.8, the bold one's 4.0 − 3.0 = 1.0,
# the third's 6.0 − 8.0 < 0: a bound that fails is never deployed, whatever its gain.
_SURE, _BOLD, _UNSURE = _scored(20, 1.0, 0.1, 0), _scored(5, 4.0, 1.5, 1), _scored(1, 6.0, 4.0, 1)


@pytest.mark.parametrize(
    ("candidates", "choose", "threshold", "guaranteed"),
    [
        ([_SURE, _BOLD, _UNSURE], "expected", 5, 1.0),
        ([_SURE, _BOLD, _UNSURE], "bound", 5, 1.0),
        ([_SURE, _scored(5, 4.0, 1.8, 1), _UNSURE], "expected", 5, 4.0 - 3.6),
        ([_SURE, _scored(5, 4.0, 1.8, 1), _UNSURE], "bound", 20, 0.8),
    ],
)
def test_the_largest_expected_gain_among_positive_bounds_is_deployed(
    candidates, choose, threshold, guaranteed
):
    result = decide(candidates, 1.0, 2.0, _BEHAVIOUR, _VISITS, n_states=_S, choose=choose)
    assert result.verdict == "deploy"
    assert result.threshold == threshold
    assert result.guaranteed == pytest.approx(guaranteed)
    assert result.expected == pytest.approx(
        next(c.expected for c, *_ in candidates if c.threshold == threshold)
    )


def test_no_positive_bound_keeps_today_s_operation_under_either_rule():
    candidates = [_scored(5, 1.0, 1.0, 1), _UNSURE]
    for choose in ("expected", "bound"):
        result = decide(candidates, 1.0, 2.0, _BEHAVIOUR, _VISITS, n_states=_S, choose=choose)
        assert result.verdict == "collect-more-data"
        assert result.expected == 0.0
        np.testing.assert_array_equal(result.policy, _BEHAVIOUR)
