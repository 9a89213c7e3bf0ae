"""core.within_cell: the test of operators acting on the position within a cell.

The ANOVA from moments is checked against scipy.stats.f_oneway on the raw positions, its
false-flag rate against the level on positions independent of the action, and its power on a
switching rule inside a cell.
"""

import numpy as np
import pytest
from scipy.stats import f_oneway

from core.within_cell import LEVEL, PositionMoments, confounded_cells

A = 3


def _dense(m: PositionMoments, n_pairs: int, name: str) -> np.ndarray:
    out = np.zeros((n_pairs, m.n.shape[1]))
    out[m.pairs] = getattr(m, name)
    return out


def test_moments_are_the_counts_sums_and_squares_and_add_over_chunks() -> None:
    rng = np.random.default_rng(0)
    pair = rng.integers(0, 12, 500)
    pair[pair == 7] = 8  # pair 7 has no transition: it has no row
    position = rng.random((500, 2))
    position[rng.random(500) < 0.1, 1] = np.nan  # no position on that dimension
    m = PositionMoments.of(pair, position, 12)
    assert m.pairs.tolist() == sorted(set(range(12)) - {7})
    n, total, squares = (_dense(m, 12, name) for name in ("n", "total", "squares"))
    for p in range(12):
        for d in range(2):
            x = position[(pair == p) & np.isfinite(position[:, d]), d]
            assert n[p, d] == x.size
            assert total[p, d] == pytest.approx(x.sum(), rel=1e-12)
            assert squares[p, d] == pytest.approx((x * x).sum(), rel=1e-12)
    # Counting over all 12 pairs (a large chunk) and sorting the chunk's ids agree.
    sorted_ids = PositionMoments.of(pair, position, 10_000)
    halves = PositionMoments.of(pair[:200], position[:200], 12) + PositionMoments.of(
        pair[200:], position[200:], 12
    )
    for other in (sorted_ids, halves):
        np.testing.assert_array_equal(other.pairs, m.pairs)
        for name in ("n", "total", "squares"):
            np.testing.assert_allclose(getattr(other, name), getattr(m, name), rtol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_the_flag_flips_exactly_at_scipys_one_way_anova_p_value(seed: int) -> None:
    rng = np.random.default_rng(seed)
    # One cell, three actions, one dimension; the actions' positions differ a little.
    groups = [rng.random(int(rng.integers(5, 40))) * (1.0 - 0.1 * k) for k in range(A)]
    pair = np.concatenate([np.full(g.size, k) for k, g in enumerate(groups)])
    m = PositionMoments.of(pair, np.concatenate(groups)[:, None], A)
    p = f_oneway(*groups).pvalue
    assert confounded_cells(m, 1, A, level=p * (1 + 1e-9))[0]
    assert not confounded_cells(m, 1, A, level=p * (1 - 1e-9))[0]


def test_actions_tried_fewer_than_min_visits_times_stay_out_of_the_test() -> None:
    rng = np.random.default_rng(1)
    groups = [rng.random(30) * 0.5, rng.random(30) * 0.5, 0.5 + rng.random(4) * 0.5]
    pair = np.concatenate([np.full(g.size, k) for k, g in enumerate(groups)])
    m = PositionMoments.of(pair, np.concatenate(groups)[:, None], A)
    assert not confounded_cells(m, 1, A)[0]  # the third action's 4 visits are too few
    assert confounded_cells(m, 1, A, min_visits=4)[0]


def test_positions_independent_of_the_action_are_flagged_at_most_at_the_level() -> None:
    rng = np.random.default_rng(2)
    cells, per_cell = 4000, 60
    state = np.repeat(np.arange(cells), per_cell)
    # Sticky positions within a cell (a random walk), actions drawn independently of them.
    position = np.clip(
        0.5 + np.cumsum(rng.normal(0, 0.05, (state.size, 2)), axis=0) % 1.0 - 0.5, 0, 1
    )
    action = rng.choice(A, state.size, p=[0.6, 0.3, 0.1])
    moments = PositionMoments.of(state * A + action, position, cells * A)
    flagged = confounded_cells(moments, cells, A)
    rate = flagged.mean()
    assert rate <= LEVEL + 3 * np.sqrt(LEVEL * (1 - LEVEL) / cells)


def test_a_switching_level_inside_the_cell_is_found() -> None:
    rng = np.random.default_rng(3)
    cells, per_cell = 200, 40
    state = np.repeat(np.arange(cells), per_cell)
    position = rng.random((state.size, 2))
    # The operators' dead-band rule on dimension 1, with 30 % random actions.
    rule = np.where(position[:, 1] > 0.6, 2, 0)
    action = np.where(rng.random(state.size) < 0.3, rng.integers(0, A, state.size), rule)
    moments = PositionMoments.of(state * A + action, position, cells * A)
    flagged = confounded_cells(moments, cells, A)
    assert flagged.mean() > 0.9  # 0.945 measured on this seed


def test_no_position_or_one_value_per_bin_is_never_flagged_and_separation_is() -> None:
    pair = np.array([0, 0, 0, 0, 0, 1, 1, 1, 1, 1])
    none = PositionMoments.of(pair, np.full((10, 1), np.nan), A)
    assert not confounded_cells(none, 1, A).any()  # a discrete dimension has no position
    same = PositionMoments.of(pair, np.full((10, 1), 0.5), A)
    assert not confounded_cells(same, 1, A).any()  # one value in the bin says nothing
    apart = PositionMoments.of(pair, np.where(pair == 0, 0.2, 0.8)[:, None], A)
    assert confounded_cells(apart, 1, A).all()  # each action at its own position: separated
