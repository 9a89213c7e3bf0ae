"""Decompression bombs are refused before they are inflated (issue 12, item 5)."""

import tracemalloc

import pytest

from core.errors import LogReadError
from core.logs import read_log
from core.spec import LogSpec
from tests.broken_files import MCAP_SPEC, lz4_bomb, zstd_bomb

_MIB = 1 << 20
TOTAL = 200 * _MIB


@pytest.mark.parametrize(
    ("build", "declared", "peak_mib"),
    [
        (zstd_bomb, 1000, 4),
        (lz4_bomb, 1000, 4),
        # Declaring 8 MiB (under the limit): the reader inflates at most that much, then stops.
        (zstd_bomb, 8 * _MIB, 12),
    ],
)
def test_a_bomb_is_refused_holding_at_most_its_declared_size(tmp_path, build, declared, peak_mib):
    path = tmp_path / "bomb.mcap"
    path.write_bytes(build(total=TOTAL, declared=declared))
    spec = LogSpec.model_validate({**MCAP_SPEC, "record_size_limit": 64 * _MIB})
    tracemalloc.start()
    try:
        with pytest.raises(LogReadError) as info:
            list(read_log(path, spec))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert info.value.message == (
        f"Cannot read {path}: the chunk at byte 111 inflates to more bytes than the {declared} "
        f"it declares (over {declared} bytes); the file is corrupt or a decompression bomb"
    )
    # the 200 MiB are never held (the file itself is a few hundred KB)
    assert peak < peak_mib * _MIB + path.stat().st_size * 2, peak
