"""``quadeso identify``: the vehicle's thrust scale, motor lag and drag from a flight log."""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path

from quadeso.cli.common import (
    add_out,
    compute,
    number,
    optional_figures,
    prepare_out,
    read_flight,
)

HELP = ("identify the vehicle from a flight log: thrust per unit mass (or mass), motor lag and "
        "linear drag, with standard errors and a validation; write a scenario of it")

SCENARIO = "identified.toml"
DATA = "identification.json"
FIGURE = "identification.png"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    from quadeso.logs.identify import DERIVATIVE_WINDOW, GRAVITY, MAX_RELATIVE_ERROR

    p.add_argument("log", type=Path, metavar="LOG",
                   help="flight log: PX4 ULog (.ulg) or a flight saved by quadeso "
                        "(quadeso.logs.store.save_flight, .npz)")
    p.add_argument("--mass", type=number("positive"), default=None, metavar="KG",
                   help="vehicle mass, for a normalized thrust command (as PX4 logs it): "
                        "then the thrust at full command c [N] and the drag D [N s/m] are "
                        "reported too; without it only c/m and D/m are (default: none)")
    p.add_argument("--fit", type=number("any"), nargs=2, default=None, metavar=("T0", "T1"),
                   help="fit segment T0 <= t < T1 [s] (default: the first 60 %% of the valid "
                        "flight, or the longer part outside --validate)")
    p.add_argument("--validate", type=number("any"), nargs=2, default=None,
                   metavar=("T0", "T1"),
                   help="validation segment [s] (default: the rest of the valid flight)")
    p.add_argument("--wind", action="store_true",
                   help="also fit a steady horizontal wind, on whose air the drag acts "
                        "(a flight outdoors)")
    p.add_argument("--window", type=number("positive"), default=DERIVATIVE_WINDOW,
                   metavar="S", help="window of the Savitzky-Golay derivative of the logged "
                                     "velocity [s] (default: %(default)s)")
    p.add_argument("--max-relative-error", type=number("positive"),
                   default=MAX_RELATIVE_ERROR, metavar="R",
                   help="largest relative standard error of an identified parameter "
                        "(default: %(default)s)")
    p.add_argument("--gravity", type=number("positive"), default=GRAVITY, metavar="G",
                   help="gravity [m/s^2] (default: %(default)s)")
    p.add_argument("--rate", type=number("positive"), default=None, metavar="HZ",
                   help="for a .ulg: the rate of the grid it is resampled to (default: the "
                        "reader's)")
    p.add_argument("--base", type=Path, default=None, metavar="FILE",
                   help="scenario file the identified vehicle flies in identified.toml "
                        "(default: the realistic PID hover, scenarios/hover_pid_realistic.toml)")
    p.add_argument("--reference", choices=("log", "base"), default="log",
                   help=f"what the vehicle of {SCENARIO} flies: 'log', the logged set point "
                        f"over the validation segment, from the logged position there "
                        f"(compare them with 'quadeso run {SCENARIO} --flight LOG'); 'base', "
                        f"the base scenario's reference (default: %(default)s)")
    add_out(p, f"write {SCENARIO}, {DATA} and {FIGURE} here (default: print only)")
    p.add_argument("--no-figures", action="store_true", help=f"with --out, skip {FIGURE}")


def run(args: argparse.Namespace) -> int:
    """Print the parameters and the validation table; write the scenario, data and figure."""
    from quadeso.export import write_json
    from quadeso.logs.identify import identification_figure, identify
    from quadeso.scenario_file import load_scenario, write_scenario

    base = load_scenario(args.base) if args.base is not None else None
    log = read_flight("identify", args.log, args.rate)
    figures = optional_figures("identify", args.out is not None and not args.no_figures,
                               f"{FIGURE} needs")
    out = prepare_out(args.out, [SCENARIO, DATA] + ([FIGURE] if figures else []))

    def work():
        return identify(log, fit=args.fit, validate=args.validate, mass=args.mass,
                        wind=args.wind, window=args.window, gravity=args.gravity,
                        max_relative_error=args.max_relative_error)

    ident, _, _ = compute(out, work, keep_partial=False)
    print(ident.format())

    def scenario_of():
        from dataclasses import replace

        from quadeso.logs.identify import default_base

        flown = default_base() if base is None else base
        changes, notes = ident.scenario_changes(flown)
        scenario = replace(flown, **changes)
        if args.reference == "log":
            from quadeso.logs.against import flight_scenario

            scenario, more = flight_scenario(scenario, log, ident.validate.start,
                                             min(ident.validate.stop, float(log.t[-1])))
            notes = [*notes, f"reference: the logged set point of the validation segment "
                             f"[{ident.validate.start:g}, {ident.validate.stop:g}) s, from "
                             f"the logged position there", *more]
        return scenario, notes

    (scenario, notes), _, _ = compute(out, scenario_of, keep_partial=False)
    print("\nscenario of the identified vehicle:\n" + "\n".join(f"  {n}" for n in notes))
    if out is not None:
        def write() -> list:
            from quadeso import __version__

            head = (f"{SCENARIO}: the vehicle identified by 'quadeso identify' from "
                    f"{ident.source or args.log} (quadeso {__version__}), flown in "
                    + (str(args.base) if args.base else "the realistic PID hover") + ".")
            comment = "\n".join(textwrap.fill(line, 94, subsequent_indent="  ") for line in
                                 [head, *notes, f"Run it with: quadeso run {SCENARIO}"
                                  + (f" --flight {args.log}" if args.reference == "log"
                                     else "")])
            paths = [write_scenario(scenario, out / SCENARIO, comment),
                     write_json({**ident.to_dict(), "log": str(args.log),
                                 "base": str(args.base) if args.base else
                                 "realistic PID hover (default)", "scenario_notes": notes},
                                out / DATA)]
            if figures:
                paths.append(identification_figure(ident, out / FIGURE))
            return paths

        paths, _, _ = compute(out, write, keep_partial=False)
        print(f"wrote {', '.join(p.name for p in paths)} to {args.out}/")
    return 0
