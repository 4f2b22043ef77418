"""Command-line interface: a thin layer over the Python API."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from quadeso.config import (
    DEFAULT_DT,
    Controller,
    DisturbanceEntry,
    EsoInit,
    EsoSettings,
    Feedback,
    InitialCondition,
)
from quadeso.disturbances import DISTURBANCE_PRESETS
from quadeso.errors import QuadesoError
from quadeso.experiments import DEFAULT_READING, READINGS, Experiment, experiment_config, reading
from quadeso.simulate import Engine

EXIT_USAGE = 2
EXIT_SIMULATION_FAILED = 3
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print a one-line error naming the argument and exit with code 2."""
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _number(kind: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        if kind == "positive" and value <= 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return value
    parse.__name__ = f"{kind} number"
    return parse


COMPILE_NOTICE_AFTER_S = 1.5


def _warm_core() -> None:
    """Load the compiled core, saying so on stderr if that takes long (a first, cold compile)."""
    import numpy as np

    from quadeso import closed_loop as cl
    from quadeso.experiments import experiment_config

    notice = threading.Timer(COMPILE_NOTICE_AFTER_S, lambda: print(
        "quadeso: compiling the numerical core (first use after installing; about 30 s, "
        "then cached)...", file=sys.stderr, flush=True))
    notice.start()
    try:
        sc = experiment_config("hover", "sf-eso", duration=0.01, dt=0.005).pack()
        cl.integrate(sc[()], 1, np.zeros((3, cl.N_Z)), np.zeros((3, cl.N_SIG)))
    finally:
        notice.cancel()


def _add_reading_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--reading", choices=list(READINGS), default=None,
                   help=f"preset of the paper's open choices (default: {DEFAULT_READING})")
    p.add_argument("--feedback", choices=[e.value for e in Feedback], default=None,
                   help="states the SF acts on (overrides the reading)")
    p.add_argument("--entry", choices=[e.value for e in DisturbanceEntry], default=None,
                   help="where the disturbance enters (overrides the reading)")
    p.add_argument("--eso-init", choices=[e.value for e in EsoInit], default=None,
                   help="initial ESO state (overrides the reading)")
    p.add_argument("--dt", type=_number("positive"), default=DEFAULT_DT,
                   help=f"RK4 step [s] (default {DEFAULT_DT})")
    p.add_argument("--duration", type=_number("positive"), default=None,
                   help="simulated time [s] (default 50)")
    p.add_argument("--omega-q", type=_number("positive"), default=None,
                   help="translational ESO bandwidth [rad/s] (default 70)")
    p.add_argument("--initial-thrust", type=_number("any"), default=None,
                   help="zeta(0) [N] (default m g; 0 is the paper's literal, singular value)")
    p.add_argument("--engine", choices=[e.value for e in Engine], default=Engine.COMPILED.value)


def _overrides(args: argparse.Namespace) -> dict:
    settings = reading(args.reading or DEFAULT_READING).settings()
    for key, enum in (("feedback", Feedback), ("entry", DisturbanceEntry),
                      ("eso_init", EsoInit)):
        value = getattr(args, key)
        if value is not None:
            settings[key] = enum(value)
    settings["dt"] = args.dt
    if args.duration is not None:
        settings["duration"] = args.duration
    if args.omega_q is not None:
        settings["eso"] = EsoSettings(omega_q=args.omega_q)
    if args.initial_thrust is not None:
        settings["initial"] = InitialCondition(thrust=args.initial_thrust)
    return settings


