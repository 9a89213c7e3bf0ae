import math
import re

import pandas as pd
import pytest

from core.errors import LogReadError
from core.logs import LogStats, read_log
from core.spec import LogSpec
from core.warning_codes import warning_message

nan = math.nan


def read(tmp_path, frame, *, chunk_rows=500_000, stats=None, **spec):
    path = tmp_path / "log.csv"
    frame.to_csv(path, index=False)
    log = LogSpec(format="csv", **spec)
    return pd.concat(
        list(read_log(path, log, chunk_rows=chunk_rows, stats=stats)), ignore_index=True
    )


def columns(frame, names):
    """Rows as tuples, NaN as None (NaN never equals itself)."""

    def plain(v):
        return None if isinstance(v, float) and math.isnan(v) else v

    return [tuple(plain(v) for v in row) for row in frame[names].itertuples(index=False)]


SHAPE = ["episode", "step", "s.s", "ns.s", "terminated", "truncated"]


@pytest.mark.parametrize("chunk_rows", [1, 2, 500])
def test_flags_split_episodes_without_an_episode_column(tmp_path, chunk_rows):
    frame = pd.DataFrame(
        {
            "s": [0, 1, 2, 3, 4, 5, 6],
            "a": [1, 1, 1, nan, 0, 0, 0],
            "r": [0, 0, 1, nan, 0, 0, 0],
            "done": [0, 0, 1, 0, 0, 1, 0],
            "cut": [0, 0, 0, 0, 0, 0, 0],
        }
    )
    out = read(
        tmp_path,
        frame,
        chunk_rows=chunk_rows,
        state=["s"],
        action="a",
        reward="r",
        terminated="done",
        truncated="cut",
    )
    assert columns(out, SHAPE) == [
        (0, 0, 0.0, 1.0, False, False),
        (0, 1, 1.0, 2.0, False, False),
        (0, 2, 2.0, 3.0, True, False),  # the final observation after it is its successor
        (0, 3, 3.0, None, False, False),  # final observation
        (1, 0, 4.0, 5.0, False, False),
        (1, 1, 5.0, None, True, False),  # terminated: the next row is a new episode
        (2, 0, 6.0, None, False, True),  # end of the recording
    ]


def test_time_gaps_longer_than_episode_gap_start_episodes(tmp_path):
    frame = pd.DataFrame({"t": [0.0, 1.0, 2.0, 10.0, 11.0], "s": [0, 1, 2, 3, 4], "a": 0, "r": 0.0})
    out = read(tmp_path, frame, state=["s"], action="a", reward="r", time="t", episode_gap=5.0)
    assert out["episode"].tolist() == [0, 0, 0, 1, 1]
    assert out["step"].tolist() == [0, 1, 2, 0, 1]
    assert out["ns.s"].tolist()[:2] == [1.0, 2.0]
    assert math.isnan(out["ns.s"][2])
    assert out["truncated"][2]
    assert out["ns.s"][3] == 4.0


def test_a_dropped_row_removes_the_transitions_into_and_out_of_it(tmp_path):
    frame = pd.DataFrame({"s": ["0", "1", "oops", "3", "4"], "a": 0, "r": 0.0})
    stats = LogStats()
    out = read(
        tmp_path,
        frame,
        stats=stats,
        chunk_rows=2,
        state=["s"],
        action="a",
        reward="r",
        invalid="drop",
    )
    assert out["s.s"].tolist() == [0.0, 1.0, 3.0, 4.0]
    assert out["episode"].tolist() == [0, 0, 0, 0]
    assert out["ns.s"][0] == 1.0
    # Row 2 (s=1) led into the dropped row: no successor, and not a truncation.
    assert math.isnan(out["ns.s"][1])
    assert not out["truncated"][1]
    assert out["ns.s"][2] == 4.0
    assert stats.dropped == {"non-numeric value": 1}
    assert (stats.rows_read, stats.rows, stats.dropped_rows, stats.transitions) == (5, 4, 1, 2)


