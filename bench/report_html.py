"""Time and size of the HTML review page (service.report_html.render_report).

Renders the page of Table 1's report (ξ sweep -3, -1, 0, 1, 2) and of the boiler's
(DUIPI, ξ = 1, 40 % of the runs held out so that the model check runs and is drawn), several
times each, and prints wall and CPU seconds per page and the page's size, beside the JSON
serialisation of the same report (what GET /v1/policies/{id} answers) as the baseline.

    .venv/bin/python bench/report_html.py [--repeats N]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench._common import print_environment  # noqa: E402
from core.pipeline import run  # noqa: E402
from core.spec import load_spec, parse_spec  # noqa: E402
from service.report_html import render_report  # noqa: E402


def _spec(name: str, **solve: object) -> object:
    data = load_spec(ROOT / "examples" / f"{name}.json").model_dump(mode="json")
    data["solve"].update(solve)
    return parse_spec(data, source=name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print_environment("HTML review page: render time and size")
    reports = {
        "table1 (5 ξ)": run(ROOT / "examples/table1.csv", _spec("table1", xi=[-3, -1, 0, 1, 2])),
        "boiler (DUIPI, ξ = 1)": run(
            ROOT / "examples/boiler.csv", _spec("boiler", method="diagonal"), holdout=0.4
        ),
    }
    render_report(reports["table1 (5 ξ)"])  # warm-up: imports, font cache
    print("report | html wall s | html CPU s | html KB | json wall s | json KB")
    for name, report in reports.items():
        walls, cpus = [], []
        for _ in range(args.repeats):
            w0, c0 = time.perf_counter(), time.process_time()
            html = render_report(report)
            walls.append(time.perf_counter() - w0)
            cpus.append(time.process_time() - c0)
        w0 = time.perf_counter()
        text = report.model_dump_json()
        json_wall = time.perf_counter() - w0
        print(
            f"{name} | {min(walls):.2f} | {min(cpus):.2f} | {len(html.encode()) / 1024:.0f} | "
            f"{json_wall:.3f} | {len(text.encode()) / 1024:.0f}"
        )


if __name__ == "__main__":
    main()
