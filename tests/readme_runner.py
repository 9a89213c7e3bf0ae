"""Run the README's shell sessions and compare what they print with what the README shows.

The conventions (also stated in the HTML comment at the top of README.md and in
docs/decisions.md, "The README is executed"):

- A *shell block* is an indented code block, or a fenced one whose language is ``bash``, ``sh``,
  ``shell``, ``console`` or empty. Other fenced blocks (``json``, ``yaml``, …) are not run.
- A shell block either holds a session (lines starting with ``$ ``: a command, continued on the
  next lines while it ends in ``\\`` or a quote is open; the lines below it, up to the next
  ``$ ``, are its expected output) or carries the marker ``<!-- readme-test: skip REASON -->``
  on the line before it (blank lines between allowed). Anything else is a problem, and so is
  an indented ``$ `` line glued to a paragraph (Markdown renders it as text, not as a block).
- Expected output: ``…`` stands for any text (several lines too); a run of whitespace matches
  any whitespace, none included (outputs are wrapped freely); an id (``ds_``, ``md_``, ``po_``,
  ``jb_`` and 16 hex digits) matches any id of that kind, and the first time it does, the README
  id stands for the real one in later commands and outputs; ISO timestamps match any
  timestamp; a number matches a number within a relative :data:`RTOL` (absolute
  :data:`ATOL`), and a number followed by ``s`` or ``ms`` (a duration) matches any number.
  A command with no lines below it must print nothing.

The runner is its own (about 200 lines) rather than mktestdocs or pytest-examples: those run
Python blocks, or a bash block as a whole, and compare nothing; a session needs its commands
run one by one in one shell, with ids carried from one output into the next command.
"""

from __future__ import annotations

import contextlib
import os
import re
import select
import shlex
import signal
import subprocess
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "ATOL",
    "RTOL",
    "Block",
    "Shell",
    "Step",
    "compare",
    "parse_blocks",
    "steps",
]

RTOL = 1e-6
ATOL = 1e-9
SHELL_LANGUAGES = frozenset({"", "bash", "sh", "shell", "console"})
MARKER = re.compile(r"^<!--\s*readme-test:\s*skip\b(?P<reason>.*?)-->\s*$")
ID = r"(?:ds|md|po|jb)_[0-9a-f]{16}"
TIME = r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(?:\.\d+)?(?:Z|[+-]\d\d:\d\d)?"
NUMBER = r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?"
_TOKEN = re.compile(
    rf"(?P<ellipsis>…)|(?P<ws>\s+)|(?P<id>\b{ID}\b)|(?P<time>{TIME})"
    rf"|(?P<duration>(?<![\w.]){NUMBER}(?=\s?m?s\b))|(?P<num>(?<![\w.]){NUMBER}(?![\w]|\.\d))"
)


@dataclass(frozen=True)
class Block:
    """A code block of the README.

    Attributes:
        line: 1-based line of its first content line.
        lines: Its content lines, common indentation removed.
        shell: Whether it is a shell block (indented, or fenced as a shell language).
        skip: The marker's reason when the block is marked not to run, else None.
    """

    line: int
    lines: tuple[str, ...]
    shell: bool
    skip: str | None


@dataclass(frozen=True)
class Step:
    """One command of a session and the output the README shows for it."""

    line: int
    command: str
    expected: str


def parse_blocks(text: str) -> tuple[list[Block], list[str]]:
    """The code blocks of a Markdown text, and the problems of its shell blocks.

    Returns:
        The blocks in order, and one message per shell block that is neither a session nor
        marked, and per ``$ `` line that Markdown does not render as code.
    """
    lines = text.splitlines()
    blocks: list[Block] = []
    problems: list[str] = []
    marker: str | None = None
    i = 0
    while i < len(lines):
        line = lines[i]
        fence = re.match(r"^ {0,3}(`{3,}|~{3,})\s*([\w+-]*)", line)
        previous_blank = i == 0 or not lines[i - 1].strip()
        if fence:
            end = i + 1
            while end < len(lines) and not lines[end].lstrip().startswith(fence.group(1)):
                end += 1
            body = lines[i + 1 : end]
            shell = fence.group(2).lower() in SHELL_LANGUAGES
            blocks.append(Block(i + 2, tuple(body), shell, marker))
            marker, i = None, end + 1
        elif line.startswith("    ") and previous_blank:
            end = i
            while end < len(lines) and (lines[end].startswith("    ") or not lines[end].strip()):
                end += 1
            while not lines[end - 1].strip():
                end -= 1
            body = [raw[4:] for raw in lines[i:end]]
            blocks.append(Block(i + 1, tuple(body), True, marker))
            marker, i = None, end
        else:
            found = MARKER.match(line.strip())
            if found:
                marker = found.group("reason").strip(" :—-") or "no reason given"
            elif line.strip():
                marker = None
                if line.startswith("    $ "):
                    problems.append(
                        f"line {i + 1}: a '$ ' line inside a paragraph renders as text; "
                        "put a blank line before it"
                    )
            i += 1
    for block in blocks:
        if block.shell and block.skip is None and not _is_session(block):
            problems.append(
                f"line {block.line}: a shell block that is neither a session ('$ ' commands "
                "with their output) nor marked <!-- readme-test: skip REASON -->"
            )
    return blocks, problems


