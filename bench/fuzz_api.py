"""Long schemathesis run against the app's own OpenAPI document, in-process.

The same phases and checks as tests/service/test_fuzz_api.py (no 5xx, documented status codes
and content types, response-schema conformance), with many more examples per operation, once
without API keys and once with. Prints the requests sent, by phase and by status, and every
failure.

    .venv/bin/python bench/fuzz_api.py --max-examples 200 [--keys with]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.service._fuzz import FuzzResult, fuzz_app


def main() -> int:
    """Run both configurations; exit 1 if anything failed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-examples", type=int, default=200, help="per operation and phase")
    parser.add_argument(
        "--keys", choices=("both", "without", "with"), default="both", help="which configurations"
    )
    args = parser.parse_args()
    failed = False
    configurations = {"without": ("without keys", ""), "with": ("with keys", "bench-key")}
    chosen = configurations.values() if args.keys == "both" else [configurations[args.keys]]
    for label, key in chosen:
        start = time.perf_counter()
        with tempfile.TemporaryDirectory() as data_dir:
            result: FuzzResult = fuzz_app(
                Path(data_dir), max_examples=args.max_examples, api_key=key
            )
        seconds = time.perf_counter() - start
        statuses = ", ".join(f"{code}: {n}" for code, n in sorted(result.statuses.items()))
        phases = ", ".join(f"{name}: {n}" for name, n in result.phases.items())
        print(f"{label}: {result.requests} requests in {seconds:.0f} s, "
              f"{len(result.failures)} failures, {len(result.errors)} engine errors")  # fmt: skip
        print(f"  by phase: {phases}")
        print(f"  by status: {statuses}")
        for line in [*result.failures, *result.errors]:
            print(f"  FAIL {line}")
        failed = failed or bool(result.failures or result.errors)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
