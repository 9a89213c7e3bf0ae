import re
from collections.abc import Iterator

import numpy as np
import pandas as pd
import pydantic
import pytest

from core.errors import SpecError
from core.grid import Dimension, Grid, fit_grid
from core.spec import GridSpec


def _chunks(
    states: dict[str, np.ndarray], actions: np.ndarray, *, size: int = 1000
) -> list[pd.DataFrame]:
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
    return [frame.iloc[i : i + size] for i in range(0, n, size)]


def _source(chunks: list[pd.DataFrame]) -> "CountingSource":
    return CountingSource(chunks)


class CountingSource:
    def __init__(self, chunks: list[pd.DataFrame]) -> None:
        self.chunks = chunks
        self.calls = 0

    def __call__(self) -> Iterator[pd.DataFrame]:
        self.calls += 1
        return iter(self.chunks)


def _grid(
    *dims: Dimension, actions: tuple[float, ...] = (0.0, 1.0), max_cells: int = 10**6
) -> Grid:
    return Grid(dims, Dimension("action", "discrete", np.array(actions)), max_cells)


def _brute_force_cell(grid: Grid, state: np.ndarray) -> tuple[int, bool]:
    """Independent reference: scan every bin of every dimension, then row-major by hand."""
    cell, clipped = 0, False
    for d, x in zip(grid.dims, state, strict=True):
        if d.discrete:
            idx = next(k for k, v in enumerate(d.points) if v == x)
        else:
            e = d.points
            if x < e[0]:
                idx, clipped = 0, True
            elif x > e[-1]:
                idx, clipped = d.size - 1, True
            else:
                idx = max(k for k in range(d.size) if e[k] <= x)
        cell = cell * d.size + idx
    return cell, clipped


def test_locate_agrees_with_a_brute_force_loop_including_edges_and_clipping() -> None:
    grid = _grid(
        Dimension("a", "edges", np.array([0.0, 1.0, 2.5, 4.0])),
        Dimension("b", "discrete", np.array([7.0, -1.0, 3.0])),
        Dimension("c", "uniform", np.linspace(-1, 1, 5)),
    )
    rng = np.random.default_rng(1)
    n = 500
    states = np.column_stack(
        [
            rng.choice([-1.0, 0.0, 0.5, 1.0, 2.5, 3.9, 4.0, 5.0], n),
            rng.choice([7.0, -1.0, 3.0], n),
            rng.uniform(-1.5, 1.5, n),
        ]
    )
    cells, clipped = grid.locate(states)
    expected = [_brute_force_cell(grid, s) for s in states]
    np.testing.assert_array_equal(cells, [c for c, _ in expected])
    np.testing.assert_array_equal(clipped, [k for _, k in expected])
    assert clipped.any()
    assert not clipped.all()


def test_cell_ids_are_row_major_over_the_dimensions_in_spec_order() -> None:
    grid = _grid(
        Dimension("a", "edges", np.array([0.0, 1.0, 2.0])),
        Dimension("b", "edges", np.array([0.0, 1.0, 2.0, 3.0])),
    )
    cells, _ = grid.locate([[0.5, 0.5], [0.5, 1.5], [0.5, 2.5], [1.5, 0.5], [1.5, 2.5]])
    np.testing.assert_array_equal(cells, [0, 1, 2, 3, 5])
    assert grid.cell_index(4) == (1, 1)
    assert grid.bounds(4) == [(1.0, 2.0), (1.0, 2.0)]
    np.testing.assert_array_equal(grid.centres[5], [1.5, 2.5])
    np.testing.assert_array_equal(grid.centres[:, 1], [0.5, 1.5, 2.5] * 2)


def test_the_top_edge_belongs_to_the_last_bin_and_is_not_clipped() -> None:
    grid = _grid(Dimension("a", "edges", np.array([0.0, 1.0, 2.0])))
    cells, clipped = grid.locate([[2.0], [2.0000001], [0.0], [-0.1]])
    np.testing.assert_array_equal(cells, [1, 1, 0, 0])
    np.testing.assert_array_equal(clipped, [False, True, False, True])


