import numpy as np
import pytest

from core import TransitionCounts


def _example() -> TransitionCounts:
    return TransitionCounts.from_transitions(
        state=[0, 0, 1, 0],
        action=[1, 1, 0, 1],
        next_state=[1, 1, 0, 0],
        reward=[1.0, 2.0, 3.0, 4.0],
        terminated=[False, False, False, True],
        n_states=2,
        n_actions=2,
    )


def test_counts_group_transitions_by_state_action_and_successor() -> None:
    c = _example()
    np.testing.assert_array_equal(c.indptr, [0, 0, 2, 3, 3])
    np.testing.assert_array_equal(c.indices, [1, 2, 0])  # 2 is the terminal state
    np.testing.assert_array_equal(c.count, [2, 1, 1])
    np.testing.assert_allclose(c.reward_sum, [3, 4, 3])
    np.testing.assert_allclose(c.reward_m2, [0.5, 0, 0])
    np.testing.assert_array_equal(c.pair_counts(), [0, 3, 1, 0])
    assert c.has_terminal
    assert c.n_transitions == 4


def test_row_maps_are_computed_once_and_read_only() -> None:
    c = _example()
    np.testing.assert_array_equal(c.rows(), [1, 1, 2])
    np.testing.assert_array_equal(c.pair_counts(), [0, 3, 1, 0])
    assert c.rows() is c.rows()
    for cached in (c.rows(), c.pair_counts()):
        with pytest.raises(ValueError, match="read-only"):
            cached[0] = 7


def test_counts_of_chunks_add_up_to_counts_of_the_whole() -> None:
    rng = np.random.default_rng(0)
    n = 1000
    s, a, ns = rng.integers(0, 7, n), rng.integers(0, 3, n), rng.integers(0, 7, n)
    r, term = rng.normal(size=n), rng.random(n) < 0.1
    whole = TransitionCounts.from_transitions(s, a, ns, r, term, n_states=7, n_actions=3)
    parts = [
        TransitionCounts.from_transitions(
            s[i : i + 300],
            a[i : i + 300],
            ns[i : i + 300],
            r[i : i + 300],
            term[i : i + 300],
            n_states=7,
            n_actions=3,
        )
        for i in range(0, n, 300)
    ]
    total = TransitionCounts.empty(7, 3)
    for p in parts:
        total = total + p
    np.testing.assert_array_equal(total.indptr, whole.indptr)
    np.testing.assert_array_equal(total.indices, whole.indices)
    np.testing.assert_array_equal(total.count, whole.count)
    np.testing.assert_allclose(total.reward_sum, whole.reward_sum, rtol=1e-12)
    np.testing.assert_allclose(total.reward_m2, whole.reward_m2, rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"state": [2]}, "state must lie in [0, 2), found values in [2, 2]"),
        ({"action": [-1]}, "action must lie in [0, 2), found values in [-1, -1]"),
        ({"reward": [np.nan]}, "reward must be finite"),
    ],
)
def test_counts_reject_out_of_range_input(kwargs: dict[str, list[float]], message: str) -> None:
    args = {"state": [0], "action": [0], "next_state": [1], "reward": [0.0], "terminated": [False]}
    args.update(kwargs)
    with pytest.raises(ValueError, match=f"^{__import__('re').escape(message)}$"):
        TransitionCounts.from_transitions(**args, n_states=2, n_actions=2)  # type: ignore[arg-type]


def test_reward_spread_survives_a_large_offset() -> None:
    rng = np.random.default_rng(1)
    r = 1e6 + 1e-3 * rng.normal(size=10_000)
    parts = [
        TransitionCounts.from_transitions(
            np.zeros(1000, dtype=int),
            np.zeros(1000, dtype=int),
            np.zeros(1000, dtype=int),
            r[i : i + 1000],
            np.zeros(1000, dtype=bool),
            n_states=1,
            n_actions=1,
        )
        for i in range(0, r.size, 1000)
    ]
    total = sum(parts[1:], parts[0])
    # An independent two-pass variance of the raw rewards.
    # (Σr² − (Σr)²/n would be off by O(1) here: Σr² ≈ 1e16 carries an absolute error near 1.)
    np.testing.assert_allclose(total.reward_m2[0], ((r - r.mean()) ** 2).sum(), rtol=1e-6)
