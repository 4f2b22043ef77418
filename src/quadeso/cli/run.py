"""``quadeso run``: one scenario file, or the scenario embedded in a result file."""

from __future__ import annotations

import argparse
from pathlib import Path

from quadeso.cli.common import (
    add_json,
    add_out,
    finish_run,
    prepare_out,
    run_one,
)
from quadeso.cli.simulate import add_memory_budget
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


def run(args: argparse.Namespace) -> int:
    """Run the file's scenario, print its metrics, write its result."""
    from quadeso.export import result_json, write_json, write_timeseries_csv
    from quadeso.scenario_file import embedded_scenario
    from quadeso.simulate import check_run

    scenario = embedded_scenario(args.file)
    budget = args.memory_budget * 2**30
    check_run(scenario, args.engine, budget)
    stem = args.file.stem
    out = prepare_out(args.out, [f"{stem}.json"] + ([f"{stem}.csv"] if scenario.record else []))
    result, code, elapsed = run_one(scenario, args.engine, budget, out, args.file.name)
    if out is not None:
        paths = [write_json(result_json(result, elapsed), out / f"{stem}.json")]
        if scenario.record:
            paths.append(write_timeseries_csv(result, out / f"{stem}.csv"))
        print(f"wrote {', '.join(p.name for p in paths)} to {args.out}/")
    return finish_run("run", result, code, elapsed, args.json)
