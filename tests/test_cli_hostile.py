"""The CLI on hostile spec files: exit 2 with one line naming the problem (issue 12, item 2)."""

from __future__ import annotations

from pathlib import Path

import pytest

from service.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_a_spec_file_nested_200000_deep_exits_2_saying_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str
) -> None:
    spec = tmp_path / f"deep{suffix}"
    spec.write_text("[" * 200_000 + "]" * 200_000)
    code = main(["solve", str(EXAMPLES / "table1.csv"), "--spec", str(spec), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"sigmaq: error: Cannot parse {str(spec)!r}: it is nested more than 64 levels deep "
        "(a specification needs fewer than 10)"
    )
