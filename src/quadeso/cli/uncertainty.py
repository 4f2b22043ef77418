"""``quadeso uncertainty``: each controller's probability of flying and IAE over random vehicles."""

from __future__ import annotations

import argparse

from quadeso.cli.common import add_out, prepare_out, require_figures

HELP = ("probability of flying and IAE of each controller on the random vehicles of "
        "uncertainty studies (one dataset per flight condition)")


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    p.add_argument("datasets", nargs="+", metavar="[NAME=]DIR",
                   help="dataset folders of 'quadeso study' (studies/uncertainty_*.toml), one "
                        "per flight condition; NAME names the condition (default: ideal or "
                        "realistic when the study's base has those conditions, else the "
                        "folder's name)")
    p.add_argument("--interval", choices=("wilson", "exact"), default="wilson",
                   help="interval of the probability of flying: Wilson's score interval or "
                        "the exact Clopper-Pearson one (default: %(default)s)")
    p.add_argument("--confidence", type=float, default=0.95, metavar="LEVEL",
                   help="confidence level of the interval, in (0, 1) (default: %(default)s)")
    add_out(p, "write uncertainty.md, uncertainty.json and one figure per controller "
               "(uncertainty_CONTROLLER.png) here (default: print only)")
    p.add_argument("--no-figures", action="store_true", help="with --out, skip the figures")
    p.add_argument("--partial", action="store_true",
                   help="summarize the chunks present in an interrupted study's folder")


def run(args: argparse.Namespace) -> int:
    """Print the table; with ``--out`` write it, its data and the figures."""
    from quadeso import __version__
    from quadeso.blocks.control import CONTROLLERS
    from quadeso.export import write_json
    from quadeso.output import atomic_write_text
    from quadeso.uncertainty import (
        figure_name,
        flight_probability,
        format_uncertainty,
        load_conditions,
        paired,
        uncertainty_rows,
    )

    flight_probability(1, 1, args.confidence, args.interval)  # refuse a bad level first
    figures = args.out is not None and not args.no_figures
    if figures:
        require_figures("drawing the figures (skip them with --no-figures)")
    names = ["uncertainty.md", "uncertainty.json"]
    if figures:
        names += [figure_name(c) for c in CONTROLLERS]
    out = prepare_out(args.out, names)
    datasets = load_conditions(args.datasets, complete=not args.partial)
    rows = uncertainty_rows(datasets, args.confidence, args.interval)
    draws = []
    for name, data in datasets.items():
        n = sorted({r.n for r in rows if r.conditions == name and r.n})
        same = "the same for every controller" if paired(data) else "NOT the same for every " \
            "controller (an interrupted study?)"
        draws.append(f"{name}: {data.folder}, {'/'.join(map(str, n)) or 'no'} runs per "
                     f"controller, draws {same}")
    text = format_uncertainty(rows) + "\n\n" + "\n".join(draws)
    print(text)
    if out is not None:
        paths = [atomic_write_text(out / "uncertainty.md", text + "\n"),
                 write_json({"quadeso_version": __version__,
                             "datasets": {name: {"folder": str(d.folder),
                                                 "quadeso_version":
                                                     d.manifest["quadeso_version"],
                                                 "base_scenario": d.manifest["base_scenario"],
                                                 "study": d.manifest["study"]}
                                          for name, d in datasets.items()},
                             "rows": [r.to_dict() for r in rows]},
                            out / "uncertainty.json")]
        if figures:
            from quadeso.uncertainty import uncertainty_figures

            paths += uncertainty_figures(rows, out)
        print(f"wrote {', '.join(p.name for p in paths)} to {args.out}/")
    return 0
