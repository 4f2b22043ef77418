"""``quadeso replay``: the offline estimate of the external force on a flight from its PX4 log."""

from __future__ import annotations

import argparse
from pathlib import Path

from quadeso.cli.common import (
    add_out,
    compute,
    number,
    optional_figures,
    prepare_out,
    read_flight,
)

HELP = ("estimate the external force per unit mass on x, y, z over a real flight from its "
        "PX4 log (ULog), with an ESO or LDO, and how well the model explains the data")

FILES = ["replay.csv", "replay.json"]
FIGURE = "replay.png"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    from quadeso.logs.replay import DEFAULT_OMEGA, ESTIMATORS, GRAVITY

    p.add_argument("log", type=Path, metavar="LOG.ulg", help="PX4 flight log (ULog), or a flight "
                   "saved by quadeso.logs.store.save_flight (.npz)")
    p.add_argument("--estimator", choices=ESTIMATORS, default="eso",
                   help="third-order ESO on the position, or the LDO on the logged velocity "
                        "(default: %(default)s)")
    p.add_argument("--omega-q", type=number("positive"), default=DEFAULT_OMEGA, metavar="W",
                   help="observer bandwidth [rad/s]: every pole of the ESO at -W, or the "
                        "LDO's lambda (default: %(default)s)")
    p.add_argument("--rate", type=number("positive"), default=None, metavar="HZ",
                   help="rate of the uniform grid the log is resampled to (default: that of "
                        "vehicle_local_position, rounded)")
    p.add_argument("--hover-thrust", type=number("positive"), default=None, metavar="T",
                   help="normalized thrust at 1 g (default: estimated from the hover phase, "
                        "or the whole flight)")
    p.add_argument("--mass", type=number("positive"), default=None, metavar="KG",
                   help="vehicle mass, for a log whose thrust is in N (PX4 logs a normalized "
                        "thrust: use --hover-thrust)")
    p.add_argument("--gravity", type=number("positive"), default=GRAVITY, metavar="G",
                   help="gravity [m/s^2] (default: %(default)s)")
    add_out(p, "write replay.csv, replay.json and replay.png here (default: print only)")
    p.add_argument("--no-figures", action="store_true", help="with --out, skip replay.png")


def run(args: argparse.Namespace) -> int:
    """Print the topics, the grid, the gaps, the thrust scale and the statistics; write files."""
    from quadeso.export import write_json
    from quadeso.logs.replay import replay, replay_figure, replay_text, write_replay_csv

    figures = optional_figures("replay", args.out is not None and not args.no_figures,
                               f"{FIGURE} needs")
    out = prepare_out(args.out, FILES + ([FIGURE] if figures else []))

    def work():
        log = read_flight("replay", args.log, args.rate)
        return replay(log, args.estimator, omega=args.omega_q, mass=args.mass,
                      hover_thrust=args.hover_thrust, gravity=args.gravity)

    result, _, _ = compute(out, work, keep_partial=False)
    print(replay_text(result))
    if out is not None:
        def write() -> list:
            paths = [write_replay_csv(result, out / "replay.csv"),
                     write_json(result.summary(), out / "replay.json")]
            if figures:
                paths.append(replay_figure(result, out / FIGURE))
            return paths

        paths, _, _ = compute(out, write, keep_partial=False)
        print(f"wrote {', '.join(p.name for p in paths)} to {args.out}/")
    return 0
