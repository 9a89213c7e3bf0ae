"""How long ``sigmaq solve`` takes on the boiler example, as a user runs it from the shell.

Each configuration runs as its own ``sigmaq solve examples/boiler.csv`` process (start-up,
reading, fitting, solving, the report), and the script prints its wall seconds and the CPU
seconds the process used (user + system). The baseline is the same command on a missing log:
the start-up alone (the interpreter and the imports). The figures back the README's sentence
on the boiler's solve times (README.md, "The specification file").

    .venv/bin/python bench/boiler_cli.py [--only NAME ...]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench._common import print_environment  # noqa: E402

SIGMAQ = Path(sys.executable).with_name("sigmaq")
CONFIGS: dict[str, tuple[dict[str, object], list[str]]] = {
    "start-up only (missing log)": ({}, []),
    "default (improvement, ξ = 1)": ({}, []),
    "certain-optimal full stochastic, ξ = 1": (
        {"objective": "certain-optimal", "method": "full", "policy": "stochastic"},
        [],
    ),
    "certain-optimal full stochastic, --xi 0": (
        {"objective": "certain-optimal", "method": "full", "policy": "stochastic"},
        ["--xi", "0"],
    ),
    "certain-optimal diagonal stochastic, ξ = 1": (
        {"objective": "certain-optimal", "method": "diagonal", "policy": "stochastic"},
        [],
    ),
    "certain-optimal full stochastic, --xi 0 1 2 3": (
        {"objective": "certain-optimal", "method": "full", "policy": "stochastic"},
        ["--xi", "0", "1", "2", "3"],
    ),
}


def run_one(
    name: str, solve: dict[str, object], flags: list[str], tmp: Path
) -> tuple[float, float]:
    """Wall and CPU seconds of one ``sigmaq solve`` process."""
    spec = json.loads((ROOT / "examples" / "boiler.json").read_text())
    spec["solve"].update(solve)
    spec_path = tmp / "spec.json"
    spec_path.write_text(json.dumps(spec))
    log = tmp / "missing.csv" if name.startswith("start-up") else ROOT / "examples" / "boiler.csv"
    command = [str(SIGMAQ), "solve", str(log), "--spec", str(spec_path), "--quiet", *flags]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", help="run only the configurations named so")
    args = parser.parse_args()
    print_environment("sigmaq solve examples/boiler.csv: wall and CPU seconds per process")
    print("| configuration | wall s | CPU s | load (1 min) |")
    print("|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name, (solve, flags) in CONFIGS.items():
            if args.only and name not in args.only:
                continue
            wall, cpu = run_one(name, solve, flags, Path(tmp))
            print(f"| {name} | {wall:.1f} | {cpu:.1f} | {os.getloadavg()[0]:.1f} |", flush=True)


if __name__ == "__main__":
    main()
