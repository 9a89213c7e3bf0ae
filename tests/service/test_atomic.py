import json
import re
from pathlib import Path
from typing import IO

import numpy as np
import pytest

from service.atomic import (
    TEMP_PREFIX,
    atomic_path,
    atomic_write,
    remove_temp_files,
    write_json,
    write_npz,
)


class Boom(Exception):
    pass


def test_a_write_that_fails_midway_leaves_no_partial_file(tmp_path: Path) -> None:
    target = tmp_path / "artifact.bin"

    def write(fh: IO[bytes]) -> None:
        fh.write(b"x" * 10_000)
        raise Boom

    with pytest.raises(Boom):
        atomic_write(target, write)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_rewrite_keeps_the_previous_content(tmp_path: Path) -> None:
    target = tmp_path / "report.json"
    write_json(target, {"v": 1})

    def write(fh: IO[bytes]) -> None:
        fh.write(b'{"v": 2, "trunc')
        raise Boom

    with pytest.raises(Boom):
        atomic_write(target, write)
    assert json.loads(target.read_text()) == {"v": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]


def test_atomic_path_publishes_only_on_success(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "table.parquet"
    with atomic_path(target) as tmp:
        tmp.write_bytes(b"abc")
        assert tmp.parent == target.parent
        assert tmp.name.startswith(TEMP_PREFIX)
        assert not target.exists()
    assert target.read_bytes() == b"abc"
    assert [p.name for p in target.parent.iterdir()] == ["table.parquet"]


def test_json_refuses_nan_and_writes_nothing(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"^Out of range float values are not JSON compliant"):
        write_json(tmp_path / "a.json", {"x": float("nan")})
    assert list(tmp_path.iterdir()) == []


def test_npz_round_trips_without_pickle(tmp_path: Path) -> None:
    arrays = {"a": np.arange(5, dtype=np.int64), "b": np.linspace(0.0, 1.0, 4)}
    write_npz(tmp_path / "m.npz", arrays)
    with np.load(tmp_path / "m.npz", allow_pickle=False) as loaded:
        assert sorted(loaded.files) == ["a", "b"]
        np.testing.assert_array_equal(loaded["a"], arrays["a"])
        np.testing.assert_array_equal(loaded["b"], arrays["b"])


def test_npz_refuses_object_arrays(tmp_path: Path) -> None:
    msg = "array 'o' has dtype object, which cannot be stored without pickle"
    with pytest.raises(TypeError, match=f"^{re.escape(msg)}$"):
        write_npz(tmp_path / "m.npz", {"o": np.array([{"k": 1}], dtype=object)})
    assert list(tmp_path.iterdir()) == []


def test_leftover_temp_files_are_removed_and_others_kept(tmp_path: Path) -> None:
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / f"{TEMP_PREFIX}abc-table.parquet").write_bytes(b"partial")
    (tmp_path / f"{TEMP_PREFIX}x").write_bytes(b"partial")
    (tmp_path / "d" / "table.parquet").write_bytes(b"whole")
    assert remove_temp_files(tmp_path) == 2
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == [
        "d",
        "d/table.parquet",
    ]