def build_parser() -> argparse.ArgumentParser:
    """The ``quadeso`` argument parser."""
    parser = _Parser(prog="quadeso", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("reproduce", help="reproduce Tables I and II and Figures 2 and 3")
    _add_reading_options(p)
    p.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-csv", action="store_true", help="skip the time-series CSV files")

    p = sub.add_parser("simulate", help="one simulation run")
    p.add_argument("--experiment", choices=[e.value for e in Experiment], default="hover")
    p.add_argument("--controller", choices=[c.value for c in Controller], default="sf-eso")
    p.add_argument("--disturbance", choices=list(DISTURBANCE_PRESETS), default="paper")
    _add_reading_options(p)
    p.add_argument("--out", type=Path, default=None, help="write time series and figures here")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON line")

    p = sub.add_parser("interpretations",
                       help="how close every reading of the paper's open choices gets")
    p.add_argument("--dt", type=_number("positive"), default=DEFAULT_DT)
    p.add_argument("--out", type=Path, default=None, help="write interpretations.md/json here")

    p = sub.add_parser("bench", help="time quadeso against solve_ivp, python-control and C")
    p.add_argument("--quick", action="store_true", help="fewer repeats and batch sizes")
    p.add_argument("--dt", type=_number("positive"), default=DEFAULT_DT)
    p.add_argument("--json", action="store_true", help="print the results as one JSON line")
    return parser


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from quadeso.reproduce import run_paper, write_outputs

    start = time.perf_counter()
    rep = run_paper(args.engine, **_overrides(args))
    elapsed = time.perf_counter() - start
    print(rep.format_tables())
    failed = [f"{e.value}/{c.value}: {r.message}" for (e, c), r in rep.runs.items() if not r.ok]
    for line in failed:
        print(f"warning: {line}", file=sys.stderr)
    paths = write_outputs(rep, args.out, figures=not args.no_figures, csv=not args.no_csv)
    print(f"4 runs in {elapsed:.2f} s ({args.engine}); wrote {len(paths)} files to {args.out}/")
    return EXIT_SIMULATION_FAILED if failed else 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from quadeso.simulate import simulate

    overrides = _overrides(args)
    overrides["disturbance"] = DISTURBANCE_PRESETS[args.disturbance]()
    config = experiment_config(args.experiment, args.controller, **overrides)
    start = time.perf_counter()
    result = simulate(config, args.engine)
    elapsed = time.perf_counter() - start
    m = result.metrics
    print(f"{args.experiment} / {args.controller} / {config.feedback.value} feedback: "
          f"{result.message} ({elapsed:.3f} s, {args.engine})")
    print(f"{'':8s}" + "".join(f"{a:>12s}" for a in m.iae))
    for name in ("iae", "ise", "itae", "rms", "max_abs", "effort"):
        values = getattr(m, name)
        print(f"{name:8s}" + "".join(f"{values[a]:12.5g}" for a in values))
    if args.out is not None:
        from quadeso.export import write_timeseries_csv
        from quadeso.plots import single_run_figures

        stem = f"{args.experiment}_{args.controller}"
        write_timeseries_csv(result, args.out / f"{stem}.csv")
        single_run_figures(result, args.out, stem)
        print(f"wrote {args.out}/{stem}.csv and figures")
    if args.json:
        print(json.dumps({**m.as_dict(), "status": result.status.value,
                          "message": result.message, "t_stop": result.t_stop,
                          "wall_time_s": elapsed}))
    return 0 if result.ok else EXIT_SIMULATION_FAILED


def _cmd_interpretations(args: argparse.Namespace) -> int:
    from quadeso.export import write_json
    from quadeso.reproduce import format_interpretation_markdown, interpretation_table

    rows = interpretation_table(progress=lambda s: print(s, file=sys.stderr), dt=args.dt)
    text = format_interpretation_markdown(rows)
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "interpretations.md").write_text(text + "\n")
        write_json({"rows": rows}, args.out / "interpretations.json")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from quadeso.bench import main_bench

    return main_bench(args.quick, args.dt, args.json)


COMMANDS = {"reproduce": _cmd_reproduce, "simulate": _cmd_simulate,
            "interpretations": _cmd_interpretations, "bench": _cmd_bench}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``quadeso`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command in ("reproduce", "simulate", "bench"):
            _warm_core()
        return COMMANDS[args.command](args)
    except QuadesoError as err:
        print(f"quadeso {args.command}: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"quadeso {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader of stdout went away (e.g. `| head`): stop quietly, as Unix tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
