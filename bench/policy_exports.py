"""Size and time of the policy table's exports and of the filtered report.

Solves the boiler example (DUIPI, ξ = 1) and prints, for the whole table and for the
visited cells only, the JSON table, the CSV and the Parquet file (KB and wall milliseconds,
fastest of ``--repeats``), beside the whole report's JSON and the report cut to the visited
cells (what ``GET /v1/policies/{id}?visited=true`` answers).

    .venv/bin/python bench/policy_exports.py [--repeats N]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench._common import print_environment  # noqa: E402
from core.pipeline import run  # noqa: E402
from core.spec import load_spec, parse_spec  # noqa: E402
from service.filters import CellFilter  # noqa: E402
from service.policy_exports import select, table_csv, table_json, table_parquet  # noqa: E402


def _fastest(make: Callable[[], bytes], repeats: int) -> tuple[float, int]:
    walls, size = [], 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        size = len(make())
        walls.append(time.perf_counter() - t0)
    return 1000 * min(walls), size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print_environment("Policy table exports and the filtered report: size and time")
    data = load_spec(ROOT / "examples" / "boiler.json").model_dump(mode="json")
    data["solve"].update(method="diagonal")
    report = run(ROOT / "examples/boiler.csv", parse_spec(data, source="boiler"))
    cells = len(report.solutions[0].cells)
    print(f"boiler: {cells} cells, {report.coverage.visited_cells} visited")
    print("selection | form | rows | KB | wall ms")
    for label, chosen in (("all", CellFilter()), ("visited", CellFilter(visited=True))):
        rows = table_json(report, chosen).count
        forms: dict[str, Callable[[], bytes]] = {
            "table JSON": lambda c=chosen: table_json(report, c).model_dump_json().encode(),
            "table CSV": lambda c=chosen: table_csv(report, c).encode(),
            "table Parquet": lambda c=chosen: table_parquet(report, c),
            "report JSON": lambda c=chosen: select(report, c)[0].model_dump_json().encode(),
        }
        for form, make in forms.items():
            wall, size = _fastest(make, args.repeats)
            print(f"{label} | {form} | {rows} | {size / 1024:.0f} | {wall:.1f}")


if __name__ == "__main__":
    main()
