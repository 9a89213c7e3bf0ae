"""The ``sigmaq`` command line: ``solve``, ``calibrate``, ``report`` (HTML), ``serve``, ``openapi``.

Exit codes: 0 success; 2 bad input (any :class:`~core.errors.CoreError`, an invalid
configuration, bad arguments) with a one-line message on stderr and no traceback; 1 an
internal failure (a bug: the one-line message says so; ``sigmaq --traceback ...`` shows the
traceback); 3 ``serve`` could not start: the port is in use (a one-line message that says how
to pick another), or uvicorn failed to start (its own code); 4 ``serve`` found its data
directory in use by another server (it changed nothing); 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import pydantic

from core.errors import CoreError
from service.cli_calibrate import add_parser as add_calibrate_parser
from service.cli_calibrate import calibrate
from service.pydantic_text import error_message

if TYPE_CHECKING:
    from core.sweep import SweepMap

__all__ = ["main"]

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_CANNOT_START = 3
EXIT_DATA_DIR_IN_USE = 4

_CONNECT_SECONDS = 10
"""How long ``solve --scheduler`` tries to reach the scheduler."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sigmaq",
        description="Certain-optimal policies with guaranteed performance from plant logs.",
    )
    parser.add_argument(
        "--traceback", action="store_true", help="show the traceback of an internal failure"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    solve = sub.add_parser("solve", help="fit a log and solve it; write the report")
    solve.add_argument("log", type=Path, metavar="LOG", help="the log file (CSV or MCAP)")
    solve.add_argument(
        "--spec", type=Path, required=True, help="pipeline spec (JSON, or YAML for other names)"
    )
    solve.add_argument(
        "--xi", type=float, nargs="+", help="ξ value(s) overriding solve.xi (several: a sweep)"
    )
    solve.add_argument("--out", type=Path, help="write the report JSON here (default stdout)")
    solve.add_argument("--table", type=Path, help="also write the policy table as CSV here")
    solve.add_argument("--html", type=Path, help="also write the HTML review page here")
    solve.add_argument(
        "--holdout",
        type=float,
        default=0.0,
        help="fraction of episodes left out of the fit for the model check (default 0)",
    )
    solve.add_argument("--seed", type=int, default=0, help="seed of the hold-out (default 0)")
    solve.add_argument("--max-cells", type=int, help="cap on the number of grid cells")
    solve.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar or summary on stderr (the bar shows only on a terminal)",
    )
    solve.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="solve the ξ values on the Dask cluster of this scheduler (needs the dask extra)",
    )

    add_calibrate_parser(sub)

    report = sub.add_parser("report", help="render a report JSON as the HTML review page")
    report.add_argument("report", type=Path, metavar="REPORT", help="a report JSON file")
    report.add_argument("--html", type=Path, required=True, help="write the page here")

    serve = sub.add_parser("serve", help="run the HTTP API")
    serve.add_argument("--host", help="address to bind (default from SIGMAQ_HOST, 127.0.0.1)")
    serve.add_argument("--port", type=int, help="port (default from SIGMAQ_PORT, 8000)")
    serve.add_argument("--data-dir", type=Path, help="data directory (default ./data)")

    openapi = sub.add_parser("openapi", help="print or write the OpenAPI document")
    openapi.add_argument("--out", type=Path, help="write it here (default stdout)")
    return parser


