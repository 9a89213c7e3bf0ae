import itertools
import re

import numpy as np
import pytest

from core.counts import TransitionCounts
from core.coverage import coverage


def _counts(state: list[int], action: list[int], n_states: int, n_actions: int) -> TransitionCounts:
    n = len(state)
    return TransitionCounts.from_transitions(
        state, action, [0] * n, [0.0] * n, [False] * n, n_states=n_states, n_actions=n_actions
    )


def test_behaviour_policy_is_the_action_frequency_per_cell_and_uniform_where_unvisited() -> None:
    c = _counts([0, 0, 0, 0, 2], [0, 1, 1, 2, 2], n_states=3, n_actions=3)
    cov = coverage(c, (3,))
    np.testing.assert_allclose(cov.behaviour, [[0.25, 0.5, 0.25], [1 / 3] * 3, [0, 0, 1]])
    np.testing.assert_array_equal(cov.pair_visits, [[1, 2, 1], [0, 0, 0], [0, 0, 1]])
    np.testing.assert_array_equal(cov.visited, [True, False, True])
    assert cov.n_visited == 2
    np.testing.assert_array_equal(
        cov.untried, [[False, False, False], [False, False, False], [True, True, False]]
    )


def test_unvisited_neighbours_are_the_unvisited_cells_sharing_a_face_with_data() -> None:
    shape = (4, 5, 3)
    rng = np.random.default_rng(0)
    visited_cells = rng.choice(60, 8, replace=False).tolist()
    cov = coverage(_counts(visited_cells, [0] * 8, 60, 1), shape)
    visited = {tuple(np.unravel_index(c, shape)) for c in visited_cells}
    expected = []
    for cell in itertools.product(*(range(n) for n in shape)):
        if cell in visited:
            continue
        for axis, step in itertools.product(range(3), (-1, 1)):
            other = list(cell)
            other[axis] += step
            if tuple(other) in visited:
                expected.append(int(np.ravel_multi_index(cell, shape)))
                break
    np.testing.assert_array_equal(cov.unvisited_neighbours, sorted(expected))
    assert len(expected) > 0


def test_coverage_refuses_counts_of_another_grid() -> None:
    msg = "counts have 3 states, the grid (2, 2) has 4 cells"
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        coverage(_counts([0], [0], 3, 1), (2, 2))
