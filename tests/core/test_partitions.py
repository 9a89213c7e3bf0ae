from collections import Counter, defaultdict
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from core.fitted import fit_model
from core.grid import Dimension, Grid
from core.log_pass import Holdout, tally
from core.logs import read_log
from core.partitions import count_partition, fit_partitions, merge, merge_stats, read_partitions
from core.spec import EstimatorSpec, GridSpec, LogSpec

SPEC = dict(state=["x", "y"], action="a", reward="r", episode="run", terminated="term")


def grid() -> Grid:
    return Grid(
        (
            Dimension("x", "edges", np.array([0.0, 1.0, 2.0, 3.0])),
            Dimension("y", "discrete", np.array([0.0, 1.0])),
        ),
        Dimension("action", "discrete", np.array([-1.0, 0.0, 1.0])),
    )


def raw_log(episodes=40, seed=3) -> pd.DataFrame:
    """Source rows: episodes of random length, some ending terminated; rewards in quarters,
    so every float sum below is exact whatever the order of the additions."""
    rng = np.random.default_rng(seed)
    frames = []
    for e in range(episodes):
        n = int(rng.integers(1, 15))
        term = np.zeros(n, dtype=bool)
        term[-1] = rng.random() < 0.4
        frames.append(
            pd.DataFrame(
                {
                    "run": f"run-{e:03d}",
                    "x": rng.uniform(0.0, 3.0, n),
                    "y": rng.integers(0, 2, n).astype(float),
                    "a": rng.choice([-1.0, 0.0, 1.0], n),
                    "r": rng.integers(-8, 9, n) / 4.0,
                    "term": term,
                }
            )
        )
    return pd.concat(frames, ignore_index=True)


def write(frame: pd.DataFrame, path, fmt):
    if fmt == "csv":
        frame.assign(term=frame["term"].astype(int)).to_csv(path, index=False)
    else:
        pq.write_table(pa.Table.from_pandas(frame, preserve_index=False), path)
    return path


def split_at_episodes(frame, cuts):
    """The frame in parts, each starting at the first row of episode ``cuts[i]``."""
    starts = [0, *(int(np.flatnonzero(frame["run"] == f"run-{c:03d}")[0]) for c in cuts)]
    return [frame.iloc[a:b] for a, b in zip(starts, [*starts[1:], len(frame)], strict=True)]


def reference_counts(frame, g):
    """Plain count of (s, a, s') and reward sums from the source rows, by the timeseries rule."""
    cells = g.ravel(g.locate_dims(frame[["x", "y"]].to_numpy())[0])
    action = g.action_index(frame["a"].to_numpy())
    count, rsum = Counter(), defaultdict(float)
    runs, term, r = frame["run"].to_numpy(), frame["term"].to_numpy(), frame["r"].to_numpy()
    for i in range(len(frame)):
        if term[i]:
            nxt = g.n_cells
        elif i + 1 < len(frame) and runs[i + 1] == runs[i]:
            nxt = int(cells[i + 1])
        else:
            continue  # the end of an episode without a terminal state: no transition
        key = (int(cells[i]) * g.n_actions + int(action[i]), nxt)
        count[key] += 1
        rsum[key] += r[i]
    return count, rsum


def as_dicts(counts):
    rows = counts.rows()
    keys = list(zip(rows.tolist(), counts.indices.tolist(), strict=True))
    return dict(zip(keys, counts.count.tolist(), strict=True)), dict(
        zip(keys, counts.reward_sum.tolist(), strict=True)
    )


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_partitioned_counts_equal_the_single_file_counts_exactly(fmt, tmp_path):
    frame, g = raw_log(), grid()
    spec = LogSpec(format=fmt, **SPEC)
    single = tally(read_log(write(frame, tmp_path / f"all.{fmt}", fmt), spec), g)
    paths = [
        write(part, tmp_path / f"part-{i}.{fmt}", fmt)
        for i, part in enumerate(split_at_episodes(frame, [5, 6, 21, 33]))
    ]
    parts = [count_partition(p, spec, g, chunk_rows=7) for p in paths]
    merged = merge(parts)
    for name in ("indptr", "indices", "count", "reward_sum"):
        np.testing.assert_array_equal(getattr(merged.counts, name), getattr(single.counts, name))
    # M2 merges through entry means (thirds, sevenths): equal up to rounding, not bit for bit.
    np.testing.assert_allclose(merged.counts.reward_m2, single.counts.reward_m2, rtol=1e-13)
    count, rsum = reference_counts(frame, g)
    assert as_dicts(merged.counts) == (dict(count), dict(rsum))
    for name in ("start_cell", "terminated", "held_out", "reward_indptr", "rewards"):
        np.testing.assert_array_equal(
            getattr(merged.episodes, name), getattr(single.episodes, name)
        )
    assert merged.steps is not None
    assert single.steps is not None
    for name in merged.steps.FIELDS:
        np.testing.assert_array_equal(getattr(merged.steps, name), getattr(single.steps, name))
    assert merged.positions is not None
    assert single.positions is not None
    for name in merged.positions.FIELDS:
        np.testing.assert_allclose(
            getattr(merged.positions, name), getattr(single.positions, name), rtol=1e-12
        )
    assert (merged.rows, merged.dropped) == (single.rows, single.dropped)
    stats = merge_stats([p.stats for p in parts])
    assert (stats.rows, stats.episodes, stats.transitions) == (
        len(frame),
        40,
        single.steps.state.size,
    )


