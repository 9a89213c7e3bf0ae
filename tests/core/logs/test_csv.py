import math
import re

import numpy as np
import pandas as pd
import pytest

from core.errors import LogReadError
from core.logs import LogReader, LogStats, inspect_log, preview_log, read_log
from core.spec import LogSpec
from core.warning_codes import warning_message

nan = math.nan
SPEC = dict(state=["s", "u"], action="a", reward="r", episode="run", terminated="done")


def write(tmp_path, frame, name="log.csv", **to_csv):
    path = tmp_path / name
    frame.to_csv(path, index=False, **to_csv)
    return path


def good(n=6):
    return pd.DataFrame(
        {
            "run": ["A"] * (n // 2) + ["B"] * (n - n // 2),
            "s": np.arange(n, dtype=float),
            "u": np.arange(n, dtype=float) / 10,
            "a": [0, 1] * (n // 2) + [0] * (n % 2),
            "r": np.linspace(-1, 1, n),
            "done": ["false"] * n,
            "extra": "x",
        }
    )


def read(path, **spec):
    return pd.concat(list(read_log(path, LogSpec(format="csv", **spec))), ignore_index=True)


def test_delimiter_decimal_and_headerless_files_are_read(tmp_path):
    frame = good()
    plain = read(write(tmp_path, frame), **SPEC)
    path = write(tmp_path, frame, "semi.csv", sep=";", decimal=",", header=False)
    other = read(
        path, delimiter=";", decimal=",", header=False, columns=list(frame.columns), **SPEC
    )
    pd.testing.assert_frame_equal(other, plain)
    assert plain["s.u"].tolist()[:3] == [0.0, 0.1, 0.2]
    assert plain["reward"].tolist() == pytest.approx(np.linspace(-1, 1, 6).tolist())


def test_text_actions_are_mapped_to_the_index_of_their_label(tmp_path):
    frame = good()
    frame["a"] = ["open", "hold", "close", "hold", "open", "close"]
    out = read(write(tmp_path, frame), action_labels=["close", "hold", "open"], **SPEC)
    assert out["action"].tolist() == [2.0, 1.0, 0.0, 1.0, 2.0, 0.0]


def test_flags_accept_true_false_and_one_zero(tmp_path):
    frame = good()
    frame["done"] = ["0", "False", "TRUE", "", "1", "no"]
    out = read(write(tmp_path, frame), **SPEC)
    assert out["terminated"].tolist() == [False, False, True, False, True, False]


def _bad(column, row, value):
    def change(frame):
        frame[column] = frame[column].astype(object)
        frame.loc[row - 1, column] = value

    return change


BAD = [
    (_bad("s", 3, "abc"), "row 3, column 's': expected a number, found 'abc'"),
    (_bad("u", 2, "nan"), "row 2, column 'u': expected a finite number, found nan"),
    (_bad("r", 4, "-inf"), "row 4, column 'r': expected a finite number, found -inf"),
    (_bad("s", 5, ""), "row 5, column 's': expected a number, found an empty value"),
    (
        _bad("a", 2, ""),
        "row 2, column 'a': expected a number (set action_labels for text "
        "actions), found an empty value",
    ),
    (
        _bad("a", 6, "up"),
        "row 6, column 'a': expected a number (set action_labels for text actions), found 'up'",
    ),
    (_bad("r", 1, "1_000"), "row 1, column 'r': expected a number, found '1_000'"),
    (_bad("done", 3, "maybe"), "row 3, column 'done': expected true/false or 1/0, found 'maybe'"),
    (
        _bad("run", 1, ""),
        "row 1, column 'run': expected an episode identifier, found an empty value",
    ),
]


@pytest.mark.parametrize(("change", "message"), BAD)
def test_bad_values_are_rejected_naming_file_row_column_and_value(tmp_path, change, message):
    frame = good()
    change(frame)
    path = write(tmp_path, frame)
    msg = f"Cannot read {path}: {message}"
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$") as info:
        list(read_log(path, LogSpec(format="csv", **SPEC), chunk_rows=2))
    assert info.value.fields["file"] == str(path)


def test_a_bad_value_deep_in_a_large_file_names_its_row(tmp_path):
    frame = good(300_000)
    frame["s"] = frame["s"].astype(object)
    frame.loc[250_000, "s"] = "1.5.2"
    path = write(tmp_path, frame)
    msg = f"Cannot read {path}: row 250001, column 's': expected a number, found '1.5.2'"
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        list(read_log(path, LogSpec(format="csv", **SPEC), chunk_rows=100_000))


def test_an_unknown_action_label_is_rejected(tmp_path):
    frame = good()
    frame["a"] = ["open", "hold", "shut", "hold", "open", "hold"]
    path = write(tmp_path, frame)
    msg = (
        f"Cannot read {path}: row 3, column 'a': expected one of the action labels "
        "['hold', 'open'], found 'shut'"
    )
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        read(path, action_labels=["hold", "open"], **SPEC)


def test_invalid_drop_removes_bad_rows_and_counts_them_by_reason(tmp_path):
    frame = good(8).astype(object)
    frame.loc[1, "s"] = "abc"
    frame.loc[2, "u"] = "inf"
    frame.loc[4, "s"] = ""
    frame.loc[5, "a"] = "up"
    path = write(tmp_path, frame)
    stats = LogStats()
    spec = LogSpec(format="csv", invalid="drop", **SPEC)
    out = pd.concat(list(read_log(path, spec, stats=stats, chunk_rows=3)), ignore_index=True)
    assert out["s.s"].tolist() == [0.0, 3.0, 6.0, 7.0]
    assert stats.dropped == {
        "non-numeric value": 2,
        "NaN or infinite value": 1,
        "missing value": 1,
    }
    assert stats.warnings == [
        warning_message(
            "dropped-rows",
            "4 of 8 rows were dropped (1 NaN or infinite value, 1 missing value, "
            "2 non-numeric value)",
        )
    ]
    assert stats.dropped_rows == 4
    assert stats.rows == 4
    assert stats.rows_read == 8


def test_missing_columns_are_listed_with_the_columns_that_exist(tmp_path):
    path = write(tmp_path, good().drop(columns=["u", "r"]))
    msg = (
        f"Cannot read {path}: columns ['u', 'r'] not found; the file has "
        "['run', 's', 'a', 'done', 'extra']"
    )
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$") as info:
        read(path, **SPEC)
    assert info.value.fields["missing"] == ["u", "r"]


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", "the file is empty (expected a header line)"),
        ("run,s,u,a,r,done\n", "the log has no data rows"),
        (
            "run,s,u,a,r,done\nA,x,0,0,0,0\nA,y,0,0,0,0\n",
            "no valid rows; all 2 rows were dropped (2 non-numeric value)",
        ),
        (
            "run,s,u,a,r,done\nA,1,0,0,0,0\nA,1,0,0,0,0,7\n",
            "data row 2 has 7 fields, expected 6 ('A,1,0,0,0,0,7')",
        ),
    ],
)
def test_empty_and_malformed_files_are_errors(tmp_path, content, message):
    path = tmp_path / "log.csv"
    path.write_text(content)
    msg = f"Cannot read {path}: {message}"
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        read(path, invalid="drop", **SPEC)


