import math

import numpy as np
import pandas as pd
import pytest
from mcap.writer import CompressionType

from core import table
from core.logs import LogStats, read_log
from core.spec import LogSpec
from tests.core.logs import builders

COMMON = dict(
    state=["x", "y"],
    action="a",
    reward="r",
    episode="run_id",
    terminated="term",
    truncated="trunc",
)
SOURCES = ["csv", "json", "protobuf", "ros2"]


def write_source(kind, tmp_path, **options):
    if kind == "csv":
        path = builders.write_csv(tmp_path / "log.csv", builders.step_rows())
        return path, LogSpec(format="csv", time="t", **COMMON)
    writer = {
        "json": builders.write_json_mcap,
        "protobuf": builders.write_protobuf_mcap,
        "ros2": builders.write_ros2_mcap,
    }[kind]
    path = writer(tmp_path / f"log_{kind}.mcap", builders.step_messages(), **options)
    return path, LogSpec(format="mcap", topic="/step", **COMMON)


def expected_table():
    """The canonical table of builders.step_rows(), written out by hand from the rules."""
    nan = math.nan
    rows = [
        # episode, step, time, x, y, a, r, ns.x, ns.y, terminated, truncated
        (0, 0, 0.0, 1.0, 10.0, 0.0, 0.5, 2.0, 20.0, False, False),
        (0, 1, 0.5, 2.0, 20.0, 1.0, -1.0, 3.0, 30.0, False, False),
        # terminated; the final observation after it is its successor, same episode
        (0, 2, 1.0, 3.0, 30.0, 2.0, 2.0, 4.0, 40.0, True, False),
        # final observation: a state, no transition
        (0, 3, 1.5, 4.0, 40.0, nan, nan, nan, nan, False, False),
        (1, 0, 2.0, 5.0, 50.0, 1.0, 0.25, 6.0, 60.0, False, False),
        # flagged truncated: the next row starts another episode, no successor
        (1, 1, 2.5, 6.0, 60.0, 0.0, 1.0, nan, nan, False, True),
        (2, 0, 3.0, 7.0, 70.0, 2.0, 0.0, 8.0, 80.0, False, False),
        # end of the recording: a truncation, not a terminal state
        (2, 1, 3.5, 8.0, 80.0, 1.0, 1.5, nan, nan, False, True),
    ]
    frame = pd.DataFrame(rows, columns=table.canonical_columns(["x", "y"]))
    return frame.astype({"episode": "int64", "step": "int64"})


@pytest.mark.parametrize("kind", SOURCES)
def test_every_source_gives_the_same_canonical_table(kind, tmp_path):
    path, spec = write_source(kind, tmp_path)
    stats = LogStats()
    frame = pd.concat(list(read_log(path, spec, stats=stats)), ignore_index=True)
    pd.testing.assert_frame_equal(frame, expected_table())
    assert list(frame.columns) == table.canonical_columns(["x", "y"])
    assert stats.complete
    assert (stats.rows_read, stats.rows, stats.transitions, stats.episodes) == (8, 8, 5, 3)
    assert (stats.final_observations, stats.terminated, stats.truncated) == (1, 1, 2)
    assert (stats.time_min, stats.time_max) == (0.0, 3.5)


@pytest.mark.parametrize("kind", SOURCES)
@pytest.mark.parametrize("chunk_rows", [1, 2, 3])
def test_chunked_reading_equals_whole_reading(kind, chunk_rows, tmp_path):
    path, spec = write_source(kind, tmp_path)
    chunks = list(read_log(path, spec, chunk_rows=chunk_rows))
    assert all(len(c) <= chunk_rows for c in chunks)
    whole = pd.concat(list(read_log(path, spec)), ignore_index=True)
    pd.testing.assert_frame_equal(pd.concat(chunks, ignore_index=True), whole)


@pytest.mark.parametrize(
    ("kind", "compression"),
    [
        ("json", CompressionType.NONE),
        ("json", CompressionType.LZ4),
        ("protobuf", CompressionType.ZSTD),
        ("protobuf", CompressionType.LZ4),
        ("ros2", CompressionType.NONE),
        ("ros2", CompressionType.ZSTD),
    ],
)
def test_every_chunk_compression_reads_the_same(kind, compression, tmp_path):
    path, spec = write_source(kind, tmp_path, compression=compression)
    frame = pd.concat(list(read_log(path, spec)), ignore_index=True)
    pd.testing.assert_frame_equal(frame, expected_table())


def test_an_unindexed_mcap_file_reads_the_same(tmp_path):
    path = builders.write_json_mcap(
        tmp_path / "plain.mcap", builders.step_messages(), index=False, chunk_size=64
    )
    frame = pd.concat(list(read_log(path, LogSpec(format="mcap", topic="/step", **COMMON))))
    pd.testing.assert_frame_equal(frame.reset_index(drop=True), expected_table())


def test_mcap_stats_count_every_topic(tmp_path):
    messages = [*builders.step_messages(), ("/other", 5, {"z": 1}), ("/other", 6, {"z": 2})]
    messages.sort(key=lambda m: m[1])
    path = builders.write_json_mcap(tmp_path / "two.mcap", messages)
    stats = LogStats()
    list(read_log(path, LogSpec(format="mcap", topic="/step", **COMMON), stats=stats))
    assert stats.topics == {"/other": 2, "/step": 8}
    assert stats.columns == list(builders.FIELDS)
    assert stats.format == "mcap"
    assert np.isclose(stats.time_max, 3.5)
