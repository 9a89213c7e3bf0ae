"""The unseen-successor mass of the allowance, on hand-worked pairs."""

from __future__ import annotations

import math

import numpy as np

from core import TransitionCounts
from core.improvement._allowance import successor_tallies, unseen_mass


def test_hand_worked_pairs():
    # N:   untried; 1× (one singleton); 2× the same successor; 3× three different successors;
    #      10× with successor counts (3, 2, 2, 1, 1, 1); 10× with (5, 5).
    visits = np.array([0.0, 1.0, 2.0, 3.0, 10.0, 10.0])
    tallies = np.array([[0, 0], [1, 0], [0, 1], [3, 0], [3, 2], [0, 0]], dtype=float)
    beta = 0.25
    # Pair 5: Good–Turing 3/10 less √(3·0.7 + 2·2)/10 = √6.1/10 ≈ 0.2470 → 0.0530 > β/(N+β).
    expected = [
        0.0,
        1.0,  # Good–Turing 1/1 with error √(1·0 + 0) = 0: all mass may be unseen
        0.25 / 2.25,  # no singleton: β/(N+β)
        1.0,  # three singletons, error 0
        0.3 - math.sqrt(6.1) / 10.0,
        0.25 / 10.25,
    ]
    np.testing.assert_allclose(unseen_mass(visits, tallies, beta), expected, rtol=1e-12)


def test_a_spread_well_sampled_pair_keeps_the_plain_mass():
    # 12 visits over 6 successors, each seen twice: Good–Turing 0 → β/(N+β).
    visits = np.array([12.0])
    out = unseen_mass(visits, np.array([[0.0, 6.0]]), 0.25)
    np.testing.assert_allclose(out, [0.25 / 12.25])


def test_without_tallies_it_is_the_plain_allowance():
    visits = np.array([1.0, 3.0, 10.0])
    np.testing.assert_allclose(unseen_mass(visits, None, 0.5), 0.5 / (visits + 0.5))


def test_successor_tallies_count_once_and_twice_seen_successors():
    # Pair (0, 0): successors 0 ×1, 1 ×2, 2 ×3; pair (0, 1): successor 1 ×1; pair (1, 0): none.
    s = [0] * 6 + [0]
    a = [0] * 6 + [1]
    nxt = [0, 1, 1, 2, 2, 2, 1]
    counts = TransitionCounts.from_transitions(
        s, a, nxt, [0.0] * 7, [False] * 7, n_states=3, n_actions=2
    )
    out = successor_tallies(counts)
    np.testing.assert_array_equal(out[:3], [[1, 1], [1, 0], [0, 0]])
