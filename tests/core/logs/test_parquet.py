import re

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from core.errors import LogReadError
from core.logs import LogStats, read_log
from core.spec import LogSpec
from tests.core.logs import builders
from tests.core.logs.test_sources import COMMON, expected_table, write_source


def write_flat_parquet(path, rows, row_group_size=3):
    """builders.step_rows() as a Parquet file: null action and reward on the final row."""
    frame = pd.DataFrame(rows)
    schema = pa.schema(
        [
            ("run_id", pa.string()),
            ("t", pa.float64()),
            ("x", pa.float64()),
            ("y", pa.float64()),
            ("a", pa.float64()),
            ("r", pa.float64()),
            ("term", pa.bool_()),
            ("trunc", pa.bool_()),
        ]
    )
    arrays = [pa.array(frame[f.name].tolist(), type=f.type, from_pandas=True) for f in schema]
    pq.write_table(pa.Table.from_arrays(arrays, schema=schema), path, row_group_size=row_group_size)
    return path


def read(path, spec, **options):
    return pd.concat(list(read_log(path, spec, **options)), ignore_index=True)


def test_the_same_log_as_csv_mcap_and_parquet_gives_identical_tables(tmp_path):
    path = write_flat_parquet(tmp_path / "log.parquet", builders.step_rows())
    stats = LogStats()
    parquet = read(path, LogSpec(format="parquet", time="t", **COMMON), stats=stats)
    csv = read(*write_source("csv", tmp_path))
    mcap = read(*write_source("protobuf", tmp_path))
    pd.testing.assert_frame_equal(parquet, expected_table())
    pd.testing.assert_frame_equal(parquet, csv)
    # MCAP's time is the log time of the step message, the same seconds as the CSV 't' column.
    pd.testing.assert_frame_equal(parquet, mcap)
    assert (stats.rows_read, stats.transitions, stats.episodes, stats.format) == (
        8,
        5,
        3,
        "parquet",
    )


@pytest.mark.parametrize("chunk_rows", [1, 2, 5])
def test_chunks_and_row_groups_do_not_change_the_table(chunk_rows, tmp_path):
    path = write_flat_parquet(tmp_path / "log.parquet", builders.step_rows(), row_group_size=2)
    spec = LogSpec(format="parquet", time="t", **COMMON)
    chunks = list(read_log(path, spec, chunk_rows=chunk_rows))
    assert all(len(c) <= chunk_rows for c in chunks)
    pd.testing.assert_frame_equal(pd.concat(chunks, ignore_index=True), expected_table())


def minari_table(observations, list_type):
    """A Minari-style episode: list observations, N + 1 observations for N actions."""
    n = len(observations)
    return pa.table(
        {
            "observations": pa.array(observations, type=list_type),
            "actions": pa.array([0, 1, 1, None][:n], type=pa.int64()),
            "rewards": pa.array([1.0, 2.0, 3.0, None][:n]),
            "terminations": pa.array([False, False, True, False][:n]),
            "truncations": pa.array([False] * n),
        }
    )


MINARI = dict(
    format="parquet",
    state=["observations[1]", "observations[0]"],
    action="actions",
    reward="rewards",
    terminated="terminations",
    truncated="truncations",
)


@pytest.mark.parametrize(
    "list_type",
    [pa.list_(pa.float64()), pa.large_list(pa.float32()), pa.list_(pa.float64(), 2)],
    ids=["list", "large_list", "fixed_size_list"],
)
def test_list_observations_are_indexed_like_minari(list_type, tmp_path):
    path = tmp_path / "minari.parquet"
    pq.write_table(minari_table([[0, 10], [1, 11], [2, 12], [3, 13]], list_type), path)
    out = read(path, LogSpec(**MINARI))
    assert out["s.observations[1]"].tolist() == [10.0, 11.0, 12.0, 13.0]
    assert out["s.observations[0]"].tolist() == [0.0, 1.0, 2.0, 3.0]
    # The terminated step's successor is the final observation, which carries no transition.
    assert out["ns.observations[0]"].tolist()[:3] == [1.0, 2.0, 3.0]
    assert out["terminated"].tolist() == [False, False, True, False]
    assert np.isnan(out["action"].iloc[3])