def _is_session(block: Block) -> bool:
    return bool(block.lines) and block.lines[0].startswith("$ ")


def _complete(command: str) -> bool:
    if command.endswith("\\"):
        return False
    try:
        shlex.split(command, comments=False, posix=True)
    except ValueError:  # "No closing quotation"
        return False
    return True


def steps(block: Block) -> list[Step]:
    """The commands of a session block with their expected outputs."""
    result: list[Step] = []
    i = 0
    lines = block.lines
    while i < len(lines):
        start = i
        command = lines[i][2:]
        i += 1
        while not _complete(command) and i < len(lines):
            command += "\n" + lines[i]
            i += 1
        output = []
        while i < len(lines) and not lines[i].startswith("$ "):
            output.append(lines[i])
            i += 1
        result.append(Step(block.line + start, command, "\n".join(output).strip()))
    return result


def compare(expected: str, actual: str, ids: dict[str, str]) -> str | None:
    """Check an output against the README's version of it, learning ids on a match.

    Args:
        expected: The output as the README shows it.
        actual: What the command printed.
        ids: README id -> real id, updated with the ids this output introduces.

    Returns:
        None on a match, else what differs.
    """
    pattern, kinds = _pattern(expected, ids)
    found = re.fullmatch(pattern, actual.strip(), flags=re.DOTALL)
    if found is None:
        return "the output does not have the README's shape"
    learned: dict[str, str] = {}
    for index, (kind, value) in enumerate(kinds, start=1):
        got = found.group(index)
        if kind == "num":
            want = float(value)
            if abs(float(got) - want) > ATOL + RTOL * abs(want):
                return f"number {got} where the README shows {value}"
        elif kind == "id":
            learned.setdefault(value, got)
            if learned[value] != got:
                return f"README id {value} stands for both {learned[value]} and {got}"
    ids.update(learned)
    return None


def _pattern(expected: str, ids: Mapping[str, str]) -> tuple[str, list[tuple[str, str]]]:
    parts: list[str] = []
    kinds: list[tuple[str, str]] = []
    position = 0
    for token in _TOKEN.finditer(expected):
        parts.append(re.escape(expected[position : token.start()]))
        position = token.end()
        kind, value = token.lastgroup, token.group()
        if kind == "ellipsis":
            parts.append(".*?")
        elif kind == "ws":
            parts.append(r"\s*")
        elif kind == "id" and value in ids:
            parts.append(re.escape(ids[value]))
        elif kind == "id":
            parts.append(f"({value[:2]}_[0-9a-f]{{16}})")
            kinds.append(("id", value))
        elif kind == "time":
            parts.append(TIME)
        elif kind == "duration":
            parts.append(NUMBER)
        else:
            parts.append(f"({NUMBER})")
            kinds.append(("num", value))
    parts.append(re.escape(expected[position:]))
    return "".join(parts), kinds


class Shell:
    """One bash process that runs commands one at a time, each with its own output file.

    ``$?`` carries over from one command to the next, as in a terminal; so do variables,
    functions and the working directory.
    """

    _DONE = "__readme_step_done__"

    def __init__(self, cwd: Path, env: Mapping[str, str]) -> None:
        self._dir = cwd
        self._count = 0
        self._process = subprocess.Popen(
            ["bash", "--norc", "--noprofile"],
            cwd=cwd,
            env=dict(env),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self._send("__rc=0\n")

    def run(self, command: str, timeout: float) -> str:
        """Run one command; return what it printed on stdout and stderr, interleaved."""
        self._count += 1
        out = self._dir / f".readme-step-{self._count}.out"
        self._send(
            f"(exit $__rc)\n{{ {command}\n}} > {shlex.quote(str(out))} 2>&1 < /dev/null\n"
            f"__rc=$?\necho {self._DONE}\n"
        )
        self._wait_done(timeout, command)
        text = out.read_text(encoding="utf-8", errors="replace")
        out.unlink()
        return text

    def close(self) -> None:
        """Stop the shell and anything it left running."""
        if self._process.stdin is not None:
            self._process.stdin.close()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self._process.wait(timeout=5)
        with contextlib.suppress(ProcessLookupError):  # the group may be gone already
            os.killpg(self._process.pid, signal.SIGKILL)
        self._process.wait(timeout=5)
        if self._process.stdout is not None:
            self._process.stdout.close()

    def _send(self, text: str) -> None:
        assert self._process.stdin is not None
        self._process.stdin.write(text.encode("utf-8"))
        self._process.stdin.flush()

    def _wait_done(self, timeout: float, command: str) -> None:
        assert self._process.stdout is not None
        fd = self._process.stdout.fileno()
        seen = b""
        deadline = time.monotonic() + timeout
        while self._DONE.encode() not in seen:
            remaining = deadline - time.monotonic()
            ready, _, _ = select.select([fd], [], [], max(remaining, 0))
            if not ready:
                msg = f"no end after {timeout} s: {command!r}"
                raise TimeoutError(msg)
            chunk = os.read(fd, 4096)
            if not chunk:
                msg = f"the shell exited while running {command!r}"
                raise RuntimeError(msg)
            seen += chunk