def test_a_missing_file_is_an_error(tmp_path):
    path = tmp_path / "nope.csv"
    msg = f"Cannot read {path}: No such file or directory"
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        read(path, **SPEC)


def test_the_file_is_closed_when_reading_stops_early(tmp_path):
    path = write(tmp_path, good(10))
    with LogReader(path, LogSpec(format="csv", **SPEC), chunk_rows=2) as reader:
        chunks = reader.chunks()
        first = next(chunks)
        assert not reader.closed
    assert len(first) == 1
    assert reader.closed
    with pytest.raises(RuntimeError, match=f"^{re.escape(f'the reader of {path} is closed')}$"):
        next(reader.chunks())


def test_a_reader_can_be_iterated_once(tmp_path):
    path = write(tmp_path, good())
    with LogReader(path, LogSpec(format="csv", **SPEC)) as reader:
        list(reader.chunks())
        msg = f"the reader of {path} can only be iterated once"
        with pytest.raises(RuntimeError, match=f"^{re.escape(msg)}$"):
            list(reader.chunks())


def test_chunk_rows_must_be_positive(tmp_path):
    path = write(tmp_path, good())
    with pytest.raises(ValueError, match=r"^chunk_rows must be ≥ 1, got 0$"):
        LogReader(path, LogSpec(format="csv", **SPEC), chunk_rows=0)
    with pytest.raises(ValueError, match=r"^n must be ≥ 1, got 0$"):
        preview_log(path, LogSpec(format="csv", **SPEC), n=0)


