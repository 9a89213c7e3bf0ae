"""Write docs/warnings.md from the warning registry (core/warning_codes.py).

Usage: ``python docs/make_warnings.py`` writes the file; ``--check`` only compares and exits 1
when the file is out of date (what tests/core/test_warning_codes.py runs).
"""

from __future__ import annotations

import sys
from pathlib import Path

from core.warning_codes import warnings_markdown

TARGET = Path(__file__).resolve().parent / "warnings.md"


def main(argv: list[str]) -> int:
    """Write (or with ``--check`` compare) docs/warnings.md; return the exit code."""
    text = warnings_markdown()
    if "--check" in argv:
        current = TARGET.read_text(encoding="utf-8") if TARGET.exists() else ""
        if current != text:
            sys.stderr.write(f"{TARGET} is out of date: run python docs/make_warnings.py\n")
            return 1
        return 0
    TARGET.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
