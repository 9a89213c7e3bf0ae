import re
from collections import Counter

import numpy as np
import pandas as pd
import pytest

from core.errors import LogReadError, SpecError
from core.grid import Dimension, Grid
from core.log_pass import Holdout, tally


def _grid() -> Grid:
    return Grid(
        (
            Dimension("x", "edges", np.array([0.0, 1.0, 2.0, 3.0])),
            Dimension("y", "discrete", np.array([0.0, 1.0])),
        ),
        Dimension("action", "discrete", np.array([-1.0, 0.0, 1.0])),
    )


def _log(seed: int = 0, episodes: int = 30) -> pd.DataFrame:
    """A canonical time series: episodes of random length, the last row a final observation
    (no action), some episodes terminated, a few states outside the x edges."""
    rng = np.random.default_rng(seed)
    frames = []
    for e in range(episodes):
        n = int(rng.integers(1, 12))
        x = rng.uniform(-0.5, 3.5, n + 1)
        y = rng.integers(0, 2, n + 1).astype(float)
        terminated = bool(rng.random() < 0.3)
        action = np.append(rng.choice([-1.0, 0.0, 1.0], n), np.nan)
        reward = np.append(rng.normal(size=n), np.nan)
        nx, ny = np.append(x[1:], np.nan), np.append(y[1:], np.nan)
        term = np.zeros(n + 1, dtype=bool)
        if terminated:
            # the last step ends in a terminal state: no final observation, no successor state
            x, y, action, reward = x[:n], y[:n], action[:n], reward[:n]
            nx, ny, term = np.append(nx[: n - 1], np.nan), np.append(ny[: n - 1], np.nan), term[:n]
            term[-1] = True
        m = x.size
        frames.append(
            pd.DataFrame(
                {
                    "episode": np.full(m, e),
                    "step": np.arange(m),
                    "time": np.full(m, np.nan),
                    "s.x": x,
                    "s.y": y,
                    "action": action,
                    "reward": reward,
                    "ns.x": nx,
                    "ns.y": ny,
                    "terminated": term,
                    "truncated": np.zeros(m, dtype=bool),
                }
            )
        )
    return pd.concat(frames, ignore_index=True)


def _cell(x: float, y: float) -> int:
    return min(max(int(np.floor(x)), 0), 2) * 2 + int(y)


