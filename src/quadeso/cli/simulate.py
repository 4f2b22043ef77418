"""``quadeso simulate``: one run of the paper's experiments with any controller and option."""

from __future__ import annotations

import argparse
from pathlib import Path

from quadeso.blocks.control import CONTROLLERS
from quadeso.cli.common import (
    add_json,
    add_out,
    finish_run,
    number,
    prepare_out,
    require_figures,
    run_one,
)
from quadeso.cli.options import add_scenario_options, scenario_of
from quadeso.disturbances import DISTURBANCE_PRESETS
from quadeso.errors import ConfigError
from quadeso.experiments import Experiment
from quadeso.simulate import DEFAULT_MEMORY_BUDGET

HELP = "one simulation run"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    p.add_argument("--experiment", choices=[e.value for e in Experiment], default="hover",
                   help="the paper's set point (33) or circle (34) (default: %(default)s)")
    p.add_argument("--controller", choices=list(CONTROLLERS), default="sf-eso",
                   help="; ".join(f"{c.name}: {c.description}" for c in CONTROLLERS.values())
                   + " (default: %(default)s)")
    p.add_argument("--disturbance", choices=list(DISTURBANCE_PRESETS), default=None,
                   help="eq. (31) or none (default: paper; none under --conditions "
                        "realistic, whose wind is the disturbance)")
    add_scenario_options(p)
    add_out(p, "folder for the time-series CSV and figures (default: write none)")
    add_json(p)
    p.add_argument("--record-every", type=int, default=None, metavar="K",
                   help="store every k-th RK4 grid point of the time series (default 1)")
    p.add_argument("--metrics-only", action="store_true",
                   help="record no time series: metrics in constant memory, for long runs")
    add_memory_budget(p)
    p.add_argument("--controller-code", type=Path, default=None, metavar="DIR",
                   help="run the scenario a 'quadeso export' folder was made of with its C "
                        "code (built with the system compiler) as controller and estimator, "
                        "and compare with the compiled loop; of the other options only "
                        "--duration, --seed and --json apply")


def add_memory_budget(p: argparse.ArgumentParser) -> None:
    """The ``--memory-budget GIB`` option of a single run."""
    p.add_argument("--memory-budget", type=number("positive"), metavar="GIB",
                   default=DEFAULT_MEMORY_BUDGET / 2**30,
                   help="refuse a run whose recorded series need more [GiB] "
                        "(default: %(default)g)")


def run_code(args: argparse.Namespace) -> int:
    """``--controller-code DIR``: the exported scenario with the folder's C step."""
    from quadeso.cli.common import compute, print_metrics
    from quadeso.embedded.sil import load_export, simulate_with_code, state_difference
    from quadeso.simulate import simulate

    defaults = build_defaults()
    given = sorted(k for k, v in vars(args).items()
                   if k in defaults and k not in ("duration", "seed", "json", "controller_code")
                   and v != defaults[k])
    if given:
        raise ConfigError(f"--controller-code runs the scenario the export was made of; "
                          f"--{given[0].replace('_', '-')} would change it (only --duration "
                          f"and --seed apply)")
    scenario, controller = load_export(args.controller_code)
    changes = {k: getattr(args, k) for k in ("duration", "seed") if getattr(args, k) is not None}
    scenario = scenario.with_(**changes) if changes else scenario
    result, code, elapsed = compute(None, lambda: simulate_with_code(scenario, controller))
    print_metrics(result, f"{args.controller_code} / {result.label} / C step "
                          f"({controller.code.precision.value}): {result.message} "
                          f"({elapsed:.3f} s)")
    if not code:  # an interrupted run is not compared
        loop = simulate(scenario)
        print(f"against the compiled loop ({loop.message}): largest |state difference| "
              f"{state_difference(result, loop):.3g}")
    return finish_run("simulate", result, code, elapsed, args.json)


def build_defaults() -> dict:
    """The default value of every option of this command."""
    p = argparse.ArgumentParser(add_help=False)
    add(p)
    return vars(p.parse_args([]))


def run(args: argparse.Namespace) -> int:
    """Run the scenario the options describe, print its metrics, write its series."""
    from quadeso.simulate import check_run

    if args.controller_code is not None:
        return run_code(args)
    extra: dict = {}
    if args.disturbance is not None:
        extra["disturbance"] = DISTURBANCE_PRESETS[args.disturbance]()
    if args.record_every is not None:
        extra["record_every"] = args.record_every
    if args.metrics_only:
        extra["record"] = False
    scenario = scenario_of(args, args.experiment, args.controller, extra)
    if args.metrics_only and args.out is not None:
        raise ConfigError("--out writes time series and figures, and --metrics-only records "
                          "none; drop one of them")
    budget = args.memory_budget * 2**30
    check_run(scenario, args.engine, budget)
    stem = f"{args.experiment}_{args.controller}"
    if args.out is not None:
        require_figures("--out (it writes figures with the time series)")
    out = prepare_out(args.out, [f"{stem}.csv", f"{stem}_time.png", f"{stem}_eso.png",
                                 f"{stem}_conditions.png"])
    result, code, elapsed = run_one(scenario, args.engine, budget, out, args.experiment)
    if out is not None:
        from quadeso.export import write_timeseries_csv
        from quadeso.plots import single_run_figures

        paths = [write_timeseries_csv(result, out / f"{stem}.csv")]
        paths += single_run_figures(result, out, stem)
        print(f"wrote {', '.join(p.name for p in paths)} to {args.out}/")
    return finish_run("simulate", result, code, elapsed, args.json)
