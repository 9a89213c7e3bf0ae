"""One registry of warning codes: every emitted code is in it, every entry is emitted."""

import re
import subprocess
import sys
from pathlib import Path

from core.report import report_warning
from core.warning_codes import REMEDY_PREFIX, WARNING_CODES, warning_detail, warning_message

ROOT = Path(__file__).resolve().parents[2]
_EMIT = re.compile(r"\b(?:report_warning|warning_message)\(\s*\"([^\"]+)\"")


def _sources() -> dict[Path, str]:
    return {
        p: p.read_text(encoding="utf-8")
        for d in ("core", "service")
        for p in sorted((ROOT / d).rglob("*.py"))
    }


def test_every_emitted_code_is_registered_and_every_registered_code_is_emitted() -> None:
    emitted = {code for text in _sources().values() for code in _EMIT.findall(text)}
    assert emitted == set(WARNING_CODES)


def test_warnings_are_built_only_through_the_registry() -> None:
    # A ReportWarning(...) or a literal code= elsewhere would bypass the remedy.
    schema = ROOT / "core" / "report" / "schema.py"
    for path, text in _sources().items():
        built = re.findall(r"(?<!class )ReportWarning\(", text)
        assert len(built) == (1 if path == schema else 0), path
        assert not re.search(r"\bcode=\"", text), path


def test_the_message_is_the_finding_then_the_remedy() -> None:
    w = report_warning("clipped", "3 row(s) had state values outside the grid")
    remedy = WARNING_CODES["clipped"].remedy
    assert w.message == f"3 row(s) had state values outside the grid.{REMEDY_PREFIX}{remedy}"
    assert warning_detail(w.message) == "3 row(s) had state values outside the grid."
    assert warning_message("start", "assumed.") == f"assumed.{REMEDY_PREFIX}" + (
        WARNING_CODES["start"].remedy
    )


def test_every_entry_says_what_it_means_and_what_to_do_in_sentences() -> None:
    for code, entry in WARNING_CODES.items():
        assert entry.code == code
        assert re.fullmatch(r"[a-z]+(-[a-z]+)*", code)
        assert entry.meaning.endswith(".")
        assert entry.remedy.endswith(".")
        assert entry.remedy[0].isupper()


def test_docs_warnings_md_is_generated_from_the_registry() -> None:
    done = subprocess.run(
        [sys.executable, str(ROOT / "docs" / "make_warnings.py"), "--check"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    table = (ROOT / "docs" / "warnings.md").read_text(encoding="utf-8")
    for code, entry in WARNING_CODES.items():
        assert f"| `{code}` | {entry.where} | {entry.meaning} | {entry.remedy} |" in table


def test_the_readme_links_the_table() -> None:
    assert "(docs/warnings.md)" in (ROOT / "README.md").read_text(encoding="utf-8")
