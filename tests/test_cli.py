import csv
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import core.pipeline
from core.report import Report
from service.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _strict_json(text: str) -> Any:
    """Parse JSON, failing on NaN and infinities (which json.loads accepts by default)."""

    def refuse(name: str) -> None:
        raise AssertionError(f"non-finite number {name} in the report")

    return json.loads(text, parse_constant=refuse)


def _floats(node: Any) -> list[float]:
    if isinstance(node, float):
        return [node]
    if isinstance(node, dict):
        return [f for v in node.values() for f in _floats(v)]
    if isinstance(node, list):
        return [f for v in node for f in _floats(v)]
    return []


def test_table1_through_sigmaq_solve_reproduces_the_papers_row_at_xi_1(tmp_path: Path) -> None:
    out = tmp_path / "report.json"
    code = main(
        ["solve", str(EXAMPLES / "table1.csv"), "--spec", str(EXAMPLES / "table1.json"),
         "--out", str(out), "--quiet"]
    )  # fmt: skip
    assert code == 0
    report = Report.model_validate_json(out.read_text())
    cells = report.solution().cells
    # Table 1, row ξ = 1 (docs/decisions.md#d13): π(1,1) = 0.61, π(2,1) = 0.78.
    assert cells[0].probs[0] == pytest.approx(0.61, abs=0.03)
    assert cells[1].probs[0] == pytest.approx(0.78, abs=0.03)
    assert report.solution().summary.confidence == pytest.approx(0.8413, abs=1e-4)


def test_a_xi_sweep_from_the_command_line_writes_the_curve_and_the_table(tmp_path: Path) -> None:
    out, table = tmp_path / "r.json", tmp_path / "t.csv"
    code = main(
        ["solve", str(EXAMPLES / "table1.csv"), "--spec", str(EXAMPLES / "table1.json"),
         "--xi", "1", "0", "-3", "--out", str(out), "--table", str(table), "--quiet"]
    )  # fmt: skip
    assert code == 0
    report = Report.model_validate_json(out.read_text())
    assert [p.xi for p in report.curve] == [1.0, 0.0, -3.0]
    assert report.spec.solve.xi == [1.0, 0.0, -3.0]
    with table.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 * 2
    assert list(rows[0])[:5] == ["xi", "cell", "s.index", "s.low", "s.high"]
    for row in rows:
        p = [float(row["p[1]"]), float(row["p[2]"])]
        assert sum(p) == pytest.approx(1.0)
        suggested = "1" if p[0] >= p[1] else "2"
        assert row["action_value"] == suggested
        assert row["action"] == str(int(suggested) - 1)
        assert float(row["action_q_u"]) == float(row[f"q_u[{suggested}]"])
    # Table 1, row ξ = −3: state 1 switches to action 2, state 2 keeps action 1.
    last = [r for r in rows if r["xi"] == "-3.0"]
    assert [r["action_value"] for r in last] == ["2", "1"]


def test_the_boiler_example_runs_end_to_end_and_its_report_validates(tmp_path: Path) -> None:
    out, table = tmp_path / "boiler.json", tmp_path / "boiler.csv"
    # The example's default objective: improvement over today's operation.
    code = main(
        ["solve", str(EXAMPLES / "boiler.csv"), "--spec", str(EXAMPLES / "boiler.json"),
         "--xi", "1", "--out", str(out), "--table", str(table), "--quiet"]
    )  # fmt: skip
    assert code == 0
    text = out.read_text()
    data = _strict_json(text)
    assert all(math.isfinite(x) for x in _floats(data))
    report = Report.model_validate_json(text)
    assert [d.name for d in report.dims] == [
        "drum_pressure", "drum_level", "steam_flow", "feedwater_temp"
    ]  # fmt: skip
    assert report.dims[0].edges == pytest.approx([80, 90, 100, 110, 120, 130, 140])
    assert report.dims[2].edges == [0, 20, 40, 60, 80, 100]
    assert [a.value for a in report.actions] == [-1.0, 0.0, 1.0]
    assert len(report.solution().cells) == 6 * 6 * 5 * 6
    assert report.coverage.rows == 3300
    assert report.model_check.applicable
    assert report.solution().summary.evaluation == "full"
    imp = report.solution().improvement
    assert (imp.method, imp.corrected) == ("sigmaq", True)
    # Too little data on the pairs it would change: keep today's operation, everywhere.
    assert imp.verdict == "collect-more-data"
    assert imp.collect_more
    assert all(c.deferred for c in report.solution().cells)
    # The raw data never appear; every cell of the table is there, with its deferral.
    with table.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 * 6 * 5 * 6
    assert {r["deferred"] for r in rows} == {"1"}


