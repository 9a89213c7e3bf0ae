"""The CLI's progress bar: stages in order with an ETA on a terminal, nothing otherwise."""

import io
import json
import os
import pty
import re
import subprocess
import sys
from pathlib import Path

import pytest
from rich.console import Console

from core.pipeline import run
from core.spec import parse_spec
from service.cli import main
from service.cli_progress import RunProgress
from tests.service.conftest import LOG_SPEC, chain_log

SOLVE = {"objective": "certain-optimal", "xi": [0, 1], "gamma": 0.9}
STAGES = ["read", "grid", "count", "fit", "solve ξ 1 of 2", "solve ξ 2 of 2", "evaluate", "check"]


@pytest.fixture
def files(tmp_path: Path) -> tuple[Path, Path]:
    log, spec = tmp_path / "chain.csv", tmp_path / "spec.json"
    log.write_text(chain_log(), encoding="utf-8")
    # No grid: the automatic grid needs the data, so the run has a grid pass.
    spec.write_text(json.dumps({"log": LOG_SPEC, "solve": SOLVE}), encoding="utf-8")
    return log, spec


def _in_order(text: str, names: list[str]) -> list[int]:
    return [text.find(n) for n in names]


def test_the_bar_shows_every_stage_in_order_and_an_eta(files: tuple[Path, Path]) -> None:
    log, spec_path = files
    spec = parse_spec(json.loads(spec_path.read_text(encoding="utf-8")))
    console = Console(record=True, force_terminal=True, width=120)
    with RunProgress(console) as bar:
        run(log, spec, fit_progress=bar.fit, solve_progress=bar.solve, stage=bar.stage)
    text = console.export_text()
    where = _in_order(text, STAGES)
    assert -1 not in where, where
    assert where == sorted(where)
    assert "480 rows" in text  # the grid pass's last figure, drawn before the count pass starts
    assert re.search(r"ETA \d+:\d\d:\d\d", text)


def test_sigmaq_solve_draws_the_bar_on_a_pseudo_terminal(
    files: tuple[Path, Path], tmp_path: Path
) -> None:
    log, spec = files
    master, slave = pty.openpty()
    out = tmp_path / "report.json"
    args = [sys.executable, "-m", "service.cli", "solve", str(log), "--spec", str(spec)]
    with subprocess.Popen(
        [*args, "--out", str(out)], stdout=subprocess.DEVNULL, stderr=slave, stdin=slave
    ) as child:
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        assert child.wait(timeout=120) == 0
    os.close(master)
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", b"".join(chunks).decode("utf-8", "replace"))
    where = _in_order(text, STAGES)
    assert -1 not in where, text
    assert where == sorted(where)
    assert "ETA" in text
    assert "sigmaq: model check" in text  # the summary still follows the bar
    assert out.exists()


def test_no_bar_when_stderr_is_not_a_terminal_and_nothing_with_quiet(
    files: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log, spec = files
    out = str(tmp_path / "r.json")
    assert main(["solve", str(log), "--spec", str(spec), "--out", out]) == 0
    err = capsys.readouterr().err
    assert "ETA" not in err
    assert "solve ξ 1 of 2" not in err
    assert all(line.startswith("sigmaq: ") for line in err.splitlines()), err
    assert main(["solve", str(log), "--spec", str(spec), "--out", out, "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_a_bar_on_a_stream_that_is_no_terminal_writes_nothing() -> None:
    stream = io.StringIO()
    with RunProgress.for_stream(stream, quiet=False) as bar:
        bar.stage("read")
        bar.fit("grid", 10)
        bar.solve(0.5, 3, 0.1)
    assert stream.getvalue() == ""
