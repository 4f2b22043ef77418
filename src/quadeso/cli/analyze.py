"""``quadeso analyze``: the linear loop of one translational axis and the ESO's bandwidth."""

from __future__ import annotations

import argparse
import json

from quadeso.cli.common import add_json, add_out, number, prepare_out, require_figures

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


def run(args: argparse.Namespace) -> int:
    """Print the bandwidth trade-off; with ``--out`` write it and the figures."""
    from dataclasses import asdict

    from quadeso.export import json_safe, write_json
    from quadeso.linear import AUTHORITY_SIGMAS, AxisDesign, rotor_authority, suggest, tradeoff
    from quadeso.output import atomic_write_text

    if args.out is not None:
        require_figures("--out (it writes the Bode and trade-off figures)")
    out = prepare_out(args.out, ["analysis.md", "analysis.json", "bode.png", "tradeoff.png"])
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
