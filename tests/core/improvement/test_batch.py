import pytest
from numpy.testing import assert_allclose

from core.improvement import Batch, empirical_behaviour


def _batch() -> Batch:
    # cell 0: actions 0, 0, 1; cell 1: action 1; cell 2: never visited
    return Batch.from_arrays(
        [0, 0, 0, 1],
        [0, 0, 1, 1],
        [1.0, 2.0, 3.0, 4.0],
        [1, 0, 1, 0],
        [False, False, False, True],
        [0, 0, 0, 0],
        n_states=3,
        n_actions=2,
    )


def test_empirical_behaviour_uses_frequencies_and_pools_for_unvisited_cells():
    pi = empirical_behaviour(_batch())
    assert_allclose(pi, [[2 / 3, 1 / 3], [0.0, 1.0], [0.5, 0.5]])


def test_counts_of_a_batch_match_its_transitions():
    counts = _batch().counts()
    assert counts.n_transitions == 4
    assert counts.has_terminal
    assert_allclose(counts.pair_counts().reshape(3, 2), [[2, 1], [0, 1], [0, 0]])


def test_select_keeps_order_and_arrays_are_read_only():
    b = _batch().select([True, False, True, True])
    assert b.reward.tolist() == [1.0, 3.0, 4.0]
    with pytest.raises(ValueError, match="read-only"):
        b.reward[0] = 5.0


def test_mismatched_arrays_are_refused():
    with pytest.raises(ValueError, match="1-d of one length"):
        Batch.from_arrays([0, 1], [0], [1.0, 1.0], [0, 1], n_states=2, n_actions=2)