def _solve(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from core.pipeline import run
    from core.report import policy_table
    from core.spec import load_spec, parse_spec
    from service.cli_progress import RunProgress

    spec = load_spec(args.spec)
    if args.xi is not None:
        # Re-validate the whole spec so an override is checked exactly like the file.
        data = spec.model_dump(mode="json")
        data["solve"]["xi"] = args.xi[0] if len(args.xi) == 1 else list(args.xi)
        spec = parse_spec(data, source=f"{args.spec} with --xi {args.xi!r}")
    kwargs: dict[str, Any] = {"holdout": args.holdout, "seed": args.seed}
    if args.max_cells is not None:
        kwargs["max_cells"] = args.max_cells
    with RunProgress.for_stream(err, quiet=args.quiet) as bar, _sweep(args.scheduler) as sweep:
        report = run(
            args.log,
            spec,
            fit_progress=bar.fit,
            solve_progress=bar.solve,
            stage=bar.stage,
            sweep=sweep,
            **kwargs,
        )
    text = report.model_dump_json(indent=2) + "\n"
    if args.out is None:
        out.write(text)
    else:
        _write(args.out, text)
    if args.table is not None:
        _write(args.table, policy_table(report))
    if args.html is not None:
        from service.report_html import render_report

        _write(args.html, render_report(report, source=args.log.name))
    if not args.quiet:
        for sol in report.solutions:
            imp = sol.improvement
            print(
                f"sigmaq: ξ = {sol.xi:g}: {imp.verdict} ({imp.method}): E[ΔV] "
                f"{imp.expected:+.6g} ± {imp.sigma:.3g}, P(ΔV > 0) = {imp.probability:.3f}, "
                f"guaranteed {imp.guaranteed:+.6g}; held-out check: {imp.validated}",
                file=err,
            )
        check = report.model_check
        verdict = "n/a" if check.passed is None else ("passed" if check.passed else "FAILED")
        n_warn = len(report.warnings) + sum(len(s.warnings) for s in report.solutions)
        print(f"sigmaq: model check {verdict}; {n_warn} warning(s) in the report", file=err)
    return EXIT_OK


@contextmanager
def _sweep(address: str | None) -> Iterator[SweepMap | None]:
    """The Dask sweep of the scheduler at ``address`` while the block runs (None: local)."""
    if address is None:
        yield None
        return
    try:
        from distributed import Client
    except ImportError:
        msg = "--scheduler needs Dask: pip install 'sigmaq[dask]'"
        raise CoreError(msg) from None
    from service.dask_sweep import DaskSweep

    try:
        client = Client(address, timeout=_CONNECT_SECONDS)
    except (OSError, TimeoutError) as error:
        msg = f"cannot reach the Dask scheduler {address!r}: {error}"
        raise CoreError(msg) from None
    try:
        yield DaskSweep(client)
    finally:
        client.close()


def _write(path: Path, text: str) -> None:
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as error:
        msg = f"cannot write {str(path)!r}: {error.strerror or error}"
        raise CoreError(msg, file=str(path)) from None


def _report(args: argparse.Namespace) -> int:
    from core.report import Report
    from service.report_html import render_report

    try:
        report = Report.model_validate_json(args.report.read_bytes())
    except OSError as error:
        msg = f"cannot read {str(args.report)!r}: {error.strerror or error}"
        raise CoreError(msg, file=str(args.report)) from None
    except pydantic.ValidationError as error:
        first = error.errors()[0]
        where = ".".join(map(str, first["loc"])) or "the document"
        msg = (
            f"{str(args.report)!r} is not a SigmaQ report ({error.error_count()} problem(s); "
            f"{where}: {error_message(first)})"
        )
        raise CoreError(msg, file=str(args.report)) from None
    _write(args.html, render_report(report, source=args.report.name))
    return EXIT_OK


def _serve(args: argparse.Namespace, err: TextIO) -> int:
    from service.dirlock import DataDirInUse
    from service.ports import PortInUse
    from service.server import serve

    try:
        serve(host=args.host, port=args.port, data_dir=args.data_dir)
    except PortInUse as error:
        print(f"sigmaq: error: {error}", file=err)
        return EXIT_CANNOT_START
    except DataDirInUse as error:
        print(f"sigmaq: error: {error}", file=err)
        return EXIT_DATA_DIR_IN_USE
    return EXIT_OK


def _openapi(args: argparse.Namespace, out: TextIO) -> int:
    from service.openapi import generate

    text = generate()
    if args.out is None:
        out.write(text)
    else:
        _write(args.out, text)
    return EXIT_OK


def _one_line(text: str) -> str:
    """A multi-line message (a heading, then one problem per line) as one line."""
    parts = [part.strip() for part in text.splitlines() if part.strip()]
    if len(parts) < 2:
        return "".join(parts)
    return f"{parts[0]} {'; '.join(parts[1:])}"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``sigmaq`` command line.

    Args:
        argv: Arguments without the program name (default ``sys.argv[1:]``).

    Returns:
        The exit code (0 ok, 1 internal failure, 2 bad input, 3 port in use, 4 data directory in
        use, 130 interrupted).
    """
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # argparse reports bad arguments itself, with exit code 2
        return int(stop.code or 0)
    out, err = sys.stdout, sys.stderr
    try:
        if args.command == "solve":
            return _solve(args, out, err)
        if args.command == "calibrate":
            with _sweep(args.scheduler) as sweep:
                calibrate(args, out, err, sweep)
            return EXIT_OK
        if args.command == "report":
            return _report(args)
        if args.command == "serve":
            return _serve(args, err)
        return _openapi(args, out)
    except CoreError as error:
        print(f"sigmaq: error: {_one_line(error.message)}", file=err)
        return EXIT_BAD_INPUT
    except pydantic.ValidationError as error:
        # A model-level check (the bind refusal) has an empty location: print the message only.
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc']))}: {error_message(e)}" if e["loc"] else error_message(e)
            for e in error.errors()
        )
        print(f"sigmaq: error: invalid configuration: {problems}", file=err)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("sigmaq: interrupted", file=err)
        return 130
    except Exception as error:
        if args.traceback:
            raise
        print(
            f"sigmaq: internal error ({type(error).__name__}: {_one_line(str(error))}); "
            "this is a bug, rerun with --traceback and report it",
            file=err,
        )
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