def test_obs_columns_are_plain_keys(tmp_path):
    path = tmp_path / "d3rlpy.parquet"
    table = pa.table(
        {
            "obs_0": [0.0, 1.0, 2.0],
            "obs_1": [5.0, 6.0, 7.0],
            "actions": [1, 0, 1],
            "rewards": [1.0] * 3,
        }
    )
    pq.write_table(table, path)
    spec = LogSpec(format="parquet", state=["obs_0", "obs_1"], action="actions", reward="rewards")
    out = read(path, spec)
    assert out["ns.obs_1"].tolist()[:2] == [6.0, 7.0]
    assert out["truncated"].tolist() == [False, False, True]


def test_timestamps_become_seconds(tmp_path):
    path = tmp_path / "t.parquet"
    stamps = pd.to_datetime(["2026-01-01T00:00:00.000", "2026-01-01T00:00:01.500"]).as_unit("ms")
    pq.write_table(
        pa.table({"ts": pa.array(stamps), "x": [1.0, 2.0], "a": [0, 0], "r": [0.0, 0.0]}), path
    )
    spec = LogSpec(format="parquet", state=["x"], action="a", reward="r", time="ts")
    out = read(path, spec)
    assert out["time"].diff().iloc[1] == 1.5
    assert out["time"].iloc[0] == pd.Timestamp("2026-01-01", tz="UTC").timestamp()


@pytest.mark.parametrize(
    ("observations", "list_type"),
    [
        ([[0, 10], [1], None, [3, 13]], pa.list_(pa.float64())),
        ([[0, 10], None, None, [3, 13]], pa.list_(pa.float64(), 2)),
    ],
    ids=["list", "fixed_size_list"],
)
def test_a_short_or_null_list_is_a_missing_value_named_by_row(observations, list_type, tmp_path):
    path = tmp_path / "short.parquet"
    pq.write_table(minari_table(observations, list_type), path)
    with pytest.raises(LogReadError, match=r"row 2, column 'observations\[1\]'") as err:
        read(path, LogSpec(**MINARI))
    assert err.value.fields["file"] == str(path)
    dropped = read(path, LogSpec(**MINARI, invalid="drop"))
    assert dropped["s.observations[0]"].tolist() == [0.0, 3.0]


def test_a_missing_column_names_the_columns_found(tmp_path):
    path = tmp_path / "m.parquet"
    pq.write_table(pa.table({"x": [1.0], "a": [0], "r": [1.0]}), path)
    spec = LogSpec(format="parquet", state=["x", "y"], action="a", reward="r")
    msg = f"Cannot read {path}: columns ['y'] not found; the file has ['x', 'a', 'r']"
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        read(path, spec)


def test_an_index_into_a_scalar_column_and_a_bare_list_column_are_refused(tmp_path):
    path = tmp_path / "k.parquet"
    pq.write_table(minari_table([[0, 1], [1, 2]], pa.list_(pa.float64())), path)
    with pytest.raises(LogReadError, match="expected a list column"):
        read(path, LogSpec(**(MINARI | {"state": ["rewards[0]"], "reward": "actions"})))
    with pytest.raises(LogReadError, match=r"write 'observations\[0\]' for a list element"):
        read(path, LogSpec(**(MINARI | {"state": ["observations"]})))
    fixed = tmp_path / "fixed.parquet"
    pq.write_table(minari_table([[0, 1], [1, 2]], pa.list_(pa.float64(), 2)), fixed)
    with pytest.raises(LogReadError, match="expected lists of more than 2 elements"):
        read(fixed, LogSpec(**(MINARI | {"state": ["observations[2]"]})))


def test_bytes_that_are_not_parquet_are_a_read_error_naming_the_file(tmp_path):
    path = tmp_path / "bad.parquet"
    path.write_bytes(b"PAR1 this is not a parquet file at all")
    with pytest.raises(LogReadError, match=f"^Cannot read {re.escape(str(path))}: "):
        read(path, LogSpec(format="parquet", state=["x"], action="a", reward="r"))


def test_parquet_refuses_csv_and_mcap_options():
    with pytest.raises(ValueError, match="delimiter is a CSV option; this log is parquet"):
        LogSpec(format="parquet", state=["x"], action="a", reward="r", delimiter=";")
    with pytest.raises(ValueError, match="topic is a MCAP option; this log is parquet"):
        LogSpec(format="parquet", state=["x"], action="a", reward="r", topic="/s")
