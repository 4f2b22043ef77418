"""quadeso: simulate disturbance-rejection control of a quadrotor.

Reproduce the paper's Tables I and II and Figures 2 and 3 (``quadeso reproduce``), run one
experiment with any controller and option (``quadeso simulate``), one scenario file
(``quadeso run``) or a study of many (``quadeso study``, ``quadeso summarize``), compare every
reading of the paper's open choices (``quadeso interpretations``), the controllers under ideal
and realistic conditions (``quadeso conditions``, ``quadeso compare``), analyse the linear loop
and choose the ESO's bandwidth (``quadeso analyze``), gather results in one HTML page
(``quadeso report``) or time quadeso against scipy and python-control (``quadeso bench``).
``quadeso COMMAND --help`` lists each command's options and their defaults.
"""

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

from quadeso.blocks.control import CONTROLLERS
from quadeso.blocks.control.dfl import Feedback
from quadeso.blocks.estimation import Discretization, EsoInit, EsoSettings
from quadeso.blocks.estimation_ldo import LdoSettings
from quadeso.conditions import COMPARED_BANDWIDTHS, Conditions
from quadeso.disturbances import DISTURBANCE_PRESETS, DisturbanceEntry
from quadeso.errors import ConfigError, Interrupted, QuadesoError
from quadeso.experiments import DEFAULT_READING, READINGS, Experiment, experiment_config
from quadeso.scenario import (
    DEFAULT_DT,
    DEFAULT_DURATION,
    Execution,
    InitialCondition,
    PlantModel,
)
from quadeso.simulate import DEFAULT_MEMORY_BUDGET, Engine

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
        if kind == "non-negative" and value < 0:
            raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
        return value
    parse.__name__ = f"{kind} number"
    return parse


def _numbers(text: str, n: int, what: str) -> tuple[float, ...]:
    parts = text.split(",")
    if len(parts) != n:
        raise argparse.ArgumentTypeError(f"{what}: expected {n} numbers separated by commas, "
                                         f"got {text!r}")
    return tuple(_number("any")(part) for part in parts)


def _torque_step(text: str):
    """``TIME:TPHI,TTHETA,TPSI[:DURATION]`` as a torque step."""
    from quadeso.blocks.source_torque_step import TorqueStep

    fields = text.split(":")
    if len(fields) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected TIME:TPHI,TTHETA,TPSI[:DURATION] [s, N m, "
                                         f"s], got {text!r}")
    time = _number("non-negative")(fields[0])
    torque = _numbers(fields[1], 3, "torque [N m]")
    duration = _number("positive")(fields[2]) if len(fields) == 3 else None
    try:
        return TorqueStep(torque=torque, time=time, duration=duration)
    except ConfigError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _sensor_bias(text: str):
    """``X,Y,Z[:PHI,THETA,PSI]`` as a sensor bias."""
    from quadeso.blocks.sensor_bias import SensorBias

    fields = text.split(":")
    if len(fields) not in (1, 2):
        raise argparse.ArgumentTypeError(f"expected X,Y,Z[:PHI,THETA,PSI] [m, rad], got "
                                         f"{text!r}")
    position = _numbers(fields[0], 3, "position bias [m]")
    attitude = _numbers(fields[1], 3, "attitude bias [rad]") if len(fields) == 2 else (
        0.0, 0.0, 0.0)
    return SensorBias(position=position, attitude=attitude)


_torque_step.__name__ = "torque step"
_sensor_bias.__name__ = "sensor bias"

COMPILE_NOTICE_AFTER_S = 1.5


def _warm_core(scenarios) -> None:
    """Load the compiled loops the scenarios need, saying so on stderr if that takes long.

    A first, cold compile of a loop takes a while; later processes load it from numba's cache.
    """
    from quadeso.compose import composition
    from quadeso.simulate import simulate
    from quadeso.watch import ProgressBar

    firsts: dict = {}
    for sc in scenarios:  # one short run per distinct loop compiles (or loads) it
        firsts.setdefault(composition(sc), sc)
    notice = threading.Timer(COMPILE_NOTICE_AFTER_S, lambda: print(
        "quadeso: compiling the closed loop (first use of this controller and execution after "
        "installing; then cached)...", file=sys.stderr, flush=True))
    # On a terminal a bar shows the loops done and the time elapsed while numba compiles.
    bar = ProgressBar(len(firsts), "compiling the closed loop", "loop")
    done = threading.Event()

    def tick() -> None:
        while not done.wait(0.5):
            bar.refresh()

    ticker = threading.Thread(target=tick, daemon=True)
    notice.start()
    ticker.start()
    try:
        for i, sc in enumerate(firsts.values()):
            short = sc.with_(duration=sc.dt * sc.steps_per_sample, record_every=1)
            simulate(short)
            bar.update_to(i + 1)
    finally:
        notice.cancel()
        done.set()
        ticker.join()
        bar.close()


