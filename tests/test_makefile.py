"""The Makefile's two entry points: ``make serve`` installs the package only, ``make test`` more.

``make -n -B`` prints every command a target would run from scratch without running any.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TEST_TOOLS = ("[test]", "pytest", "ruff", "mypy", "hadolint", "playwright", "stubs")


def dry_run(target: str) -> list[str]:
    # Under `make test` the outer make's flags and level are inherited: without them (and with
    # --no-print-directory) the output is the same as from a shell.
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    result = subprocess.run(
        ["make", "--no-print-directory", "-n", "-B", target],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
        env=env,
    )
    return result.stdout.splitlines()


def installs(commands: list[str]) -> list[str]:
    return [line for line in commands if " install " in line]


def test_make_serve_installs_the_package_without_the_test_tools() -> None:
    commands = dry_run("serve")
    assert installs(commands), commands  # a fresh checkout gets the package
    for line in installs(commands):
        assert not any(tool in line for tool in TEST_TOOLS), line
    assert commands[-1] == ".venv/bin/sigmaq serve"


@pytest.mark.parametrize("target", ["lint", "typecheck", "unit", "docker-test"])
def test_every_check_target_installs_the_test_extra(target: str) -> None:
    assert any("-e '.[test]'" in line for line in installs(dry_run(target))), target
