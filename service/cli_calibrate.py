"""``sigmaq calibrate``: how often MDPs drawn from the posterior lie above ``Q − ξσQ``.

Fits the log as ``sigmaq solve`` does, solves the certain-optimal policy at each ξ of the spec
(the paper's guarantee, whatever ``solve.objective`` says), and checks each solve's bound
against posterior draws (:func:`core.calibration.posterior_coverage`). With ``--scheduler``
the solves and the chunks of draws run on the Dask cluster, with the figures of a local run.
JSON on stdout, one line per ξ on stderr.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

if TYPE_CHECKING:
    from core.sweep import SweepMap

__all__ = ["add_parser", "calibrate"]


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The ``calibrate`` subcommand's arguments."""
    cmd = sub.add_parser(
        "calibrate", help="check Q − ξσQ against MDPs drawn from the posterior (small grids)"
    )
    cmd.add_argument("log", type=Path, metavar="LOG", help="the log file (CSV or MCAP)")
    cmd.add_argument(
        "--spec", type=Path, required=True, help="pipeline spec (JSON, or YAML for other names)"
    )
    cmd.add_argument("--xi", type=float, nargs="+", help="ξ value(s) overriding solve.xi")
    cmd.add_argument("--samples", type=int, default=1000, help="posterior draws (default 1000)")
    cmd.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    cmd.add_argument("--max-cells", type=int, help="cap on the number of grid cells")
    cmd.add_argument("--quiet", action="store_true", help="no summary on stderr")
    cmd.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the solves and the draws on the Dask cluster of this scheduler",
    )


def calibrate(args: argparse.Namespace, out: TextIO, err: TextIO, sweep: SweepMap | None) -> None:
    """Run the command; ``sweep`` is the Dask sweep map, or None to run here."""
    # Imported here: the command line's other commands should not pay for numpy and core.
    import numpy as np

    from core.calibration import posterior_coverage
    from core.pipeline import fit_log
    from core.spec import load_spec
    from core.sweep import run_here, solve_xi

    spec = load_spec(args.spec)
    kwargs = {} if args.max_cells is None else {"max_cells": args.max_cells}
    model = fit_log(args.log, spec, **kwargs)
    xis = args.xi if args.xi is not None else spec.solve.xis
    estimate = model.estimate()
    shared: dict[str, Any] = {
        "estimate": estimate,
        "solve": spec.solve,
        "start": np.full(estimate.n_states, 1.0 / estimate.n_states),
    }
    run = run_here if sweep is None else sweep
    solves = run(solve_xi, xis, shared, lambda i, r: None, lambda: None)
    transitions, rewards = spec.estimator.to_core()
    coverage = posterior_coverage(
        model.counts,
        transitions,
        rewards,
        solves,
        samples=args.samples,
        seed=args.seed,
        sweep=run,
    )
    out.write(
        json.dumps(
            {
                "cells": estimate.n_states,
                "actions": estimate.n_actions,
                "samples": args.samples,
                "seed": args.seed,
                "coverage": [
                    {
                        "xi": c.xi,
                        "method": c.method,
                        "nominal": c.nominal,
                        "rate": c.rate,
                        "covered": c.covered,
                        "checks": c.checks,
                    }
                    for c in coverage
                ],
            },
            indent=2,
        )
        + "\n"
    )
    if not args.quiet:
        for c in coverage:
            print(
                f"sigmaq: ξ = {c.xi:g} ({c.method}): Q − ξσQ held in {c.rate:.3f} of "
                f"{c.checks} posterior checks (nominal Φ(ξ) = {c.nominal:.3f})",
                file=err,
            )