def _add_reading_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--reading", choices=list(READINGS), default=None,
                   help=f"preset of the paper's open choices (default: {DEFAULT_READING})")
    p.add_argument("--feedback", choices=[e.value for e in Feedback], default=None,
                   help="states the SF acts on: the true states w of (26), the same computed "
                        "with the nominal model, or the ESO's estimates (default: from "
                        "--reading)")
    p.add_argument("--entry", choices=[e.value for e in DisturbanceEntry], default=None,
                   help="where the disturbance enters: as a force, or added to the "
                        "linearized input (default: from --reading)")
    p.add_argument("--eso-init", choices=[e.value for e in EsoInit], default=None,
                   help="initial ESO state: zero or the true state (default: from --reading)")
    p.add_argument("--torque-step", type=_torque_step, action="append", default=None,
                   metavar="T:TPHI,TTHETA,TPSI[:DUR]",
                   help="add a body torque [N m] from time T [s] (for DUR s; repeatable)")
    p.add_argument("--sensor-bias", type=_sensor_bias, action="append", default=None,
                   metavar="X,Y,Z[:PHI,THETA,PSI]",
                   help="add a constant bias [m, rad] to the measured position and attitude "
                        "(repeatable)")
    p.add_argument("--dt", type=_number("positive"), default=None, metavar="S",
                   help=f"RK4 step [s] (default {DEFAULT_DT}; with --execution sampled the "
                        f"largest step <= {DEFAULT_DT} that divides the control period)")
    p.add_argument("--duration", type=_number("positive"), default=None, metavar="S",
                   help=f"simulated time [s] (default {DEFAULT_DURATION:g})")
    p.add_argument("--omega-q", type=_number("positive"), default=None, metavar="RAD_S",
                   help=f"translational ESO bandwidth (the LDO's lambda with sf-ldo) [rad/s] "
                        f"(default {EsoSettings().omega_q:g})")
    p.add_argument("--initial-thrust", type=_number("any"), default=None, metavar="N",
                   help="zeta(0) [N] (default m g; 0 is the paper's literal, singular value)")
    p.add_argument("--engine", choices=[e.value for e in Engine], default=Engine.COMPILED.value,
                   help="integrator: compiled RK4, the same RK4 interpreted, or scipy solve_ivp "
                        "(default: %(default)s)")
    p.add_argument("--execution", choices=[e.value for e in Execution], default=None,
                   help="controller and observer inside every RK4 stage, or sampled at "
                        "--control-rate with zero-order hold (default: continuous; sampled "
                        "under --conditions realistic)")
    p.add_argument("--conditions", choices=[c.value for c in Conditions],
                   default=Conditions.IDEAL.value,
                   help="the paper's ideal loop, or the realistic preset: 500 Hz sampled "
                        "control, rotors with limits and 30 ms lag, 100 Hz mocap, wind with "
                        "turbulence (default: %(default)s)")
    p.add_argument("--plant", choices=[m.value for m in PlantModel], default=None,
                   help="plant model: the paper's eqs. (1)-(6) or the Newton-Euler rigid body "
                        "(default: paper)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="seed of sensor noise and turbulence (default 0)")
    p.add_argument("--control-rate", type=_number("positive"), default=None, metavar="HZ",
                   help="control and observer rate [Hz] for --execution sampled (required "
                        "there)")
    p.add_argument("--measurement-delay", type=int, default=0, metavar="K",
                   help="samples by which measurements arrive late (sampled; default 0)")
    p.add_argument("--eso-discretization", choices=[e.value for e in Discretization],
                   default=None,
                   help="sampled ESO (or LDO): exact zero-order hold or forward Euler "
                        f"(default: {EsoSettings().discretization.value})")


def _overrides(args: argparse.Namespace) -> dict:
    settings: dict = {"reading": args.reading or DEFAULT_READING,
                      "conditions": Conditions(args.conditions)}
    if args.plant is not None:
        settings["plant_model"] = PlantModel(args.plant)
    if args.seed is not None:
        settings["seed"] = args.seed
    for key, enum in (("feedback", Feedback), ("entry", DisturbanceEntry),
                      ("eso_init", EsoInit)):
        value = getattr(args, key)
        if value is not None:
            settings[key] = enum(value)
    if args.dt is not None:
        settings["dt"] = args.dt
    if args.duration is not None:
        settings["duration"] = args.duration
    eso = {}
    sampled = (args.execution == Execution.SAMPLED.value
               or (args.execution is None and args.conditions == Conditions.REALISTIC.value))
    if args.eso_discretization is not None:
        if not sampled:
            raise ConfigError("--eso-discretization chooses how the sampled ESO is discretized; "
                              "continuous execution integrates the ESO with the plant (add "
                              "--execution sampled --control-rate HZ)")
        eso["discretization"] = Discretization(args.eso_discretization)
    if args.omega_q is not None:
        eso["omega_q"] = args.omega_q
    if eso:
        settings["eso"] = EsoSettings(**eso)
        settings["ldo"] = LdoSettings(**eso)  # omega_q and discretization mean the same
    if args.initial_thrust is not None:
        settings["initial"] = InitialCondition(thrust=args.initial_thrust)
    if args.execution is not None:
        settings["execution"] = Execution(args.execution)
    if args.control_rate is not None:
        settings["control_rate"] = args.control_rate
    if args.measurement_delay:
        settings["measurement_delay"] = args.measurement_delay
    if args.torque_step:
        settings["sources"] = tuple(args.torque_step)
    if args.sensor_bias:
        settings["sensor_errors"] = tuple(args.sensor_bias)
    return settings


ESO_FLAGS = (("omega_q", "--omega-q"), ("eso_init", "--eso-init"),
             ("eso_discretization", "--eso-discretization"))


def _scenario(experiment: str, controller: str, settings: dict,
              args: argparse.Namespace | None = None):
    """The scenario of an experiment, with ESO options dropped for controllers without one.

    With ``args`` (a single run), ESO flags the user gave for a run without an ESO are refused
    rather than dropped.
    """
    options = CONTROLLERS[controller].options
    settings = dict(settings)
    for key in ("eso", "ldo"):
        if key not in options:
            settings.pop(key, None)
    scenario = experiment_config(experiment, controller, **settings)
    if args is not None and scenario.estimator is None:
        given = [flag for key, flag in ESO_FLAGS if getattr(args, key) is not None]
        if given:
            raise ConfigError(f"{given[0]} sets the ESO, and this run of {scenario.label} has "
                              f"none (SF-ESO, or SF with --feedback estimated, runs one)")
    return scenario


def build_parser() -> argparse.ArgumentParser:
    """The ``quadeso`` argument parser."""
    from quadeso import __version__

    parser = _Parser(prog="quadeso", description=__doc__.replace("``", "'"),
                     formatter_class=argparse.RawDescriptionHelpFormatter,
                     epilog="exit codes: 0 done, 2 refused input, 3 a run failed (singular, "
                            "flipped or diverged), 130 interrupted (what finished is kept)")
    parser.add_argument("--version", action="version", version=f"quadeso {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("reproduce", help="reproduce Tables I and II and Figures 2 and 3")
    _add_reading_options(p)
    p.add_argument("--out", type=Path, default=Path("results"), metavar="DIR",
                   help="output folder for tables.json, CSV files and figures "
                        "(default: %(default)s)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-csv", action="store_true", help="skip the time-series CSV files")

    p = sub.add_parser("simulate", help="one simulation run")
    p.add_argument("--experiment", choices=[e.value for e in Experiment], default="hover",
                   help="the paper's set point (33) or circle (34) (default: %(default)s)")
    p.add_argument("--controller", choices=list(CONTROLLERS), default="sf-eso",
                   help="; ".join(f"{c.name}: {c.description}" for c in CONTROLLERS.values())
                   + " (default: %(default)s)")
    p.add_argument("--disturbance", choices=list(DISTURBANCE_PRESETS), default=None,
                   help="eq. (31) or none (default: paper; none under --conditions "
                        "realistic, whose wind is the disturbance)")
    _add_reading_options(p)
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="folder for the time-series CSV and figures (default: write none)")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON line")
    p.add_argument("--record-every", type=int, default=None, metavar="K",
                   help="store every k-th RK4 grid point of the time series (default 1)")
    p.add_argument("--metrics-only", action="store_true",
                   help="record no time series: metrics in constant memory, for long runs")
    p.add_argument("--memory-budget", type=_number("positive"), metavar="GIB",
                   default=DEFAULT_MEMORY_BUDGET / 2**30,
                   help="refuse a run whose recorded series need more [GiB] "
                        "(default: %(default)g)")

    p = sub.add_parser("run", help="run one scenario file")
    p.add_argument("file", type=Path, metavar="FILE",
                   help="scenario file (TOML), or a CSV or JSON result of quadeso, whose "
                        "embedded scenario is run again")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="folder for STEM.json (metrics, status, the scenario and the quadeso "
                        "version) and, when the scenario records time series, STEM.csv "
                        "(STEM: the file's name without suffix; default: write none)")
    p.add_argument("--engine", choices=[e.value for e in Engine], default=Engine.COMPILED.value,
                   help="integrator (default: %(default)s)")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON line")
    p.add_argument("--memory-budget", type=_number("positive"), metavar="GIB",
                   default=DEFAULT_MEMORY_BUDGET / 2**30,
                   help="refuse a run whose recorded series need more [GiB] "
                        "(default: %(default)g)")

    p = sub.add_parser("study", help="run a study file (sweeps, random draws, seeds) into a "
                                     "Parquet dataset")
    p.add_argument("file", type=Path, metavar="FILE", help="study file (TOML)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="dataset folder: one Parquet file per chunk and _study.json (default: "
                        "results/STEM, STEM the file's name without suffix)")
    p.add_argument("--resume", action="store_true",
                   help="run only the chunks missing from DIR (which must hold the same "
                        "study); without it a DIR holding a dataset is refused")
    p.add_argument("--chunk", type=int, default=None, metavar="N",
                   help="scenarios per chunk, one Parquet file each (default: the file's "
                        "study.chunk, else 1024; a resume keeps the folder's)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the chunks on the workers of this Dask distributed scheduler "
                        "(tcp://HOST:PORT; needs the 'cluster' extra); the chunks are written "
                        "here as they finish (default: run here on all cores)")

    p = sub.add_parser("summarize", help="statistics and figures of a study's dataset")
    p.add_argument("dataset", type=Path, metavar="DIR", help="dataset folder of 'quadeso study'")
    p.add_argument("--by", nargs="+", default=None, metavar="KEY",
                   help="keys to group by (default: every varied key but the seeds and the "
                        "random draws, and the controller's label if it varies)")
    p.add_argument("--metric", nargs="+", default=None, metavar="NAME",
                   help="metric columns to summarize (default: iae_x iae_y iae_z iae_psi; "
                        "the first is the one drawn)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write summary.md, summary.json and the figures here (default: "
                        "print only)")
    p.add_argument("--no-figures", action="store_true", help="with --out, skip the figures")
    p.add_argument("--partial", action="store_true",
                   help="summarize the chunks present in an interrupted study's folder")

    p = sub.add_parser("interpretations",
                       help="how close every reading of the paper's open choices gets")
    p.add_argument("--dt", type=_number("positive"), default=DEFAULT_DT, metavar="S",
                   help="RK4 step [s] of every run (default: %(default)g)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write interpretations.md and interpretations.json here "
                        "(default: print only)")

    p = sub.add_parser("conditions",
                       help="SF, SF-ESO and PID on both experiments, ideal and realistic")
    p.add_argument("--plant", choices=[m.value for m in PlantModel], default=None,
                   help="plant model of every run (default: paper)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="seed of sensor noise and turbulence (default 0)")
    p.add_argument("--omega-q", type=_number("positive"), nargs="+", default=None,
                   metavar="W", help="ESO bandwidths [rad/s] to run each ESO-based controller "
                   f"at (default: {' '.join(f'{w:g}' for w in COMPARED_BANDWIDTHS)})")
    p.add_argument("--json", action="store_true", help="print the rows as one JSON line")

    p = sub.add_parser("compare", help="every controller on the same cases, ranked per metric")
    p.add_argument("--controllers", nargs="+", choices=list(CONTROLLERS), default=None,
                   metavar="NAME", help=f"controllers to compare (default: all: "
                   f"{' '.join(CONTROLLERS)})")
    p.add_argument("--cases", nargs="+", default=None, metavar="CASE",
                   help="experiments, optionally with ':realistic', or scenario files (.toml) "
                        "whose controller is swapped (default: hover circle hover:realistic "
                        "circle:realistic)")
    p.add_argument("--metric", nargs="+", default=None, metavar="NAME",
                   help="metrics to show, the first ranks: iae ise itae rms max_abs (sums over "
                        "x, y, z), thrust_effort torque_effort saturated_s (default: all, "
                        "ranked by iae)")
    p.add_argument("--omega-q", type=_number("positive"), default=None, metavar="W",
                   help="observer bandwidth [rad/s] of every controller that runs one: the "
                        "ESO's omega_q, the LDO's lambda (default: each case's, the paper's 70)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write compare.md, compare.csv, compare.json and one figure per case "
                        "with the responses overlaid (default: print only)")
    p.add_argument("--json", action="store_true", help="print the rows as one JSON line")

    p = sub.add_parser("report", help="one self-contained HTML page of result folders")
    p.add_argument("folders", nargs="+", type=Path, metavar="DIR",
                   help="folders written by a command's --out (reproduce, compare, analyze, "
                        "interpretations, summarize, simulate)")
    p.add_argument("--out", type=Path, default=Path("report.html"), metavar="FILE",
                   help="the HTML file to write (default: %(default)s)")
    p.add_argument("--title", default="quadeso report", help="page title (default: "
                   "%(default)s)")

    p = sub.add_parser("analyze", help="linear analysis of one translational axis: "
                       "disturbance and noise transfer functions, bandwidth suggestion")
    p.add_argument("--noise", type=_number("non-negative"), default=1e-3, metavar="M",
                   help="position noise, standard deviation [m] (default: %(default)g)")
    p.add_argument("--rate", type=_number("positive"), default=100.0, metavar="HZ",
                   help="rate of the position samples [Hz] (default: %(default)g)")
    p.add_argument("--band", type=_number("positive"), nargs=2, default=[0.5, 3.0],
                   metavar=("LO", "HI"), help="angular frequencies the disturbance occupies "
                   "[rad/s] (default: 0.5 3, those of (31))")
    p.add_argument("--accel", type=_number("non-negative"), default=1.0, metavar="A",
                   help="disturbance force per unit mass, amplitude [m/s^2] (default: "
                        "%(default)g)")
    p.add_argument("--feedback", choices=["true", "estimated"], default="estimated",
                   help="states the SF acts on: the true ones (ideal sensing) or the ESO's "
                        "estimates (measured outputs; default)")
    p.add_argument("--authority", type=_number("positive"), default=None, metavar="V",
                   help="largest |v| the actuators give [m/s^4] (default: the reference "
                        "rotors' at hover, g tau_max / I)")
    p.add_argument("--omega-q", type=_number("positive"), nargs="+", default=[10.0, 20.0, 70.0],
                   metavar="W", help="ESO bandwidths [rad/s] drawn in the Bode figure "
                   "(default: 10 20 70)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write analysis.json, bode.png and tradeoff.png here (default: print "
                        "only)")
    p.add_argument("--json", action="store_true", help="print the results as one JSON line")

    p = sub.add_parser("bench", help="time quadeso against solve_ivp and python-control")
    p.add_argument("--quick", action="store_true", help="fewer repeats and batch sizes")
    p.add_argument("--dt", type=_number("positive"), default=DEFAULT_DT, metavar="S",
                   help="RK4 step [s] of the timed runs (default: %(default)g)")
    p.add_argument("--json", action="store_true", help="print the results as one JSON line")
    return parser


def _prepare_out(path: Path | None, names: list[str]):
    """Check an output folder before computing (None when no files are written)."""
    if path is None:
        return None
    from quadeso.output import prepare_output_dir

    return prepare_output_dir(path, names)


def _require_figures(what: str) -> None:
    """ConfigError before any work when figures are asked for and matplotlib is missing."""
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:
        raise ConfigError(f"{what} needs matplotlib, which is not installed: pip install "
                          f"'quadeso[figures]' (or matplotlib)")


def _compute(out, work, keep_partial: bool = True):
    """(value, exit code, seconds) of ``work()``, keeping what an interrupt left.

    With ``keep_partial``, Ctrl-C gives the partial value of :class:`Interrupted` and code 130;
    any other failure (and, without it, Ctrl-C too) removes the output folders created for
    ``out`` (still empty) before it propagates.
    """
    start = time.perf_counter()
    try:
        try:
            value, code = work(), 0
        except Interrupted as stop:
            if not keep_partial:
                raise
            value, code = stop.partial, EXIT_INTERRUPTED
    except BaseException:
        if out is not None:
            out.discard_if_empty()
        raise
    return value, code, time.perf_counter() - start


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from quadeso.reproduce import output_names, run_paper, write_outputs
    from quadeso.simulate import check_run

    settings = _overrides(args)
    scenarios = [_scenario(e, c, settings) for e in ("hover", "circle") for c in ("sf", "sf-eso")]
    for sc in scenarios:
        check_run(sc, args.engine)
    if not args.no_figures:
        _require_figures("drawing the figures (skip them with --no-figures)")
    out = _prepare_out(args.out, output_names(figures=not args.no_figures, csv=not args.no_csv))
    _compute(out, lambda: _warm_core(scenarios[:2]), keep_partial=False)
    rep, code, elapsed = _compute(out, lambda: run_paper(args.engine, **settings))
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


def _print_metrics(result, header: str) -> None:
    m = result.metrics
    print(header)
    print(f"{'':8s}" + "".join(f"{a:>12s}" for a in m.iae))
    for name in ("iae", "ise", "itae", "rms", "max_abs", "effort"):
        values = getattr(m, name)
        print(f"{name:8s}" + "".join(f"{values[a]:12.5g}" if math.isfinite(values[a])
                                     else f"{'-':>12s}" for a in values))


def _cmd_simulate(args: argparse.Namespace) -> int:
    from quadeso.simulate import check_run, simulate

    overrides = _overrides(args)
    if args.disturbance is not None:
        overrides["disturbance"] = DISTURBANCE_PRESETS[args.disturbance]()
    if args.record_every is not None:
        overrides["record_every"] = args.record_every
    if args.metrics_only:
        overrides["record"] = False
    scenario = _scenario(args.experiment, args.controller, overrides, args)
    if args.metrics_only and args.out is not None:
        raise ConfigError("--out writes time series and figures, and --metrics-only records "
                          "none; drop one of them")
    budget = args.memory_budget * 2**30
    check_run(scenario, args.engine, budget)
    stem = f"{args.experiment}_{args.controller}"
    if args.out is not None:
        _require_figures("--out (it writes figures with the time series)")
    out = _prepare_out(args.out, [f"{stem}.csv", f"{stem}_time.png", f"{stem}_eso.png",
                                    f"{stem}_conditions.png"])
    _compute(out, lambda: _warm_core([scenario]), keep_partial=False)
    result, code, elapsed = _compute(out, lambda: simulate(scenario, args.engine,
                                                           memory_budget=budget))
    _print_metrics(result, f"{args.experiment} / {result.label} / {scenario.execution.value}: "
                           f"{result.message} ({elapsed:.3f} s, {args.engine})")
    if out is not None:
        from quadeso.export import write_timeseries_csv
        from quadeso.plots import single_run_figures

        paths = [write_timeseries_csv(result, out / f"{stem}.csv")]
        paths += single_run_figures(result, out, stem)
        print(f"wrote {', '.join(p.name for p in paths)} to {args.out}/")
    return _finish_run("simulate", result, code, elapsed, args.json)


def _finish_run(command: str, result, code: int, elapsed: float, as_json: bool) -> int:
    """The JSON line (with ``--json``) and the exit code of a single run."""
    if as_json:
        from quadeso.export import json_safe

        print(json.dumps(json_safe({**result.metrics.as_dict(), "status": result.status.value,
                                    "message": result.message, "t_stop": result.t_stop,
                                    "wall_time_s": elapsed}), allow_nan=False))
    if code:
        print(f"quadeso {command}: {result.message}", file=sys.stderr)
        return code
    return 0 if result.ok else EXIT_SIMULATION_FAILED


def _cmd_run(args: argparse.Namespace) -> int:
    from quadeso.export import result_json, write_json, write_timeseries_csv
    from quadeso.scenario_file import embedded_scenario
    from quadeso.simulate import check_run, simulate

    scenario = embedded_scenario(args.file)
    budget = args.memory_budget * 2**30
    check_run(scenario, args.engine, budget)
    stem = args.file.stem
    out = _prepare_out(args.out, [f"{stem}.json"] + ([f"{stem}.csv"] if scenario.record else []))
    _compute(out, lambda: _warm_core([scenario]), keep_partial=False)
    result, code, elapsed = _compute(out, lambda: simulate(scenario, args.engine,
                                                           memory_budget=budget))
    _print_metrics(result, f"{args.file.name} / {result.label} / {scenario.execution.value}: "
                           f"{result.message} ({elapsed:.3f} s, {args.engine})")
    if out is not None:
        paths = [write_json(result_json(result, elapsed), out / f"{stem}.json")]
        if scenario.record:
            paths.append(write_timeseries_csv(result, out / f"{stem}.csv"))
        print(f"wrote {', '.join(p.name for p in paths)} to {args.out}/")
    return _finish_run("run", result, code, elapsed, args.json)


def _cmd_study(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from quadeso.study import default_folder, load_study, run_study

    study = load_study(args.file)
    if args.chunk is not None:
        study = replace(study, chunk=args.chunk)
    folder = args.out if args.out is not None else default_folder(args.file)
    run, code, elapsed = _compute(None, lambda: run_study(study, folder, resume=args.resume,
                                                          scheduler=args.scheduler))
    print(f"{run.scenarios} of {len(study)} scenarios in {len(run.written) + len(run.kept)} of "
          f"{run.n_chunks} chunks ({len(run.written)} run in {elapsed:.1f} s, "
          f"{len(run.kept)} kept); {run.failures} did not reach their final time; dataset "
          f"in {folder}/")
    if code:
        print(f"quadeso study: interrupted; the chunks written are kept: run it again with "
              f"--resume --out {folder}", file=sys.stderr)
    return code


def _cmd_summarize(args: argparse.Namespace) -> int:
    from quadeso.export import write_json
    from quadeso.output import atomic_write_text
    from quadeso.summary import DEFAULT_METRICS, format_summary, load_dataset, summarize

    data = load_dataset(args.dataset, complete=not args.partial)
    metrics = args.metric or list(DEFAULT_METRICS)
    rows = summarize(data, args.by, metrics)
    figures = args.out is not None and not args.no_figures
    if figures:
        _require_figures("drawing the figures (skip them with --no-figures)")
    names = ["summary.md", "summary.json"]
    if figures:
        from quadeso.study_plots import FIGURES

        names += FIGURES
    out = _prepare_out(args.out, names)
    text = format_summary(rows, metrics)
    print(text)
    if out is not None:
        paths = [atomic_write_text(out / "summary.md", text + "\n"),
                 write_json({"quadeso_version": data.manifest["quadeso_version"],
                             "base_scenario": data.manifest["base_scenario"],
                             "study": data.manifest["study"], "rows": rows},
                            out / "summary.json")]
        if figures:
            from quadeso.study_plots import summary_figures

            paths += summary_figures(data, out, metrics[0], args.by)
        print(f"wrote {', '.join(p.name for p in paths)} to {args.out}/")
    return 0


def _cmd_interpretations(args: argparse.Namespace) -> int:
    from quadeso.export import write_json
    from quadeso.output import atomic_write_text
    from quadeso.reproduce import (
        INTERPRETATION_ROWS,
        format_interpretation_markdown,
        interpretation_table,
    )
    from quadeso.watch import ProgressBar

    out = _prepare_out(args.out, ["interpretations.md", "interpretations.json"])
    bar = ProgressBar(INTERPRETATION_ROWS, "interpretations", "reading")
    done = [0]

    def advance(_: str) -> None:
        done[0] += 1
        bar.update_to(done[0])

    try:
        rows, code, _ = _compute(out, lambda: interpretation_table(progress=advance,
                                                                   dt=args.dt))
    finally:
        bar.close()
    text = format_interpretation_markdown(rows)
    print(text)
    if out is not None:
        atomic_write_text(out / "interpretations.md", text + "\n")
        from quadeso import __version__

        write_json({"quadeso_version": __version__, "rows": rows, "complete": not code},
                   out / "interpretations.json")
    if code:
        print(f"quadeso interpretations: interrupted after {len(rows)} rows; they are shown "
              f"above", file=sys.stderr)
    return code


def _cmd_conditions(args: argparse.Namespace) -> int:
    from quadeso.conditions import (
        OFFSET_START,
        compare_conditions,
        format_comparison,
        format_startup,
        plan_conditions,
        startup_remedies,
    )
    from quadeso.export import json_safe
    from quadeso.scenario import InitialCondition

    overrides: dict = {}
    if args.plant is not None:
        overrides["plant_model"] = PlantModel(args.plant)
    if args.seed is not None:
        overrides["seed"] = args.seed
    from quadeso.watch import ProgressBar

    omegas = COMPARED_BANDWIDTHS if args.omega_q is None else tuple(args.omega_q)
    runs = plan_conditions(omega_q=omegas, **overrides)  # refuses bad options before any run
    bar = ProgressBar(len(runs), "conditions", "run")
    def work() -> tuple[list[dict], list[dict], list[dict]]:
        rows = compare_conditions(runs, on_row=lambda _: bar.advance())
        starts = (startup_remedies(**overrides),
                  startup_remedies(initial=InitialCondition(position=OFFSET_START), **overrides))
        return rows, *starts

    try:
        (rows, paper_start, offset_start), _, elapsed = _compute(None, work,
                                                                 keep_partial=False)
    finally:
        bar.close()
    if args.json:
        print(json.dumps(json_safe({"rows": rows, "startup": {
            "paper_start": paper_start, "offset_start": offset_start}}), allow_nan=False))
    else:
        print(format_comparison(rows))
        print(f"\nESO start-up remedies, SF-ESO hover, ideal conditions, from the paper's start "
              f"(0, 0, 0):\n{format_startup(paper_start)}")
        print(f"\n... and from {OFFSET_START}, where a start from zero is an output error:\n"
              f"{format_startup(offset_start)}")
        print(f"{len(rows) + 2 * len(paper_start)} runs in {elapsed:.1f} s")
    # Failed runs are findings of the comparison, shown in its rows; the command succeeded.
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from quadeso.compare import (
        BUILTIN_CASES,
        EXTRA_METRICS,
        RANKED_METRICS,
        cases_of,
        flat_rows,
        format_ranking,
        plan,
        run_comparison,
    )
    from quadeso.export import json_safe, write_json
    from quadeso.output import atomic_write_text
    from quadeso.watch import ProgressBar

    metrics = args.metric or list(RANKED_METRICS + EXTRA_METRICS)
    unknown = [m for m in metrics if m not in RANKED_METRICS + EXTRA_METRICS]
    if unknown:
        raise ConfigError(f"unknown metric {', '.join(map(repr, unknown))}; known: "
                          f"{', '.join(RANKED_METRICS + EXTRA_METRICS)}")
    controllers = args.controllers or list(CONTROLLERS)
    cases = cases_of(args.cases or BUILTIN_CASES, args.omega_q)
    if args.out is not None:
        _require_figures("--out (it writes the overlaid responses)")
    out = _prepare_out(args.out, ["compare.md", "compare.csv", "compare.json"]
                       + [f"{c.name.replace(':', '_')}_time.png" for c in cases])
    # Every scenario is built and checked before the first run; with the default (every
    # controller), one that cannot run a case is listed with its reason instead.
    planned = plan(controllers, cases, skip_refused=not args.controllers)
    scenarios = [p.scenario for p in planned if p.scenario is not None]
    _compute(out, lambda: _warm_core(scenarios), keep_partial=False)
    bar = ProgressBar(len(scenarios), "compare", "run")
    results: dict[str, dict] = {}
    def keep(case: str, controller: str, result) -> None:
        if out is not None:
            results.setdefault(case, {})[controller] = result

    try:
        rows, code, elapsed = _compute(out, lambda: run_comparison(
            planned, lambda _: bar.advance(), keep))
    finally:
        bar.close()
    text = format_ranking(rows, metrics)
    if args.json:
        print(json.dumps(json_safe({"rows": rows}), allow_nan=False))
    else:
        print(text)
        print(f"\n{len(rows)} runs in {elapsed:.1f} s")
    if out is not None:
        import csv
        import io

        from quadeso.plots import ZOOM_SECONDS, save, time_response

        header, table = flat_rows(rows)
        buf = io.StringIO()
        writer = csv.writer(buf)
        writer.writerow(header)
        writer.writerows(table)
        atomic_write_text(out / "compare.csv", buf.getvalue())
        atomic_write_text(out / "compare.md", text + "\n")
        write_json({"rows": rows}, out / "compare.json")
        for case, by in results.items():
            good = {r.label: r for r in by.values() if r.ok}
            if good:
                save(time_response(good, f"{case}: every controller that finished",
                                   zoom=ZOOM_SECONDS), out / f"{case.replace(':', '_')}_time.png")
        print(f"wrote compare.md, compare.csv, compare.json and the figures to {args.out}/")
    return code


def _cmd_report(args: argparse.Namespace) -> int:
    from quadeso.output import atomic_write_text
    from quadeso.report import build_report

    if args.out.is_dir():
        raise ConfigError(f"--out {args.out}: is a folder; give the HTML file to write")
    page = build_report(args.folders, args.title)
    atomic_write_text(args.out, page)
    print(f"wrote {args.out} ({len(page) / 1e6:.1f} MB, figures embedded)")
    return 0


def _cmd_analyze(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from quadeso.export import json_safe, write_json
    from quadeso.linear import AUTHORITY_SIGMAS, AxisDesign, rotor_authority, suggest, tradeoff
    from quadeso.output import atomic_write_text

    if args.out is not None:
        _require_figures("--out (it writes the Bode and trade-off figures)")
    out = _prepare_out(args.out, ["analysis.md", "analysis.json", "bode.png", "tradeoff.png"])
    estimated = args.feedback == "estimated"
    authority = rotor_authority() if args.authority is None else args.authority
    rows = tradeoff(args.noise, args.rate, tuple(args.band), args.accel, estimated=estimated,
                    authority=authority)
    best = suggest(rows)
    result = {"noise_m": args.noise, "rate_hz": args.rate, "band_rad_s": list(args.band),
              "accel_m_s2": args.accel, "feedback": args.feedback, "authority_m_s4": authority,
              "rows": [asdict(r) for r in rows],
              "suggested_omega_q": None if best is None else best.omega}
    lines = [f"SF-ESO, one translational axis, SF on the {args.feedback} states; position "
             f"noise {args.noise:g} m at {args.rate:g} Hz; disturbance F/m of {args.accel:g} "
             f"m/s^2 in {args.band[0]:g}-{args.band[1]:g} rad/s; authority {authority:.0f} "
             f"m/s^4", "",
             "| omega_q [rad/s] | RMS error, disturbance [m] | RMS error, noise [m] | "
             "total [m] | RMS v from noise [m/s^4] | fits the authority |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {r.omega:g} | {r.disturbance_rms:.4g} | {r.noise_rms:.3g} | "
              f"{r.total_rms:.4g} | {r.noise_v_rms:.4g} | {'yes' if r.feasible else 'no'} |"
              for r in rows]
    how = (f"the bandwidth with the smallest predicted total RMS error among those where "
           f"{AUTHORITY_SIGMAS:g} standard deviations of the noise-driven v fit in the "
           f"authority")
    lines.append("")
    lines.append(f"no bandwidth qualifies: the noise alone would saturate the actuators ({how})"
                 if best is None else f"suggested omega_q = {best.omega:g} rad/s: {how}")
    text = "\n".join(lines)
    if args.json:
        print(json.dumps(json_safe(result), allow_nan=False))
    else:
        print(text)
    if out is not None:
        from quadeso.plots import bode_magnitudes, save, tradeoff_figure

        designs = [AxisDesign(omega=None, compensate=False)] + [
            AxisDesign(omega=w, estimated=estimated) for w in args.omega_q]
        save(bode_magnitudes(designs, f"One translational axis, SF on the {args.feedback} "
                                      f"states"), out / "bode.png")
        save(tradeoff_figure(rows, authority, f"SF-ESO bandwidth: {args.noise:g} m noise at "
                                              f"{args.rate:g} Hz, F/m {args.accel:g} m/s^2 in "
                                              f"{args.band[0]:g}-{args.band[1]:g} rad/s",
                             None if best is None else best.omega), out / "tradeoff.png")
        write_json(result, out / "analysis.json")
        atomic_write_text(out / "analysis.md", text + "\n")
        print(f"wrote analysis.md, analysis.json, bode.png, tradeoff.png to {args.out}/")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from quadeso.bench import main_bench

    return main_bench(args.quick, args.dt, args.json)


COMMANDS = {"reproduce": _cmd_reproduce, "simulate": _cmd_simulate, "run": _cmd_run,
            "study": _cmd_study, "summarize": _cmd_summarize,
            "interpretations": _cmd_interpretations, "conditions": _cmd_conditions,
            "compare": _cmd_compare, "analyze": _cmd_analyze, "report": _cmd_report,
            "bench": _cmd_bench}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``quadeso`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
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
