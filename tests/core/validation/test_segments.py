import numpy as np
import pytest
from numpy.testing import assert_array_equal

from core.errors import SpecError
from core.improvement import Batch
from core.validation import default_horizon, holdout, segment


def _batch() -> Batch:
    # episode 0: 7 steps, truncated; episode 1: 3 steps, terminated; episode 2: 1 step
    state = [0, 1, 2, 3, 4, 5, 6, 2, 3, 4, 5]
    episode = [0] * 7 + [1] * 3 + [2]
    terminated = [False] * 9 + [True, False]
    reward = np.arange(11, dtype=float)
    return Batch.from_arrays(
        state, [0] * 11, reward, [1] * 11, terminated, episode, n_states=7, n_actions=2
    )


def test_default_horizon_is_the_shortest_with_small_tail():
    assert default_horizon(0.95) == 90  # 0.95^90 = 0.0099, 0.95^89 = 0.0104
    assert 0.95**90 <= 0.01 < 0.95**89
    assert default_horizon(0.99) == 459
    with pytest.raises(SpecError, match="γ"):
        default_horizon(1.0)


def test_segments_cut_episodes_and_give_terminated_units_an_exogenous_horizon():
    units = segment(_batch(), 3)
    assert_array_equal(units.lengths, [3, 3, 1, 3, 1])
    assert_array_equal(units.start, [0, 3, 6, 2, 5])
    assert_array_equal(units.terminated, [False, False, False, True, False])
    # the terminated unit would have run min(H, longest episode) = 3 steps
    assert_array_equal(units.horizon, [3, 3, 1, 3, 1])
    assert units.returns(0.5)[0] == 0 + 0.5 * 1 + 0.25 * 2
    long_h = segment(_batch(), 100)
    assert_array_equal(long_h.lengths, [7, 3, 1])
    assert_array_equal(long_h.horizon, [7, 7, 1])  # longest cut-off episode: 7 steps
    ended = Batch.from_arrays(
        [0, 1, 2],
        [0, 0, 0],
        [1.0, 1.0, 1.0],
        [1, 2, 0],
        [False, True, True],
        [0, 0, 1],
        n_states=3,
        n_actions=1,
    )
    assert_array_equal(segment(ended, 50).horizon, [50, 50])  # no evident episode limit


def test_a_continuing_trajectory_becomes_checkable_segments():
    n = 1000
    batch = Batch.from_arrays(
        np.arange(n) % 5,
        np.zeros(n),
        np.ones(n),
        (np.arange(n) + 1) % 5,
        n_states=5,
        n_actions=1,
    )
    units = segment(batch, 90)
    assert units.n_units == 12
    assert units.lengths.sum() == n
    assert_array_equal(units.start, (np.arange(12) * 90) % 5)


def test_holdout_partitions_units_by_a_seeded_rule():
    n = 1000
    batch = Batch.from_arrays(
        np.arange(n) % 5,
        np.zeros(n),
        np.arange(n, dtype=float),
        (np.arange(n) + 1) % 5,
        n_states=5,
        n_actions=1,
    )
    split = holdout(batch, 10, np.random.default_rng(0), every=4)
    again = holdout(batch, 10, np.random.default_rng(0), every=4)
    assert_array_equal(split.validation.reward, again.validation.reward)
    assert split.validation_units.n_units == 25
    assert split.train_units.n_units == 75
    assert split.train.n_transitions + split.validation.n_transitions == n
    both = np.sort(np.concatenate([split.train.reward, split.validation.reward]))
    assert_array_equal(both, np.arange(n))
    # every held-out unit is a whole segment of 10 consecutive steps, spaced 4 apart
    first = split.validation.reward[split.validation_units.indptr[:-1]]
    assert np.all(first % 10 == 0)
    assert np.all(np.diff(first) == 40)
    assert np.unique(split.train.episode).size == 75