def test_preview_gives_the_first_rows_and_inspect_the_statistics(tmp_path):
    frame = good(3000)
    path = write(tmp_path, frame)
    spec = LogSpec(format="csv", **SPEC)
    whole = read(path, **SPEC)
    preview = preview_log(path, spec, n=5)
    pd.testing.assert_frame_equal(preview, whole.head(5))
    stats = inspect_log(path, spec)
    assert (stats.rows, stats.episodes, stats.transitions, stats.truncated) == (3000, 2, 2998, 2)
    assert stats.columns == list(frame.columns)
    assert math.isnan(stats.time_min)
    assert stats.to_dict()["time_min"] is None
    assert stats.to_dict()["dropped_rows"] == 0


def test_iso_8601_times_become_seconds_since_1970_utc(tmp_path):
    frame = good(4)
    frame["t"] = [
        "2024-01-01T00:00:00Z",
        "2024-01-01T00:00:00.5Z",
        "2024-01-01T01:00:10+01:00",
        "2024-01-01T00:00:20Z",
    ]
    out = read(write(tmp_path, frame), time="t", episode_gap=5.0, **SPEC)
    start = 1704067200.0  # 2024-01-01T00:00:00Z
    assert out["time"].tolist() == [start, start + 0.5, start + 10.0, start + 20.0]
    # A, A | B | B after a 10 s gap (> episode_gap)
    assert out["episode"].tolist() == [0, 0, 1, 2]
    frame["t"] = ["2024-01-01 00:00:00", "2024-01-01 00:00:01", "2024-01-01 00:00:02", "x"]
    path = write(tmp_path, frame, "naive.csv")
    msg = (
        f"Cannot read {path}: row 4, column 't': expected a time (seconds, or ISO 8601 text), "
        "found 'x'"
    )
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        read(path, time="t", **SPEC)
    out = read(path, time="t", invalid="drop", **SPEC)
    assert out["time"].tolist() == [start, start + 1.0, start + 2.0]


def test_a_header_that_is_not_text_is_an_error(tmp_path):
    path = tmp_path / "log.csv"
    path.write_bytes(b"\xff\xfes,a,r\n1,0,0\n")
    msg = (
        f"Cannot read {path}: the header line is not valid UTF-8 text (byte 0xff at position 1 "
        "of the line)"
    )
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        read(path, **SPEC)


def test_a_bad_byte_in_a_data_row_names_that_row_not_the_header(tmp_path):
    path = tmp_path / "log.csv"
    path.write_bytes(b"s,a,r\n1,0,0\n2,\xff0,0\n" + b"3,0,0\n" * 10)
    detail = "data row 2 is not valid UTF-8 text (byte 0xff at position 3 of the line)"
    msg = f"Cannot read {path}: {detail}"
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        read(path, state=["s"], action="a", reward="r")


@pytest.mark.parametrize("row", [1, 3])
def test_a_10_mb_line_names_the_line_length_limit(tmp_path, row):
    path = tmp_path / "log.csv"
    lines = [b"s,a,r"] + [b"1,0,0"] * 4
    lines[row] = b"1," + b"9" * 10_000_000 + b",0"
    path.write_bytes(b"\n".join(lines) + b"\n")
    msg = (
        f"Cannot read {path}: data row {row} is longer than the line length limit of 2097152 "
        "bytes (2 MiB); a CSV log needs one step per line"
    )
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        read(path, state=["s"], action="a", reward="r")
