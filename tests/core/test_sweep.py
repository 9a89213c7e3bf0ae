"""The sweep hook of solve_model: a map that runs the ξ solves elsewhere, in any order."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import pytest

from core.pipeline import fit_model, solve_model
from core.spec import parse_spec
from tests.core.test_pipeline import TABLE1, _table1_frame


class _Reversed:
    """A SweepMap that solves the items last to first (as a cluster may finish them)."""

    def __init__(self) -> None:
        self.items: list[float] = []

    def __call__(
        self,
        fn: Callable[..., Any],
        items: Sequence[float],
        shared: Mapping[str, Any],
        done: Callable[[int, Any], None],
        wait: Callable[[], None],
    ) -> list[Any]:
        self.items = list(items)
        wait()
        results: dict[int, Any] = {}
        for i in reversed(range(len(items))):
            results[i] = fn(items[i], **shared)
            done(i, results[i])
        return [results[i] for i in range(len(items))]


def _model_and_solve(xis: list[float]) -> tuple[Any, Any]:
    spec = parse_spec(TABLE1 | {"solve": TABLE1["solve"] | {"xi": xis}})
    model = fit_model(lambda: iter([_table1_frame()]), spec.log, spec.grid, spec.estimator)
    return model, spec.solve


def test_a_sweep_solved_out_of_order_gives_the_sequential_report() -> None:
    model, solve = _model_and_solve([1.0, -1.0, 2.0])
    sweep = _Reversed()
    seen: list[float] = []
    mapped = solve_model(model, solve, sweep=sweep, progress=lambda f, _i, _r: seen.append(f))
    assert sweep.items == [1.0, -1.0, 2.0, 0.0]  # ξ = 0 solved too, for the comparison
    assert mapped.model_dump_json() == solve_model(model, solve).model_dump_json()
    assert seen == sorted(seen)
    assert seen[-1] == 1.0


def test_a_sweep_stops_when_the_progress_callback_raises() -> None:
    model, solve = _model_and_solve([0.0, 1.0, 2.0])
    calls: list[float] = []

    def cancel_after_one(fraction: float, _it: int, _res: float) -> None:
        calls.append(fraction)
        if len(calls) == 2:
            raise KeyboardInterrupt

    sweep = _Reversed()
    with pytest.raises(KeyboardInterrupt):
        solve_model(model, solve, sweep=sweep, progress=cancel_after_one)
    assert sweep.items == [0.0, 1.0, 2.0]  # ξ = 0 is in the sweep: not solved twice
    assert len(calls) == 2
