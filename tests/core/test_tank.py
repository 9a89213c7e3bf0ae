"""The level-controlled tank simulator (core.simulators.tank)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from core.simulators.tank import LEVEL_LIMITS, STEPS, Tank

GAMMA = 0.95


def _returns(tank: Tank, policy: object, runs: int) -> np.ndarray:
    out = []
    for e in range(runs):
        run = tank.run(np.random.default_rng([3, e]), e, policy)  # type: ignore[arg-type]
        out.append(float((run["reward"] * GAMMA ** np.arange(len(run))).sum()))
    return np.array(out)


def test_same_seed_same_run_other_seed_other_run() -> None:
    tank = Tank()
    a = tank.run(np.random.default_rng(5), 0)
    b = tank.run(np.random.default_rng(5), 0)
    c = tank.run(np.random.default_rng(6), 0)
    pd.testing.assert_frame_equal(a, b)
    assert not a["level"].equals(c["level"])


def test_states_stay_in_bounds_and_only_the_last_row_ends_a_run() -> None:
    tank = Tank(epsilon=1.0)  # random steps: trips happen
    runs = [tank.run(np.random.default_rng([4, e]), e) for e in range(30)]
    log = pd.concat(runs, ignore_index=True)
    assert log["level"].between(*LEVEL_LIMITS).all()
    assert log["valve"].between(0.0, 1.0).all()
    assert log["inflow"].between(0.1, 0.9).all()
    assert set(log["valve_step"]) == {-1, 0, 1}
    tripped = 0
    for run in runs:
        assert len(run) <= STEPS
        ends = run["terminated"] | run["truncated"]
        assert ends.sum() == 1
        assert bool(ends.iloc[-1])
        tripped += bool(run["terminated"].iloc[-1])
        # A trip is charged on its step: the reward falls below the worst untripped reward.
        assert (run["reward"].iloc[-1] < -50) == bool(run["terminated"].iloc[-1])
    assert tripped > 0


def test_the_heuristic_beats_random_and_the_operators_lie_between() -> None:
    tank = Tank()
    heuristic = _returns(tank, lambda g, s: Tank.heuristic(s), 40)
    operators = _returns(tank, None, 40)
    random = _returns(tank, lambda g, s: int(g.integers(-1, 2)), 40)
    assert heuristic.mean() > operators.mean() > random.mean() + 10


def test_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="epsilon"):
        Tank(epsilon=1.5)
    with pytest.raises(ValueError, match="action"):
        Tank.step((1.0, 0.5, 0.7), 2, np.random.default_rng(0))