def test_an_episode_cut_by_a_file_boundary_loses_only_the_crossing_transition(tmp_path):
    frame, g = raw_log(), grid()
    spec = LogSpec(format="parquet", **SPEC)
    # Cut inside an episode of at least 2 rows that does not end at the cut.
    lengths = frame.groupby("run", sort=False).size()
    run = next(r for r, n in lengths.items() if n >= 3 and r > "run-010")
    cut = int(np.flatnonzero(frame["run"] == run)[0]) + 1
    paths = [
        write(frame.iloc[:cut], tmp_path / "a.parquet", "parquet"),
        write(frame.iloc[cut:], tmp_path / "b.parquet", "parquet"),
    ]
    merged = merge([count_partition(p, spec, g) for p in paths])
    count, _ = reference_counts(frame, g)
    cells = g.ravel(g.locate_dims(frame[["x", "y"]].to_numpy()[cut - 1 : cut + 1])[0])
    crossing = (
        int(cells[0]) * g.n_actions + int(g.action_index(frame["a"].iloc[[cut - 1]])[0]),
        int(cells[1]),
    )
    count[crossing] -= 1
    assert as_dicts(merged.counts)[0] == {k: v for k, v in count.items() if v}
    # The cut episode is two episodes now: the run id shows up in both files.
    assert merged.episodes.n_episodes == 41
    assert merged.episodes.lengths.sum() == len(frame)


def test_a_hold_out_uses_global_episode_ids(tmp_path):
    frame, g = raw_log(), grid()
    spec = LogSpec(format="parquet", **SPEC)
    rule = Holdout(0.3, seed=5)
    single = tally(
        read_log(write(frame, tmp_path / "all.parquet", "parquet"), spec), g, holdout=rule
    )
    paths = [
        write(part, tmp_path / f"p{i}.parquet", "parquet")
        for i, part in enumerate(split_at_episodes(frame, [12, 30]))
    ]
    merged = merge([count_partition(p, spec, g) for p in paths], rule)
    assert merged.episodes.held_out.any()
    np.testing.assert_array_equal(merged.episodes.held_out, single.episodes.held_out)
    assert as_dicts(merged.counts) == as_dicts(single.counts)
    without_steps = [count_partition(p, spec, g, keep_steps=False) for p in paths]
    with pytest.raises(ValueError, match="keep_steps=True"):
        merge(without_steps, rule)
    assert as_dicts(merge(without_steps).counts) == as_dicts(
        merge([count_partition(p, spec, g) for p in paths]).counts
    )


def test_fit_partitions_in_a_process_pool_equals_fit_model_on_one_file(tmp_path):
    frame = raw_log()
    spec = LogSpec(format="csv", **SPEC)
    whole = write(frame, tmp_path / "all.csv", "csv")
    paths = [
        write(part, tmp_path / f"p{i}.csv", "csv")
        for i, part in enumerate(split_at_episodes(frame, [9, 10, 27]))
    ]
    grid_spec = GridSpec.model_validate(
        {
            "dims": [
                {"name": "x", "kind": "quantile", "bins": 3},
                {"name": "y", "kind": "discrete", "values": [0.0, 1.0]},
            ]
        }
    )
    estimator = EstimatorSpec()
    single = fit_model(lambda: read_log(whole, spec), spec, grid_spec, estimator)
    with ProcessPoolExecutor(2) as pool:
        parted = fit_partitions(paths, spec, grid_spec, estimator, mapper=pool.map)
    assert as_dicts(parted.counts) == as_dicts(single.counts)
    for a, b in zip(parted.grid.dims, single.grid.dims, strict=True):
        np.testing.assert_array_equal(a.points, b.points)


def test_fit_partitions_with_the_automatic_grid_equals_fit_model_on_one_file(tmp_path):
    frame = raw_log()
    spec = LogSpec(format="csv", **SPEC)
    whole = write(frame, tmp_path / "all.csv", "csv")
    paths = [
        write(part, tmp_path / f"p{i}.csv", "csv")
        for i, part in enumerate(split_at_episodes(frame, [5, 21]))
    ]
    estimator = EstimatorSpec()
    single = fit_model(lambda: read_log(whole, spec), spec, None, estimator)
    parted = fit_partitions(paths, spec, None, estimator)
    assert as_dicts(parted.counts) == as_dicts(single.counts)
    # The model keeps the grid it chose as an explicit spec, as a single-file fit does.
    assert parted.grid_spec is not None
    assert parted.grid_spec == single.grid_spec


def test_merge_refuses_nothing():
    with pytest.raises(ValueError, match="at least one partition"):
        merge([])


def test_read_partitions_is_one_canonical_table_whose_tally_is_the_merge(tmp_path):
    frame, g = raw_log(), grid()
    spec = LogSpec(format="parquet", **SPEC)
    paths = [
        write(part, tmp_path / f"p{i}.parquet", "parquet")
        for i, part in enumerate(split_at_episodes(frame, [4, 17]))
    ]
    # Cut inside episode 30 as well: its two halves become two episodes, in both paths.
    inside = int(np.flatnonzero(frame["run"] == "run-030")[0]) + 1
    last = pd.read_parquet(paths[-1])
    cut = inside - (len(frame) - len(last))
    head, tail = last.iloc[:cut], last.iloc[cut:]
    write(head, paths[-1], "parquet")
    paths.append(write(tail, tmp_path / "p3.parquet", "parquet"))
    stats = []
    whole = tally(read_partitions(paths, spec, chunk_rows=5, stats=stats), g)
    merged = merge([count_partition(p, spec, g) for p in paths])
    assert as_dicts(whole.counts) == as_dicts(merged.counts)
    np.testing.assert_array_equal(whole.episodes.reward_indptr, merged.episodes.reward_indptr)
    assert [s.episodes for s in stats] == [4, 13, 14, 10]
    assert whole.episodes.n_episodes == 41
