"""The unseen-successor mass of the allowance, on hand-worked pairs."""

from __future__ import annotations

import numpy as np

from core.improvement._allowance import unseen_mass


def test_hand_worked_pairs():
    # N:          untried, seen 1× (1 singleton), seen 2× twice the same successor,
    #             seen 3× three different successors, seen 4× four different successors.
    visits = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    singletons = np.array([0.0, 1.0, 0.0, 3.0, 4.0])
    beta = 0.25
    expected = [
        0.0,
        (1 + 0.25) / (1 + 0.25),  # Good–Turing: all mass may be unseen
        0.25 / 2.25,  # no singleton: Good–Turing = β/(N+β)
        0.25 / 3.25,  # N > 2: β/(N+β) only, whatever the singletons
        0.25 / 4.25,
    ]
    np.testing.assert_allclose(unseen_mass(visits, singletons, beta), expected, rtol=1e-15)


def test_without_singletons_it_is_the_plain_allowance():
    visits = np.array([1.0, 3.0, 10.0])
    np.testing.assert_allclose(unseen_mass(visits, None, 0.5), 0.5 / (visits + 0.5))
