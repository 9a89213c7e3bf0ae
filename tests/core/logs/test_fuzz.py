"""Property-based fuzz of the readers: a mutated valid file is a LogReadError or a valid table.

Byte flips, truncations and insertions into valid CSV and MCAP files (JSON with zstd, lz4 or no
compression, protobuf, ROS 2). Whatever the bytes, reading ends in one of two ways: a
:class:`LogReadError` (a 4xx) or canonical chunks; any other exception is a bug (a 500).
Bounded: derandomised, about 25 s in all on one core.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import CompressionType

from core import table
from core.errors import LogReadError
from core.logs import read_log
from core.spec import LogSpec
from tests.core.logs import builders
from tests.core.logs.test_sources import COMMON

SEEDS: dict[str, tuple[bytes, LogSpec]] = {}


def _seed(kind: str) -> tuple[bytes, LogSpec]:
    if kind not in SEEDS:
        tmp = Path(tempfile.mkdtemp())
        if kind == "csv":
            path = builders.write_csv(tmp / "log.csv", builders.step_rows())
            spec = LogSpec(format="csv", time="t", **COMMON)
        else:
            messages = builders.step_messages()
            if kind.startswith("json"):
                compression = {
                    "json-zstd": CompressionType.ZSTD,
                    "json-lz4": CompressionType.LZ4,
                    "json-none": CompressionType.NONE,
                }[kind]
                path = builders.write_json_mcap(tmp / "l.mcap", messages, compression=compression)
            elif kind == "protobuf":
                path = builders.write_protobuf_mcap(tmp / "l.mcap", messages)
            else:
                path = builders.write_ros2_mcap(tmp / "l.mcap", messages)
            spec = LogSpec(format="mcap", topic="/step", record_size_limit=1 << 20, **COMMON)
        SEEDS[kind] = (path.read_bytes(), spec)
    return SEEDS[kind]


_OP = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, 1 << 16), st.integers(1, 255)),
    st.tuples(st.just("cut"), st.integers(0, 1 << 16), st.just(0)),
    st.tuples(st.just("insert"), st.integers(0, 1 << 16), st.integers(0, 255)),
)


def _mutate(data: bytes, ops: list[tuple[str, int, int]]) -> bytes:
    out = bytearray(data)
    for op, at, value in ops:
        if not out:
            break
        at %= len(out)
        if op == "flip":
            out[at] ^= value
        elif op == "cut":
            del out[at:]
        else:
            out[at:at] = bytes([value]) * (1 + value % 8)
    return bytes(out)


@pytest.mark.parametrize("kind", ["csv", "json-zstd", "json-lz4", "json-none", "protobuf", "ros2"])
@settings(
    max_examples=120,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(ops=st.lists(_OP, min_size=1, max_size=4))
def test_a_mutated_file_is_a_log_read_error_or_a_valid_table(kind, ops, tmp_path):
    data, spec = _seed(kind)
    path = tmp_path / ("log.csv" if kind == "csv" else "log.mcap")
    path.write_bytes(_mutate(data, ops))
    message = None
    try:
        frames = list(read_log(path, spec, chunk_rows=3))
    except LogReadError as err:
        message = err.message
    if message is not None:
        assert message.startswith(f"Cannot read {path}: ")
        return
    frame = pd.concat(frames, ignore_index=True)
    assert list(frame.columns) == table.canonical_columns(spec.state)
    assert len(frame) > 0