def test_the_transitions_layout_takes_successors_from_their_columns(tmp_path):
    frame = pd.DataFrame(
        {
            "s": [0, 1, 2, 5],
            "s2": [1, 2, "", 6],
            "a": [0, 1, 0, 1],
            "r": [1.0, 2.0, 3.0, 4.0],
            "end": [0, 0, 1, 0],
        }
    )
    out = read(
        tmp_path,
        frame,
        layout="transitions",
        state=["s"],
        next_state=["s2"],
        action="a",
        reward="r",
        terminated="end",
    )
    assert columns(out, SHAPE)[:2] == [
        (0, 0, 0.0, 1.0, False, False),
        (0, 1, 1.0, 2.0, False, False),
    ]
    assert out["terminated"].tolist() == [False, False, True, False]
    assert math.isnan(out["ns.s"][2])
    assert out["episode"].tolist() == [0, 0, 0, 1]
    assert out["ns.s"][3] == 6.0
    assert not out["truncated"][3]


def test_a_missing_successor_of_a_non_terminal_transition_is_an_error(tmp_path):
    frame = pd.DataFrame({"s": [0, 1], "s2": [1, ""], "a": 0, "r": 0.0})
    path = tmp_path / "log.csv"
    frame.to_csv(path, index=False)
    spec = LogSpec(
        format="csv", layout="transitions", state=["s"], next_state=["s2"], action="a", reward="r"
    )
    msg = f"Cannot read {path}: row 2, column 's2': expected a number, found an empty value"
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        list(read_log(path, spec))


def test_a_log_without_episode_boundaries_is_one_episode_with_a_warning(tmp_path):
    frame = pd.DataFrame({"s": [0, 1, 2], "a": 0, "r": 0.0})
    stats = LogStats()
    out = read(tmp_path, frame, stats=stats, state=["s"], action="a", reward="r")
    assert out["episode"].tolist() == [0, 0, 0]
    assert stats.warnings == [
        warning_message(
            "one-episode",
            "no episode key, terminated/truncated flags or episode_gap: the log is read as one "
            "episode",
        )
    ]


def test_a_log_without_transitions_says_so(tmp_path):
    frame = pd.DataFrame({"run": ["A", "B"], "s": [0, 1], "a": 0, "r": 0.0})
    stats = LogStats()
    read(tmp_path, frame, stats=stats, state=["s"], action="a", reward="r", episode="run")
    assert stats.warnings == [
        warning_message(
            "no-transitions",
            "no row carries a transition (an action and a known or terminal successor)",
        )
    ]


def test_a_final_observation_ends_its_episode(tmp_path):
    frame = pd.DataFrame(
        {"run": ["A"] * 4, "s": [0, 1, 2, 3], "a": [0, nan, 1, 1], "r": [0, nan, 0, 0]}
    )
    out = read(tmp_path, frame, state=["s"], action="a", reward="r", episode="run")
    assert out["episode"].tolist() == [0, 0, 1, 1]
    assert out["ns.s"].tolist()[0] == 1.0
    assert math.isnan(out["action"][1])


@pytest.mark.parametrize("chunk_rows", [1, 3, 100])
def test_time_going_backwards_within_an_episode_is_an_error(tmp_path, chunk_rows):
    frame = pd.DataFrame(
        {"run": ["A", "A", "B", "B", "B"], "t": [5.0, 6.0, 1.0, 2.0, 1.5], "s": 0, "a": 0, "r": 0}
    )
    path = tmp_path / "log.csv"
    frame.to_csv(path, index=False)
    spec = LogSpec(format="csv", state=["s"], action="a", reward="r", episode="run", time="t")
    msg = (
        f"Cannot read {path}: row 5, column 't': expected a time ≥ 2.0 (time must not go "
        "backwards within an episode), found 1.5"
    )
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$"):
        list(read_log(path, spec, chunk_rows=chunk_rows))


@pytest.mark.parametrize("chunk_rows", [1, 100])
def test_an_episode_that_comes_back_is_an_error(tmp_path, chunk_rows):
    frame = pd.DataFrame({"run": ["A", "A", "B", "A"], "s": 0, "a": 0, "r": 0})
    path = tmp_path / "log.csv"
    frame.to_csv(path, index=False)
    spec = LogSpec(format="csv", state=["s"], action="a", reward="r", episode="run")
    msg = (
        f"Cannot read {path}: row 4, column 'run': expected a new episode identifier (the rows "
        "of an episode must be contiguous), found 'A' again"
    )
    with pytest.raises(LogReadError, match=f"^{re.escape(msg)}$") as info:
        list(read_log(path, spec, chunk_rows=chunk_rows))
    assert info.value.fields["row"] == 4
