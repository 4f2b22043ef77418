"""``quadeso bench``: time quadeso against solve_ivp and python-control."""

from __future__ import annotations

import argparse

from quadeso.cli.common import add_json, number
from quadeso.scenario import DEFAULT_DT

HELP = "time quadeso against solve_ivp and python-control"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    p.add_argument("--quick", action="store_true", help="fewer repeats and batch sizes")
    p.add_argument("--dt", type=number("positive"), default=DEFAULT_DT, metavar="S",
                   help="RK4 step [s] of the timed runs (default: %(default)g)")
    add_json(p, "the results")


def run(args: argparse.Namespace) -> int:
    """Run the benchmarks and print their table."""
    from quadeso.bench import main_bench

    return main_bench(args.quick, args.dt, args.json)