def test_counts_match_an_independent_count_of_the_transitions() -> None:
    log = _log()
    t = tally([log], _grid())
    expected: Counter[tuple[int, int, int]] = Counter()
    rsum: Counter[tuple[int, int, int]] = Counter()
    dropped = 0
    for _, r in log.iterrows():
        if np.isnan(r["action"]) or (np.isnan(r["ns.x"]) and not r["terminated"]):
            dropped += 1
            continue
        s = _cell(r["s.x"], r["s.y"])
        ns = 6 if r["terminated"] else _cell(r["ns.x"], r["ns.y"])
        key = (s, int(r["action"]) + 1, ns)
        expected[key] += 1
        rsum[key] += r["reward"]
    rows = t.counts.rows()
    got = {
        (int(rows[k] // 3), int(rows[k] % 3), int(t.counts.indices[k])): t.counts.count[k]
        for k in range(t.counts.nnz)
    }
    assert got == dict(expected)
    for k in range(t.counts.nnz):
        key = (int(rows[k] // 3), int(rows[k] % 3), int(t.counts.indices[k]))
        assert t.counts.reward_sum[k] == pytest.approx(rsum[key])
    assert t.dropped == dropped
    assert t.rows == len(log)
    assert t.clipped.tolist() == [int(((log["s.x"] < 0) | (log["s.x"] > 3)).sum()), 0]


def test_chunked_tally_equals_the_whole_even_when_episodes_span_chunks() -> None:
    log = _log(seed=1)
    whole = tally([log], _grid())
    parts = tally([log.iloc[i : i + 7] for i in range(0, len(log), 7)], _grid())
    for name in ("indptr", "indices", "count"):
        np.testing.assert_array_equal(getattr(parts.counts, name), getattr(whole.counts, name))
    np.testing.assert_allclose(parts.counts.reward_sum, whole.counts.reward_sum, rtol=1e-12)
    np.testing.assert_allclose(parts.counts.reward_m2, whole.counts.reward_m2, rtol=1e-12)
    for name in ("start_cell", "terminated", "reward_indptr", "rewards"):
        np.testing.assert_array_equal(getattr(parts.episodes, name), getattr(whole.episodes, name))
    assert (parts.dropped, parts.clipped_rows) == (whole.dropped, whole.clipped_rows)


def test_episode_records_hold_start_cells_outcomes_and_discounted_returns() -> None:
    log = _log(seed=2)
    t = tally([log.iloc[i : i + 5] for i in range(0, len(log), 5)], _grid())
    e = t.episodes
    gamma = 0.9
    for ep, rows in log.groupby("episode"):
        first = rows[rows["step"] == 0].iloc[0]
        assert e.start_cell[ep] == _cell(first["s.x"], first["s.y"])
        assert e.terminated[ep] == rows["terminated"].any()
        r = rows.sort_values("step")["reward"].dropna().to_numpy()
        assert e.returns(gamma)[ep] == pytest.approx(sum(gamma**k * v for k, v in enumerate(r)))
        assert e.lengths[ep] == r.size


def test_held_out_episodes_are_left_out_of_the_counts_reproducibly() -> None:
    log = _log(seed=4, episodes=400)
    rule = Holdout(0.25, seed=7)
    t = tally([log], _grid(), holdout=rule)
    held = t.episodes.held_out
    assert 0.18 < held.mean() < 0.32
    np.testing.assert_array_equal(
        held, tally([log], _grid(), holdout=Holdout(0.25, 7)).episodes.held_out
    )
    assert not np.array_equal(
        held, tally([log], _grid(), holdout=Holdout(0.25, 8)).episodes.held_out
    )
    kept = tally([log[~log["episode"].isin(np.flatnonzero(held))]], _grid())
    np.testing.assert_array_equal(t.counts.count, kept.counts.count)
    np.testing.assert_array_equal(t.counts.indices, kept.counts.indices)


def test_holdout_fraction_must_lie_in_the_unit_interval() -> None:
    msg = "the hold-out fraction must lie in [0, 1), got 1.0"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        Holdout(1.0)


def test_an_unknown_action_in_the_log_stops_the_tally_naming_it() -> None:
    log = _log(seed=5)
    log.loc[3, "action"] = 2.0
    msg = "unknown action 2.0; the actions are [-1, 0, 1]"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        tally([log], _grid())


def test_episodes_without_any_step_have_a_zero_return_and_length() -> None:
    log = _log(seed=6, episodes=3)
    again = log[log["episode"] == 0].copy()
    again["episode"] = 3
    lone = log.iloc[[0]].copy()  # the last episode is a single final observation
    lone["episode"], lone["action"], lone["reward"] = 4, np.nan, np.nan
    lone[["ns.x", "ns.y"]] = np.nan
    t = tally([pd.concat([log, again, lone], ignore_index=True)], _grid())
    e = t.episodes
    assert e.n_episodes == 5
    assert e.lengths[4] == 0
    returns = e.returns(0.5)
    assert returns[4] == 0.0
    assert returns[3] == pytest.approx(returns[0])
    assert e.start_cell[4] == _cell(lone["s.x"].iloc[0], lone["s.y"].iloc[0])


def test_steps_out_of_order_are_refused_naming_where() -> None:
    log = _log(seed=7)
    acted = log[log["action"].notna()]
    ep = int(acted.groupby("episode").size().pipe(lambda n: n[n >= 3]).index[0])
    rows = acted.index[acted["episode"] == ep][:3]
    order = list(range(len(log)))
    order[rows[1]], order[rows[2]] = rows[2], rows[1]
    msg = (
        f"steps out of order: episode {ep} step 1 comes after episode {ep} step 2; each "
        "episode's rows must be contiguous and in step order"
    )
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        tally([log.iloc[order]], _grid())


def test_an_episode_resumed_in_a_later_chunk_is_refused() -> None:
    log = _log(seed=7)
    head = log[log["episode"] <= 2]
    last = head[head["action"].notna()].iloc[-1]
    msg = (
        f"steps out of order: episode 1 step 0 comes after episode 2 step {last['step']}; each "
        "episode's rows must be contiguous and in step order"
    )
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        tally([head, log[log["episode"] == 1].iloc[:1]], _grid())


def test_position_moments_are_those_of_every_transitions_place_in_its_bin() -> None:
    log = _log(seed=2)
    whole = tally([log], _grid())
    parts = tally([log.iloc[i : i + 5] for i in range(0, len(log), 5)], _grid())
    assert whole.positions is not None
    assert parts.positions is not None
    n, total = np.zeros((18, 2)), np.zeros((18, 2))
    for _, r in log.iterrows():
        if np.isnan(r["action"]) or (np.isnan(r["ns.x"]) and not r["terminated"]):
            continue
        pair = _cell(r["s.x"], r["s.y"]) * 3 + int(r["action"]) + 1
        x = r["s.x"]
        n[pair, 0] += 1
        total[pair, 0] += min(max(x - min(max(np.floor(x), 0), 2), 0.0), 1.0)
    # x is binned (positions in [0, 1], clipped at the borders); y is discrete (none). A pair
    # without transitions has no row.
    tried = np.flatnonzero(n[:, 0])
    np.testing.assert_array_equal(whole.positions.pairs, tried)
    np.testing.assert_array_equal(whole.positions.n, n[tried])
    np.testing.assert_allclose(whole.positions.total, total[tried], rtol=1e-12, atol=1e-12)
    for name in whole.positions.FIELDS:
        np.testing.assert_allclose(
            getattr(parts.positions, name), getattr(whole.positions, name), rtol=1e-12
        )


def test_a_grid_of_discrete_values_only_keeps_no_positions() -> None:
    grid = Grid(
        (Dimension("y", "discrete", np.array([0.0, 1.0])),),
        Dimension("action", "discrete", np.array([-1.0, 0.0, 1.0])),
    )
    log = _log(seed=3).drop(columns=["s.x", "ns.x"])
    assert tally([log], grid).positions is None
