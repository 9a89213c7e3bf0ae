"""What importing the server costs above the stack it is built on (the start of ``sigmaq serve``).

Two commands run alternately in fresh interpreters: the *baseline* imports the required stack
alone (numpy, scipy.sparse and its solvers, pandas, FastAPI, pydantic, uvicorn), the other
imports ``service.main``, which ``sigmaq serve`` loads before it listens. The script prints
the median CPU seconds (user + system) of each and the third-party packages the server
pulls in beyond the baseline, the avoidable part (``python -X importtime``, cumulative
import time of one run).

    .venv/bin/python bench/startup.py [--runs 7] [--root DIR]

``--root`` measures another checkout (e.g. a ``git worktree`` of an older commit) with this
virtual environment, for a before/after on the same machine.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench._common import print_environment  # noqa: E402

BASELINE = "import numpy, scipy.sparse, scipy.sparse.linalg, pandas, fastapi, pydantic, uvicorn"
SERVER = "import service.main"
OWN = {"service", "core"}


def cpu_seconds(code: str, root: Path) -> float:
    """User + system CPU seconds of one fresh interpreter running ``code`` in ``root``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-c", code], cwd=root, check=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def cumulative_imports(code: str, root: Path) -> dict[str, int]:
    """Module → cumulative import microseconds, from one ``-X importtime`` run."""
    run = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", code],
        cwd=root,
        check=True,
        capture_output=True,
        text=True,
    )
    out: dict[str, int] = {}
    for line in run.stderr.splitlines():
        if not line.startswith("import time:") or "cumulative" in line:
            continue
        _, cumulative, name = (part.strip() for part in line[len("import time:") :].split("|"))
        out[name] = int(cumulative)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7, help="runs of each command")
    parser.add_argument("--root", type=Path, default=ROOT, help="checkout to import from")
    parser.add_argument("--top", type=int, default=8, help="modules to list")
    args = parser.parse_args()
    print_environment("Start-up: importing the server above the stack's own imports")
    root = args.root.resolve()
    print(f"# checkout {root}, {args.runs} alternating runs each, pid {os.getpid()}\n")
    base, server = [], []
    for _ in range(args.runs):
        base.append(cpu_seconds(BASELINE, root))
        server.append(cpu_seconds(SERVER, root))
    b, s = statistics.median(base), statistics.median(server)
    print("| command | median CPU s | min | max |")
    print("|---|---|---|---|")
    print(f"| baseline (`{BASELINE}`) | {b:.2f} | {min(base):.2f} | {max(base):.2f} |")
    print(f"| `{SERVER}` | {s:.2f} | {min(server):.2f} | {max(server):.2f} |")
    print(f"\nabove the baseline: {s - b:.2f} CPU s (median)\n")
    floor = cumulative_imports(BASELINE, root)
    top_level = {
        name: us
        for name, us in cumulative_imports(SERVER, root).items()
        if name not in floor and name.count(".") == 0 and name not in OWN
    }
    print("| third-party module not in the baseline | cumulative import ms (one run) |")
    print("|---|---|")
    for name, us in sorted(top_level.items(), key=lambda kv: -kv[1])[: args.top]:
        print(f"| `{name}` | {us / 1000:.0f} |")


if __name__ == "__main__":
    main()
