"""The automatic grid: quantile bins per dimension under a cell cap, few values kept."""

import math
import re
from collections.abc import Iterator

import numpy as np
import pandas as pd
import pytest

from core.errors import SpecError
from core.grid import AUTO_MAX_CELLS, fit_grid, resolved_spec
from core.grid.auto import auto_cell_cap, plan_bins


def _source(states: dict[str, np.ndarray], actions: np.ndarray, size: int = 5000):
    n = actions.size
    frame = pd.DataFrame(
        {
            "episode": np.zeros(n, dtype=np.int64),
            "step": np.arange(n, dtype=np.int64),
            "time": np.full(n, np.nan),
            **{f"s.{k}": v for k, v in states.items()},
            "action": actions.astype(float),
            "reward": np.zeros(n),
            **{f"ns.{k}": np.full(n, np.nan) for k in states},
            "terminated": np.zeros(n, dtype=bool),
            "truncated": np.zeros(n, dtype=bool),
        }
    )

    def source() -> Iterator[pd.DataFrame]:
        return (frame.iloc[i : i + size] for i in range(0, n, size))

    return source


@pytest.mark.parametrize(
    ("rows", "max_cells", "cap"),
    [(1000, 10**6, 50), (10**6, 10**6, AUTO_MAX_CELLS), (10**6, 100, 100), (5, 10**6, 1)],
)
def test_the_cell_budget_is_the_smallest_of_4096_a_twentieth_of_the_rows_and_the_cap(
    rows: int, max_cells: int, cap: int
) -> None:
    assert auto_cell_cap(rows, max_cells) == cap


@pytest.mark.parametrize(
    ("distinct", "cap", "plan"),
    [
        ([10**5, 10**5], 4096, [64, 64]),
        ([10**5, 10**5, 10**5], 4096, [16, 16, 16]),
        # 4096 / 3 cells left for two binned dimensions: floor(sqrt(1365.3)) = 36 each.
        ([3, 10**5, 10**5], 4096, [None, 36, 36]),
        ([2, 5, 10**5], 50, [None, None, 5]),
        ([4, 3], 4096, [None, None]),
        # 100 values do not fit a budget of 64 per dimension: binned.
        ([100, 10**5], 4096, [64, 64]),
        ([10**5] * 20, 4096, [1] * 20),
    ],
)
def test_few_valued_dimensions_keep_their_values_and_the_rest_share_the_budget(
    distinct: list[int], cap: int, plan: list[int | None]
) -> None:
    assert plan_bins(distinct, cap) == plan


@pytest.mark.parametrize("cap", [1, 7, 50, 999, 4096])
@pytest.mark.parametrize(
    "distinct", [[2], [10**4], [3, 10**4], [2, 2, 2, 10**4, 10**4], [7, 9, 10**4, 10**4]]
)
def test_the_planned_grid_never_exceeds_the_cap(distinct: list[int], cap: int) -> None:
    plan = plan_bins(distinct, cap)
    sizes = [d if p is None else p for d, p in zip(distinct, plan, strict=True)]
    assert math.prod(sizes) <= cap


def test_a_known_distribution_gets_near_equal_bin_counts_and_the_cap_holds() -> None:
    rng = np.random.default_rng(3)
    n = 40_000
    states = {
        "p": rng.lognormal(0.0, 1.0, n),  # skewed: uniform bins would be very unequal
        "t": rng.normal(50.0, 10.0, n),
        "mode": rng.integers(0, 3, n).astype(float),
    }
    grid = fit_grid(None, _source(states, rng.integers(0, 2, n)), state=list(states))
    # n / 20 = 2000 cells; 3 kept for the mode, floor(sqrt(2000 / 3)) = 25 bins each.
    assert grid.shape == (25, 25, 3)
    assert grid.n_cells <= min(AUTO_MAX_CELLS, n // 20)
    for dim, name in zip(grid.dims[:2], ["p", "t"], strict=True):
        assert dim.kind == "quantile"
        assert dim.note.startswith("automatic grid")
        # Counted independently with numpy's histogram (the last bin closed, as in the grid).
        counts, _ = np.histogram(states[name], bins=dim.points)
        assert counts.sum() == n
        assert counts.max() - counts.min() <= 1, counts
    assert grid.dims[2].kind == "discrete"
    assert grid.dims[2].points.tolist() == [0.0, 1.0, 2.0]


def test_a_small_log_gets_a_grid_with_about_twenty_rows_per_cell() -> None:
    rng = np.random.default_rng(4)
    states = {"a": rng.random(400), "b": rng.random(400)}
    grid = fit_grid(None, _source(states, np.zeros(400)), state=["a", "b"])
    assert grid.shape == (4, 4)  # 400 / 20 = 20 cells: floor(sqrt(20)) = 4 per dimension


def test_the_resolved_spec_rebuilds_the_automatic_grid_without_reading_the_data() -> None:
    rng = np.random.default_rng(5)
    n = 5000
    states = {"x": rng.gamma(2.0, 1.0, n), "k": rng.integers(0, 4, n).astype(float)}
    auto = fit_grid(None, _source(states, rng.integers(0, 2, n)), state=["x", "k"])
    spec = resolved_spec(auto)
    assert [d.kind for d in spec.dims] == ["edges", "discrete"]
    calls = []

    def source() -> Iterator[pd.DataFrame]:
        calls.append(1)
        return _source(states, rng.integers(0, 2, n))()

    again = fit_grid(spec, source, action_labels=["stay", "go"])
    assert not calls  # explicit edges and values need no data
    for a, b in zip(auto.dims, again.dims, strict=True):
        np.testing.assert_array_equal(a.points, b.points)


def test_an_automatic_grid_needs_the_state_keys() -> None:
    msg = "an automatic grid needs the log's state keys, got none"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        fit_grid(None, _source({"x": np.zeros(3)}, np.zeros(3)))