def test_discrete_bounds_are_the_value_itself_and_given_order_is_kept() -> None:
    grid = _grid(Dimension("b", "discrete", np.array([7.0, -1.0, 3.0])))
    assert grid.bounds(0) == [(7.0, 7.0)]
    np.testing.assert_array_equal(grid.locate([[3.0], [7.0], [-1.0]])[0], [2, 0, 1])


def test_quantile_bins_are_equal_frequency() -> None:
    rng = np.random.default_rng(2)
    x = rng.lognormal(size=10_000)
    spec = GridSpec.model_validate({"dims": [{"name": "x", "kind": "quantile", "bins": 8}]})
    grid = fit_grid(spec, _source(_chunks({"x": x}, rng.integers(0, 2, x.size))))
    per_bin = np.bincount(grid.locate(x.reshape(-1, 1))[0], minlength=8)
    np.testing.assert_array_equal(per_bin, [1250] * 8)
    assert grid.dims[0].points[0] == x.min()
    assert grid.dims[0].points[-1] == x.max()


def test_quantile_bins_from_a_sample_are_nearly_equal_frequency() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(size=50_000)
    spec = GridSpec.model_validate({"dims": [{"name": "x", "kind": "quantile", "bins": 5}]})
    grid = fit_grid(spec, _source(_chunks({"x": x}, np.zeros(x.size), size=7000)), sample_size=5000)
    share = np.bincount(grid.locate(x.reshape(-1, 1))[0], minlength=5) / x.size
    # A 5000-row sample puts each quantile within a few s.e. (sqrt(.2*.8/5000) ≈ 0.006).
    np.testing.assert_allclose(share, 0.2, atol=0.03)
    assert "from a sample of 5000 of 50000 rows" in grid.dims[0].note


def test_uniform_without_range_spans_the_robust_range_and_reports_it() -> None:
    rng = np.random.default_rng(4)
    x = np.concatenate([rng.uniform(0, 10, 9_980), np.full(20, 1e6)])  # 0.2 % spikes
    spec = GridSpec.model_validate({"dims": [{"name": "x", "kind": "uniform", "bins": 4}]})
    grid = fit_grid(spec, _source(_chunks({"x": x}, np.zeros(x.size))))
    edges = grid.dims[0].points
    lo, hi = np.quantile(x, [0.005, 0.995])
    np.testing.assert_allclose(edges, np.linspace(lo, hi, 5))
    assert hi < 11  # the spikes did not stretch the range
    assert "0.5 % / 99.5 % quantiles" in grid.dims[0].note
    _, clipped = grid.locate(x.reshape(-1, 1))
    assert clipped.sum() >= 20


def test_a_fully_given_grid_does_not_read_the_data_except_for_actions() -> None:
    spec = GridSpec.model_validate(
        {
            "dims": [{"name": "x", "kind": "edges", "edges": [0, 1, 2]}],
            "action": {"kind": "discrete", "values": [0, 1]},
        }
    )
    src = _source(_chunks({"x": np.zeros(3)}, np.zeros(3)))
    fit_grid(spec, src)
    assert src.calls == 0
    fit_grid(
        GridSpec.model_validate({"dims": [{"name": "x", "kind": "edges", "edges": [0, 1]}]}), src
    )
    assert src.calls == 1


