"""``quadeso conditions``: SF, SF-ESO and PID on both experiments, ideal and realistic."""

from __future__ import annotations

import argparse
import json

from quadeso.cli.common import add_json, compute, number
from quadeso.conditions import COMPARED_BANDWIDTHS
from quadeso.scenario import PlantModel

HELP = "SF, SF-ESO and PID on both experiments, ideal and realistic"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    p.add_argument("--plant", choices=[m.value for m in PlantModel], default=None,
                   help="plant model of every run (default: paper)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="seed of sensor noise and turbulence (default 0)")
    p.add_argument("--omega-q", type=number("positive"), nargs="+", default=None,
                   metavar="W", help="ESO bandwidths [rad/s] to run each ESO-based controller "
                   f"at (default: {' '.join(f'{w:g}' for w in COMPARED_BANDWIDTHS)})")
    add_json(p, "the rows")


def run(args: argparse.Namespace) -> int:
    """Run the comparison and the ESO start-up remedies, print both."""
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
    from quadeso.watch import ProgressBar

    overrides: dict = {}
    if args.plant is not None:
        overrides["plant_model"] = PlantModel(args.plant)
    if args.seed is not None:
        overrides["seed"] = args.seed
    omegas = COMPARED_BANDWIDTHS if args.omega_q is None else tuple(args.omega_q)
    runs = plan_conditions(omega_q=omegas, **overrides)  # refuses bad options before any run
    bar = ProgressBar(len(runs), "conditions", "run")

    def work() -> tuple[list[dict], list[dict], list[dict]]:
        rows = compare_conditions(runs, on_row=lambda _: bar.advance())
        starts = (startup_remedies(**overrides),
                  startup_remedies(initial=InitialCondition(position=OFFSET_START), **overrides))
        return rows, *starts

    try:
        (rows, paper_start, offset_start), _, elapsed = compute(None, work, keep_partial=False)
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
