"""Run README.md: every shell session against a real ``sigmaq serve``, outputs compared.

The conventions are in ``tests/readme_runner.py`` (and at the top of README.md). The sessions run
in order in one bash, in a temp directory holding a copy of ``examples/`` and a ``.venv`` link to
this interpreter's environment, against one server on a free port with a fresh data directory,
no API keys and ``SIGMAQ_INLINE_BYTES=65536`` (as the README says), so that the boiler upload
is parsed as a job. ``http://127.0.0.1:8000`` and ``--port 8000`` in a command, and
``127.0.0.1:8000`` and ``port 8000`` in an output, stand for that server's.
"""

from __future__ import annotations

import os
import re
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.readme_runner import Block, Shell, Step, compare, parse_blocks, steps
from tests.service._server import running_server

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
README_PORT = 8000
STEP_TIMEOUT_S = 60.0
ID_IN_TEXT = r"\b(?:ds|md|po|jb)_[0-9a-f]{16}\b"
SERVER_ENV = {"SIGMAQ_API_KEYS": "", "SIGMAQ_INLINE_BYTES": "65536"}


def _substitute(text: str, ids: dict[str, str], port: int, *, command: bool) -> str:
    for readme_id, real_id in ids.items():
        text = text.replace(readme_id, real_id)
    text = text.replace(f"127.0.0.1:{README_PORT}", f"127.0.0.1:{port}")
    flag = "--port " if command else "port "
    return text.replace(f"{flag}{README_PORT}", f"{flag}{port}")


def _session_env(work: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("SIGMAQ_")}
    env.pop("PYTHONPATH", None)
    env.update(LC_ALL="C.UTF-8", HOME=str(work))
    return env


def test_the_readme_has_no_shell_block_that_is_neither_run_nor_marked() -> None:
    blocks, problems = parse_blocks(README)
    assert problems == []
    assert sum(1 for b in blocks if b.shell and b.skip is None) >= 10


@dataclass(frozen=True)
class Outcome:
    """One command as run: what it printed, how long it took, and what differs (None: nothing)."""

    step: Step
    printed: str
    seconds: float
    why: str | None


def run_readme(text: str, tmp_path: Path) -> list[Outcome]:
    """Run every session of ``text`` in order against a fresh server; one outcome per command."""
    work = tmp_path / "work"
    work.mkdir()
    shutil.copytree(ROOT / "examples", work / "examples")
    (work / ".venv").symlink_to(Path(sys.prefix))
    blocks, _ = parse_blocks(text)
    sessions = [s for b in blocks if b.shell and b.skip is None for s in steps(b)]
    ids: dict[str, str] = {}
    outcomes: list[Outcome] = []
    with running_server(tmp_path / "data", log_path=tmp_path / "server.log", env=SERVER_ENV) as srv:
        shell = Shell(work, _session_env(work))
        try:
            for step in sessions:
                unknown = set(re.findall(ID_IN_TEXT, step.command)) - set(ids)
                if unknown:
                    why = f"ids {sorted(unknown)} appear before any output introduced them"
                    outcomes.append(Outcome(step, "", 0.0, why))
                    continue
                command = _substitute(step.command, ids, srv.port, command=True)
                started = time.monotonic()
                printed = shell.run(command, STEP_TIMEOUT_S)
                seconds = time.monotonic() - started
                expected = _substitute(step.expected, ids, srv.port, command=False)
                outcomes.append(Outcome(step, printed, seconds, compare(expected, printed, ids)))
        finally:
            shell.close()
    return outcomes


def test_every_readme_session_prints_what_the_readme_shows(tmp_path: Path) -> None:
    outcomes = run_readme(README, tmp_path)
    failures = [_failure(o) for o in outcomes if o.why is not None]
    if failures:
        total = sum(o.seconds for o in outcomes)
        pytest.fail(
            "\n\n".join([*failures, f"({len(outcomes)} commands, {total:.1f} s)"]), pytrace=False
        )


def _failure(outcome: Outcome) -> str:
    step = outcome.step
    return (
        f"README line {step.line}: {outcome.why}\n$ {step.command}\n--- README shows:\n"
        f"{step.expected}\n--- printed:\n{outcome.printed.rstrip()[:4000]}"
    )


# The runner itself, on small texts.

SAMPLE = """Intro.

    $ echo hi
    hi

<!-- readme-test: skip starts a server -->

    make serve

```json
{"not": "run"}
```

```bash
$ printf 'a\\n  b\\n'
a b
```
"""


def test_the_parser_finds_sessions_markers_and_other_blocks() -> None:
    blocks, problems = parse_blocks(SAMPLE)
    assert problems == []
    assert [(b.shell, b.skip) for b in blocks] == [
        (True, None),
        (True, "starts a server"),
        (False, None),
        (True, None),
    ]
    assert steps(blocks[0]) == [Step(3, "echo hi", "hi")]


def test_an_unmarked_block_without_commands_and_a_glued_prompt_are_problems() -> None:
    text = "Text.\n\n    make serve\n\nA paragraph\n    $ echo glued\n"
    _, problems = parse_blocks(text)
    assert len(problems) == 2
    assert problems[0].startswith("line 6: a '$ ' line inside a paragraph")
    assert problems[1].startswith("line 3: a shell block that is neither")


def test_a_command_continues_while_a_quote_is_open_or_a_line_ends_in_a_backslash() -> None:
    block = Block(
        1, ('$ curl -d \'{"a": 1,', '  "b": 2}\' \\', "  -s x", "out", "$ true"), True, None
    )
    assert [s.command for s in steps(block)] == [
        'curl -d \'{"a": 1,\n  "b": 2}\' \\\n  -s x',
        "true",
    ]
    assert steps(block)[0].expected == "out"


def test_compare_learns_ids_and_holds_them_to_one_meaning() -> None:
    ids: dict[str, str] = {}
    readme = '{"id":"ds_0000000000000001",…,"status":"ready"}'
    assert compare(readme, '{"id":"ds_abcdefabcdefabcd","n":3,"status":"ready"}', ids) is None
    assert ids == {"ds_0000000000000001": "ds_abcdefabcdefabcd"}
    twice = "ds_0000000000000002 ds_0000000000000002"
    assert compare(twice, "ds_1111111111111111 ds_2222222222222222", {}) is not None


def test_compare_checks_numbers_to_the_stated_precision_and_ignores_durations() -> None:
    assert compare("q 14.8437183", "q 14.84371835", {}) is None
    why = compare("q 14.8437183", "q 14.8438", {})
    assert why == "number 14.8438 where the README shows 14.8437183"
    assert compare("took 15.3 s", "took 2.1 s", {}) is None
    assert compare("at 2026-12-17T01:04:05Z", "at 2027-01-01T00:00:00.123+00:00", {}) is None


def test_compare_wraps_freely_but_not_past_a_missing_word() -> None:
    assert compare('{"a":1,\n "b": "x y"}', '{"a":1,"b": "x   y"}', {}) is None
    assert compare("the best\n   candidate", "the best candidate", {}) is None
    assert compare("the best candidate", "the candidate", {}) is not None
    assert compare("", "something", {}) is not None