def test_discrete_values_and_actions_are_found_in_states_and_successors() -> None:
    frame = _chunks({"s": np.array([1.0, 1.0, 2.0])}, np.array([1.0, 2.0, 1.0]))[0]
    frame["ns.s"] = [1.0, 2.0, 3.0]
    spec = GridSpec.model_validate({"dims": [{"name": "s", "kind": "discrete"}]})
    grid = fit_grid(spec, _source([frame]))
    np.testing.assert_array_equal(grid.dims[0].points, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(grid.action.points, [1.0, 2.0])
    np.testing.assert_array_equal(grid.action_index([2.0, 1.0]), [1, 0])


def test_binned_actions_map_continuous_values_to_bins() -> None:
    spec = GridSpec.model_validate(
        {
            "dims": [{"name": "x", "kind": "edges", "edges": [0, 1]}],
            "action": {"kind": "uniform", "bins": 4, "low": -1, "high": 1},
        }
    )
    grid = fit_grid(spec, _source([]))
    np.testing.assert_array_equal(grid.action_index([-1.0, -0.4, 0.1, 1.0, 3.0]), [0, 1, 2, 3, 3])
    assert grid.action_labels() == [-0.75, -0.25, 0.25, 0.75]


def test_grid_survives_a_round_trip_through_arrays_and_metadata() -> None:
    grid = _grid(
        Dimension("a", "quantile", np.array([0.0, 1.0, 2.5]), "note a"),
        Dimension("b", "discrete", np.array([7.0, -1.0])),
        actions=(3.0, 5.0),
        max_cells=99,
    )
    back = Grid.from_parts(grid.to_arrays(), grid.to_metadata())
    assert back.shape == grid.shape
    assert back.max_cells == 99
    assert [d.note for d in back.dims] == ["note a", ""]
    states = [[0.5, -1.0], [2.0, 7.0]]
    np.testing.assert_array_equal(back.locate(states)[0], grid.locate(states)[0])
    np.testing.assert_array_equal(back.action.points, [3.0, 5.0])


def test_zero_bins_are_rejected_by_the_spec() -> None:
    with pytest.raises(pydantic.ValidationError, match="greater than or equal to 1"):
        GridSpec.model_validate({"dims": [{"name": "x", "kind": "uniform", "bins": 0}]})


def test_too_many_cells_is_an_error_naming_the_sizes() -> None:
    spec = GridSpec.model_validate(
        {
            "dims": [
                {"name": "x", "kind": "uniform", "bins": 100, "low": 0, "high": 1},
                {"name": "y", "kind": "uniform", "bins": 200, "low": 0, "high": 1},
            ],
            "action": {"kind": "discrete", "values": [0]},
        }
    )
    msg = "the grid has 20000 cells (100 x 200), more than the limit of 10000; use fewer bins"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        fit_grid(spec, _source([]), max_cells=10_000)


def test_an_unknown_action_is_an_error_naming_the_value() -> None:
    grid = _grid(Dimension("a", "edges", np.array([0.0, 1.0])), actions=(0.0, 1.0, 2.0))
    msg = "unknown action 1.5; the actions are [0, 1, 2]"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        grid.action_index([0.0, 1.5])


def test_an_unknown_discrete_value_is_an_error_naming_it() -> None:
    grid = _grid(Dimension("b", "discrete", np.array([1.0, 2.0])))
    msg = "dimension 'b' has the discrete values [1, 2], found 4.0"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        grid.locate([[1.0], [4.0]])


def test_too_many_distinct_actions_asks_for_action_binning() -> None:
    spec = GridSpec.model_validate({"dims": [{"name": "x", "kind": "edges", "edges": [0, 1]}]})
    src = _source(_chunks({"x": np.zeros(50)}, np.arange(50.0)))
    msg = (
        "the log has more than 10 distinct actions; bin the action (grid.action) if it is "
        "continuous"
    )
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        fit_grid(spec, src, max_actions=10)


@pytest.mark.parametrize(
    ("states", "message"),
    [
        ([[0.5]], "states must have shape (n, 2) for the dimensions ['a', 'b'], got shape (1, 1)"),
        ([[0.5, np.nan]], "states must be finite, row 0 is [0.5, nan]"),
    ],
)
def test_bad_states_are_rejected_with_the_shape_or_row(
    states: list[list[float]], message: str
) -> None:
    grid = _grid(
        Dimension("a", "edges", np.array([0.0, 1.0])), Dimension("b", "edges", np.array([0.0, 1.0]))
    )
    with pytest.raises(SpecError, match=f"^{re.escape(message)}$"):
        grid.locate(states)


def test_edges_must_increase_strictly() -> None:
    msg = "dimension 'a' needs strictly increasing edges, got [0.0, 1.0, 1.0]"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        Dimension("a", "edges", np.array([0.0, 1.0, 1.0]))
