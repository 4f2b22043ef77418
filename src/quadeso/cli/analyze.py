"""``quadeso analyze``: the linear loop of one translational axis and the ESO's bandwidth."""

from __future__ import annotations

import argparse
import json

from quadeso.cli.common import (
    add_json,
    add_out,
    compute,
    number,
    prepare_out,
    require_figures,
)
from quadeso.errors import ConfigError

HELP = ("linear analysis of one translational axis: disturbance and noise transfer functions, "
        "bandwidth suggestion")


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    p.add_argument("--noise", type=number("non-negative"), default=1e-3, metavar="M",
                   help="position noise, standard deviation [m] (default: %(default)g)")
    p.add_argument("--rate", type=number("positive"), default=100.0, metavar="HZ",
                   help="rate of the position samples [Hz] (default: %(default)g)")
    p.add_argument("--band", type=number("positive"), nargs=2, default=[0.5, 3.0],
                   metavar=("LO", "HI"), help="angular frequencies the disturbance occupies "
                   "[rad/s] (default: 0.5 3, those of (31))")
    p.add_argument("--accel", type=number("non-negative"), default=1.0, metavar="A",
                   help="disturbance force per unit mass, amplitude [m/s^2] (default: "
                        "%(default)g)")
    p.add_argument("--feedback", choices=["true", "estimated"], default="estimated",
                   help="states the SF acts on: the true ones (ideal sensing) or the ESO's "
                        "estimates (measured outputs; default)")
    p.add_argument("--authority", type=number("positive"), default=None, metavar="V",
                   help="largest |v| the actuators give [m/s^4] (default: the reference "
                        "rotors' at hover, g tau_max / I)")
    p.add_argument("--omega-q", type=number("positive"), nargs="+", default=[10.0, 20.0, 70.0],
                   metavar="W", help="ESO bandwidths [rad/s] drawn in the Bode figure "
                   "(default: 10 20 70)")
    add_out(p, "write analysis.md, analysis.json, bode.png and tradeoff.png here (default: "
               "print only)")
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


def run(args: argparse.Namespace) -> int:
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
