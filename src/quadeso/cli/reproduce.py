"""``quadeso reproduce``: Tables I and II and Figures 2 and 3 beside the paper's numbers."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from quadeso.cli.common import (
    EXIT_SIMULATION_FAILED,
    add_out,
    compute,
    prepare_out,
    require_figures,
    warm_core,
)
from quadeso.cli.options import add_scenario_options, scenario_of

HELP = "reproduce Tables I and II and Figures 2 and 3"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    add_scenario_options(p)
    add_out(p, "output folder for tables.json, CSV files and figures (default: %(default)s)",
            Path("results"))
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-csv", action="store_true", help="skip the time-series CSV files")


def run(args: argparse.Namespace) -> int:
    """Run both experiments with SF and SF-ESO and write the tables and figures."""
    from quadeso.experiments import PAPER_CONTROLLERS, Experiment
    from quadeso.reproduce import output_names, run_paper, write_outputs
    from quadeso.simulate import check_run

    scenarios = {(e, c): scenario_of(args, e, c, strict=False)
                 for e in Experiment for c in PAPER_CONTROLLERS}
    for sc in scenarios.values():
        check_run(sc, args.engine)
    if not args.no_figures:
        require_figures("drawing the figures (skip them with --no-figures)")
    out = prepare_out(args.out, output_names(figures=not args.no_figures, csv=not args.no_csv))
    compute(out, lambda: warm_core(list(scenarios.values())[:2]), keep_partial=False)
    rep, code, elapsed = compute(out, lambda: run_paper(args.engine, scenarios=scenarios))
    print(rep.format_tables())
    for e, c in rep.failed:
        print(f"quadeso reproduce: {e.value}/{c} failed: {rep.runs[e, c].message}",
              file=sys.stderr)
    paths = write_outputs(rep, out, figures=not args.no_figures, csv=not args.no_csv)
    done = sum(r.ok for r in rep.runs.values())
    print(f"{done} of {len(scenarios)} runs completed in {elapsed:.2f} s ({args.engine}); "
          f"wrote {len(paths)} file{'s' if len(paths) != 1 else ''} to {args.out}/")
    if code:
        print("quadeso reproduce: interrupted; the tables and files hold the runs that "
              "finished", file=sys.stderr)
        return code
    return EXIT_SIMULATION_FAILED if rep.failed else 0
