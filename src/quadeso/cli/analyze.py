"""``quadeso analyze``: the linear loop of one translational axis, or any controller's margins.

Without ``--controller`` (or ``--scenario``) it is the one-axis linear analysis of SF and
SF-ESO: the disturbance and noise transfer functions and the ESO bandwidth they suggest.
With ``--controller NAME`` (any registered controller, in the hover experiment) or
``--scenario FILE`` it measures the stability margins of that loop linearized at hover
(:mod:`quadeso.margin_analysis`), at the plant input and at the measurement.  The options of
one analysis are refused in the other.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from quadeso.blocks.control import CONTROLLERS
from quadeso.blocks.control.dfl import Feedback
from quadeso.cli.common import (
    add_json,
    add_out,
    compute,
    number,
    optional_figures,
    prepare_out,
    require_figures,
    warm_core,
)
from quadeso.cli.options import add_scenario_options, scenario_namespace, scenario_of
from quadeso.errors import ConfigError

if TYPE_CHECKING:
    from quadeso.scenario import Scenario

HELP = ("linear analysis of one translational axis (disturbance and noise transfer "
        "functions, bandwidth suggestion), or with --controller the stability margins of any "
        "controller's loop at hover")

LINEAR_DEFAULTS = {"noise": 1e-3, "rate": 100.0, "band": [0.5, 3.0], "accel": 1.0,
                   "feedback": "estimated", "omega_q": [10.0, 20.0, 70.0]}
"""Defaults of the one-axis linear analysis (its options are None when not given)."""

LINEAR_OPTIONS = {"noise": "--noise", "rate": "--rate", "band": "--band", "accel": "--accel",
                  "authority": "--authority"}
"""Options of the one-axis linear analysis alone."""

SCENARIO_OPTIONS = {"reading": "--reading", "conditions": "--conditions",
                    "execution": "--execution", "control_rate": "--control-rate",
                    "measurement_delay": "--measurement-delay", "plant": "--plant",
                    "eso_discretization": "--eso-discretization"}
"""Scenario options (:func:`quadeso.cli.options.add_scenario_options`) of the margins.  The
others change nothing in the loop at its still hover (disturbances, sensors, seeds,
duration, initial state: :func:`quadeso.linearize.still_hover`)."""

SHARED_SCENARIO_OPTIONS = {"omega_q": "--omega-q", "feedback": "--feedback"}
"""Options of both analyses that set the scenario of the margins."""


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    g = p.add_argument_group("one translational axis (without --controller)")
    g.add_argument("--noise", type=number("non-negative"), default=None, metavar="M",
                   help="position noise, standard deviation [m] (default: 0.001)")
    g.add_argument("--rate", type=number("positive"), default=None, metavar="HZ",
                   help="rate of the position samples [Hz] (default: 100)")
    g.add_argument("--band", type=number("positive"), nargs=2, default=None,
                   metavar=("LO", "HI"), help="angular frequencies the disturbance occupies "
                   "[rad/s] (default: 0.5 3, those of (31))")
    g.add_argument("--accel", type=number("non-negative"), default=None, metavar="A",
                   help="disturbance force per unit mass, amplitude [m/s^2] (default: 1)")
    g.add_argument("--authority", type=number("positive"), default=None, metavar="V",
                   help="largest |v| the actuators give [m/s^4] (default: the reference "
                        "rotors' at hover, g tau_max / I)")
    m = p.add_argument_group("margins of a controller's loop at hover (--controller or "
                             "--scenario)")
    m.add_argument("--controller", choices=list(CONTROLLERS), default=None,
                   help="measure the stability margins of this controller's loop in the hover "
                        "experiment, linearized at hover (the controllers: quadeso simulate "
                        "--help)")
    m.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                   help="measure the margins of the loop of this scenario file (or of the "
                        "scenario a CSV or JSON result of quadeso carries) at hover")
    add_scenario_options(m, SCENARIO_OPTIONS)
    b = p.add_argument_group("both analyses")
    b.add_argument("--feedback", choices=[e.value for e in Feedback], default=None,
                   help="states the SF acts on: the true ones (ideal sensing) or the ESO's "
                        "estimates (measured outputs; default); with --controller, of a "
                        "feedback linearization (sf, sf-eso, ...): true, nominal or "
                        "estimated (default: from --reading)")
    b.add_argument("--omega-q", type=number("positive"), nargs="+", default=None,
                   metavar="W", help="ESO bandwidths [rad/s] drawn in the Bode figure "
                   "(default: 10 20 70); with --controller the one bandwidth of the "
                   "translational ESO (the LDO's lambda with sf-ldo)")
    add_out(p, "write analysis.md, analysis.json, bode.png and tradeoff.png here; with "
               "--controller margins.md, margins.json, margins.csv and the Bode and Nyquist "
               "figures bode_input.png, nyquist_input.png, bode_output.png, "
               "nyquist_output.png (default: print only)")
    add_json(p, "the results")


MAX_BAND_RATIO = 1e6
"""Widest disturbance band, hi / lo: the search for the worst frequency of the band
(:func:`quadeso.linear.peak_gain`, a grid refined around its maxima) is tested to find the
peak within 1e-6 up to 6 decades."""

MAX_BODE_OMEGA = 1e5
"""Largest ``--omega-q`` [rad/s]: with the ESO's gains up to omega^5, the double-precision
frequency response of the loop is off by 2e-6 (relative) at 1e5 rad/s and by 100 % at 1e6."""


def _check_inputs(args: argparse.Namespace, estimated: bool) -> list:
    """ConfigError for a band or bandwidths the linear model cannot evaluate; the designs."""
    from quadeso.linear import AxisDesign, axis_matrices

    lo, hi = args.band  # lo > hi: quadeso.linear.tradeoff refuses it
    if hi / lo > MAX_BAND_RATIO:
        raise ConfigError(f"--band {lo:g} {hi:g} spans more than {MAX_BAND_RATIO:g} (HI/LO = "
                          f"{hi / lo:.3g}): the search for the worst frequency is tested up to "
                          f"6 decades; give the band the disturbance occupies")
    too_fast = [w for w in args.omega_q if w > MAX_BODE_OMEGA]
    if too_fast:
        raise ConfigError(f"--omega-q {' '.join(f'{w:g}' for w in too_fast)}: above "
                          f"{MAX_BODE_OMEGA:g} rad/s the ESO's gains (up to omega^5) make the "
                          f"loop's frequency response unreliable in double precision (100 % off "
                          f"at 1e6 rad/s)")
    designs = [AxisDesign(omega=None, compensate=False)] + [
        AxisDesign(omega=w, estimated=estimated) for w in args.omega_q]
    for design in designs:
        axis_matrices(design)  # the ESO's gains of each bandwidth (a ConfigError if they overflow)
    return designs


def _option(args: argparse.Namespace, name: str) -> str:
    """The option of an input of :func:`quadeso.linear.tradeoff` as given, e.g. --band 1 3."""
    value = getattr(args, name)
    shown = " ".join(f"{v:g}" for v in value) if isinstance(value, list) else f"{value:g}"
    return f"--{name} {shown}"


def _given(args: argparse.Namespace, options: dict[str, str]) -> list[str]:
    """The flags of ``options`` set to something other than their defaults."""
    defaults = vars(scenario_namespace(argparse.Namespace()))
    return [flag for dest, flag in options.items()
            if getattr(args, dest) is not None and getattr(args, dest) != defaults.get(dest)]


def _refuse(flags: list[str], why: str) -> None:
    """ConfigError naming ``flags`` when there are any; ``{them}`` in ``why``: it or them."""
    if flags:
        raise ConfigError(f"{', '.join(flags)}: " + why.format(
            them="it" if len(flags) == 1 else "them"))


def run(args: argparse.Namespace) -> int:
    """The one-axis linear analysis, or with ``--controller`` / ``--scenario`` the margins."""
    if args.controller is not None or args.scenario is not None:
        return run_margins(args)
    _refuse(_given(args, SCENARIO_OPTIONS),
            "for the margins of a controller's loop; add --controller NAME (or --scenario "
            "FILE), or drop {them}")
    if args.feedback == Feedback.NOMINAL.value:
        raise ConfigError("--feedback nominal: the one-axis analysis has SF on the true "
                          "states or on the ESO's estimates (nominal is for --controller)")
    for key, value in LINEAR_DEFAULTS.items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    return run_linear(args)


def margins_scenario(args: argparse.Namespace) -> Scenario:
    """The scenario whose margins the options ask for (the hover experiment of a controller).

    Options of the one-axis analysis, and scenario options beside a scenario file (which sets
    the scenario), are refused naming them.
    """
    _refuse(_given(args, LINEAR_OPTIONS),
            "for the one-axis linear analysis, which --controller and --scenario replace "
            "by the margins of the loop; drop {them}")
    if args.scenario is not None:
        from quadeso.scenario_file import embedded_scenario

        if args.controller is not None:
            raise ConfigError(f"--controller {args.controller} and --scenario "
                              f"{args.scenario}: give one of them (the file names its "
                              f"controller)")
        _refuse(_given(args, {**SCENARIO_OPTIONS, **SHARED_SCENARIO_OPTIONS}),
                f"the scenario file {args.scenario} sets the scenario; drop {{them}} (or "
                f"give --controller NAME with {{them}})")
        return embedded_scenario(args.scenario)
    omega_q = args.omega_q
    if omega_q is not None and len(omega_q) != 1:
        raise ConfigError(f"--omega-q {' '.join(f'{w:g}' for w in omega_q)}: with "
                          f"--controller, give the one bandwidth of the observer")
    ns = scenario_namespace(args, omega_q=None if omega_q is None else omega_q[0])
    return scenario_of(ns, "hover", args.controller)


def run_margins(args: argparse.Namespace) -> int:
    """Print the margins of the loop; with ``--out`` write them and the figures.

    Every option is checked and the output folder prepared before the loop is linearized; a
    trim that fails or an unstable loop is a one-line error (the folder created for it is
    removed).  Without matplotlib the figures are skipped, saying so on stderr.  With
    ``--json`` the JSON line is the last line of stdout.
    """
    from quadeso.export import json_safe
    from quadeso.linearize import still_hover
    from quadeso.margin_analysis import (
        MARGIN_CSV,
        MARGIN_FIGURES,
        MARGIN_JSON,
        MARGIN_TABLE,
        analyze_margins,
        margins_text,
        write_margins,
    )

    scenario = margins_scenario(args)
    figures = optional_figures("analyze", args.out is not None, "the figures need")
    names = [MARGIN_TABLE, MARGIN_JSON, MARGIN_CSV] + (list(MARGIN_FIGURES) if figures else [])
    out = prepare_out(args.out, names)
    compute(out, lambda: warm_core([still_hover(scenario)]), keep_partial=False)
    analysis, _, _ = compute(out, lambda: analyze_margins(scenario), keep_partial=False)
    print(margins_text(analysis))
    if out is not None:
        def write() -> list:
            paths = write_margins(analysis, out.path)
            if figures:
                from quadeso.margin_plots import margin_figures

                paths += margin_figures(analysis, out.path)
            return paths

        paths, _, _ = compute(out, write, keep_partial=False)
        print(f"wrote {', '.join(p.name for p in paths)} to {args.out}/")
    if args.json:  # last, so that a reader of the last line of stdout gets the JSON
        print(json.dumps(json_safe(analysis.record()), allow_nan=False))
    return 0


def run_linear(args: argparse.Namespace) -> int:
    """Print the bandwidth trade-off; with ``--out`` write it and the figures.

    Every input is checked and every number computed before anything is printed or the
    output folder is created.  With ``--json`` the JSON line is the last line of stdout.
    """
    from dataclasses import asdict

    import numpy as np

    from quadeso.export import json_safe, write_json
    from quadeso.linear import (
        AUTHORITY_SIGMAS,
        TradeoffOverflowError,
        rotor_authority,
        suggest,
        tradeoff,
    )
    from quadeso.output import atomic_write_text

    if args.out is not None:
        require_figures("--out (it writes the Bode and trade-off figures)")
    estimated = args.feedback == "estimated"
    designs = _check_inputs(args, estimated)
    authority = rotor_authority() if args.authority is None else args.authority
    try:  # tradeoff refuses a quantity that is not finite, naming the inputs it grows with
        rows = tradeoff(args.noise, args.rate, tuple(args.band), args.accel,
                        estimated=estimated, authority=authority)
    except TradeoffOverflowError as err:  # reworded with the options
        raise ConfigError(err.describe(lambda name: _option(args, name))) from None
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
    # The folder is created only now, when nothing is left to refuse.
    out = prepare_out(args.out, ["analysis.md", "analysis.json", "bode.png", "tradeoff.png"])
    if not args.json:
        print(text)
    if out is not None:
        from quadeso.plots import bode_magnitudes, save, tradeoff_figure

        def write() -> None:
            save(bode_magnitudes(designs, f"One translational axis, SF on the {args.feedback} "
                                          f"states"), out / "bode.png")
            save(tradeoff_figure(rows, authority, f"SF-ESO bandwidth: {args.noise:g} m noise at "
                                                  f"{args.rate:g} Hz, F/m {args.accel:g} m/s^2 in "
                                                  f"{args.band[0]:g}-{args.band[1]:g} rad/s",
                                 None if best is None else best.omega), out / "tradeoff.png")
            write_json(result, out / "analysis.json")
            atomic_write_text(out / "analysis.md", text + "\n")

        with np.errstate(all="ignore"):  # matplotlib's overflows near huge axis limits
            compute(out, write, keep_partial=False)
        print(f"wrote analysis.md, analysis.json, bode.png, tradeoff.png to {args.out}/")
    if args.json:  # last, so that a reader of the last line of stdout gets the JSON
        print(json.dumps(json_safe(result), allow_nan=False))
    return 0