def test_python_dash_m_service_runs_the_cli_with_exit_code_0(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "service", "solve", str(EXAMPLES / "table1.csv"),
         "--spec", str(EXAMPLES / "table1.json")],
        capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1], check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = Report.model_validate_json(result.stdout)
    assert report.solution().xi == 1.0
    assert "sigmaq: ξ = 1: collect-more-data (certain-optimal): E[ΔV] " in result.stderr
    assert "Traceback" not in result.stderr


def _bad_spec(tmp_path: Path) -> Path:
    spec = json.loads((EXAMPLES / "boiler.json").read_text())
    spec["grid"]["dims"][1]["bins"] = 0
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(spec))
    return path


@pytest.mark.parametrize(
    ("case", "message"),
    [
        (
            "zero-bins",
            "sigmaq: error: Invalid {tmp}/bad.json: grid.dims[1].bins: must be ≥ 1, got 0",
        ),
        (
            "missing-spec",
            "sigmaq: error: Cannot read the specification '{tmp}/nope.json': "
            "[Errno 2] No such file or directory: '{tmp}/nope.json'",
        ),
        ("bad-xi", ""),
        ("unknown-action", "sigmaq: error: unknown action 7.0; the actions are [1, 2]"),
    ],
)
def test_bad_input_exits_with_2_and_a_one_line_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, message: str
) -> None:
    log, spec = EXAMPLES / "table1.csv", EXAMPLES / "table1.json"
    extra: list[str] = []
    if case == "zero-bins":
        log, spec = EXAMPLES / "boiler.csv", _bad_spec(tmp_path)
    elif case == "missing-spec":
        spec = tmp_path / "nope.json"
    elif case == "bad-xi":
        extra = ["--xi", "nan"]
    else:
        spec_data = json.loads(spec.read_text())
        spec_data["grid"]["action"] = {"kind": "discrete", "values": [1, 2]}
        spec = tmp_path / "t1.json"
        spec.write_text(json.dumps(spec_data))
        log = tmp_path / "t1.csv"
        shutil.copy(EXAMPLES / "table1.csv", log)
        log.write_text(log.read_text() + "2,7,0,1\n")
    code = main(["solve", str(log), "--spec", str(spec), *extra, "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.splitlines()
    assert len(lines) == 1
    if case == "bad-xi":
        # The problem list is the spec module's; the CLI names the file and the override.
        assert lines[0].startswith(f"sigmaq: error: Invalid {spec} with --xi [nan]: solve.xi")
        assert "finite" in lines[0]
    else:
        assert lines[0] == message.format(tmp=tmp_path)


def test_a_missing_log_exits_with_2_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "missing.csv"
    code = main(["solve", str(log), "--spec", str(EXAMPLES / "table1.json"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("sigmaq: error: ")
    assert str(log) in err
    assert err.count("\n") == 1


def test_an_internal_failure_exits_with_1_without_a_traceback(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def broken(*_: object, **__: object) -> None:
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(core.pipeline, "run", broken)
    code = main(["solve", str(EXAMPLES / "table1.csv"), "--spec", str(EXAMPLES / "table1.json")])
    err = capsys.readouterr().err
    assert code == 1
    assert err == (
        "sigmaq: internal error (ZeroDivisionError: division by zero); this is a bug, "
        "rerun with --traceback and report it\n"
    )


def test_bad_arguments_exit_with_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["solve", "log.csv"]) == 2
    assert "the following arguments are required: --spec" in capsys.readouterr().err


def test_serve_and_openapi_call_the_service_functions(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    calls: list[dict[str, object]] = []
    monkeypatch.setattr("service.server.serve", lambda **kw: calls.append(kw))
    monkeypatch.setattr("service.openapi.generate", lambda: '{"openapi": "3.1.0"}\n')
    assert main(["serve", "--port", "8123", "--data-dir", str(tmp_path)]) == 0
    assert calls == [{"host": None, "port": 8123, "data_dir": tmp_path}]
    out = tmp_path / "openapi.json"
    assert main(["openapi", "--out", str(out)]) == 0
    assert out.read_text() == '{"openapi": "3.1.0"}\n'
    assert main(["openapi"]) == 0
    assert capsys.readouterr().out == '{"openapi": "3.1.0"}\n'


def test_serve_refusing_a_public_bind_without_keys_says_why_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("SIGMAQ_API_KEYS", raising=False)
    code = main(["serve", "--host", "0.0.0.0", "--data-dir", str(tmp_path)])
    assert code == 2
    assert capsys.readouterr().err == (
        "sigmaq: error: invalid configuration: refusing to bind to '0.0.0.0' without "
        "API keys: set SIGMAQ_API_KEYS (comma-separated) or bind to 127.0.0.1\n"
    )
