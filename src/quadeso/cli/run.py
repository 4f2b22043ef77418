"""``quadeso run``: one scenario file, or the scenario embedded in a result file (and a flight)."""

from __future__ import annotations

import argparse
from pathlib import Path

from quadeso.cli.common import (
    add_json,
    add_out,
    compute,
    finish_run,
    number,
    optional_figures,
    prepare_out,
    read_flight,
    run_one,
)
from quadeso.cli.simulate import add_memory_budget
from quadeso.errors import ConfigError
from quadeso.simulate import Engine

HELP = "run one scenario file"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    p.add_argument("file", type=Path, metavar="FILE",
                   help="scenario file (TOML), or a CSV or JSON result of quadeso, whose "
                        "embedded scenario is run again")
    add_out(p, "folder for STEM.json (metrics, status, the scenario and the quadeso version) "
               "and, when the scenario records time series, STEM.csv (STEM: the file's name "
               "without suffix; default: write none)")
    p.add_argument("--engine", choices=[e.value for e in Engine], default=Engine.COMPILED.value,
                   help="integrator (default: %(default)s)")
    add_json(p)
    add_memory_budget(p)
    p.add_argument("--flight", type=Path, default=None, metavar="LOG",
                   help="compare the run with this flight (PX4 .ulg or a saved .npz): print "
                        "quadeso's metrics of both against the reference and their "
                        "deviation; with --out also write STEM_flight.json and "
                        "STEM_flight.png (the trajectories overlaid)")
    p.add_argument("--flight-origin", type=number("any"), default=None, metavar="S",
                   help="log time [s] at t = 0 of the run (default: the origin of a table "
                        "reference, as 'quadeso identify' writes it, else the log's start)")
    p.add_argument("--flight-rate", type=number("positive"), default=None, metavar="HZ",
                   help="for a .ulg: the rate of the grid it is resampled to")


def run(args: argparse.Namespace) -> int:
    """Run the file's scenario, print its metrics, write its result."""
    from quadeso.export import result_json, write_json, write_timeseries_csv
    from quadeso.scenario_file import embedded_scenario
    from quadeso.simulate import check_run

    scenario = embedded_scenario(args.file)
    budget = args.memory_budget * 2**30
    check_run(scenario, args.engine, budget)
    if args.flight is None and (args.flight_origin is not None or args.flight_rate is not None):
        raise ConfigError("--flight-origin and --flight-rate are for a comparison with "
                          "--flight LOG")
    if args.flight is not None and not scenario.record:
        raise ConfigError("--flight compares time series, and the scenario records none "
                          "(record = false)")
    log = read_flight("run", args.flight, args.flight_rate) if args.flight else None
    stem = args.file.stem
    figures = optional_figures("run", log is not None and args.out is not None,
                               "the overlay figure needs")
    names = [f"{stem}.json"] + ([f"{stem}.csv"] if scenario.record else [])
    if log is not None:
        names += [f"{stem}_flight.json"] + ([f"{stem}_flight.png"] if figures else [])
    out = prepare_out(args.out, names)
    result, code, elapsed = run_one(scenario, args.engine, budget, out, args.file.name)
    comparison = None
    if log is not None and not code:
        from quadeso.logs.against import compare_flight

        comparison, _, _ = compute(out, lambda: compare_flight(result, log, args.flight_origin),
                                   keep_partial=False)
        print(comparison.format())
    if out is not None:
        paths = [write_json(result_json(result, elapsed), out / f"{stem}.json")]
        if scenario.record:
            paths.append(write_timeseries_csv(result, out / f"{stem}.csv"))
        if comparison is not None:
            from quadeso.logs.against import overlay_figure

            paths.append(write_json({**comparison.to_dict(), "log": str(args.flight),
                                     "scenario": args.file.name},
                                    out / f"{stem}_flight.json"))
            if figures:
                paths.append(overlay_figure(comparison, out / f"{stem}_flight.png",
                                            f"{args.file.name} against {args.flight.name}"))
        print(f"wrote {', '.join(p.name for p in paths)} to {args.out}/")
    return finish_run("run", result, code, elapsed, args.json)
