"""``quadeso summarize``: statistics and figures of a study's dataset."""

from __future__ import annotations

import argparse
from pathlib import Path

from quadeso.cli.common import add_out, prepare_out, require_figures

HELP = "statistics and figures of a study's dataset"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    p.add_argument("dataset", type=Path, metavar="DIR", help="dataset folder of 'quadeso study'")
    p.add_argument("--by", nargs="+", default=None, metavar="KEY",
                   help="keys to group by (default: every varied key but the seeds and the "
                        "random draws, and the controller's label if it varies)")
    p.add_argument("--metric", nargs="+", default=None, metavar="NAME",
                   help="metric columns to summarize (default: iae_x iae_y iae_z iae_psi; "
                        "the first is the one drawn)")
    add_out(p, "write summary.md, summary.json and the figures here (default: print only)")
    p.add_argument("--no-figures", action="store_true", help="with --out, skip the figures")
    p.add_argument("--partial", action="store_true",
                   help="summarize the chunks present in an interrupted study's folder")


def run(args: argparse.Namespace) -> int:
    """Print the summary table; with ``--out`` write it and the figures."""
    from quadeso.export import write_json
    from quadeso.output import atomic_write_text
    from quadeso.summary import DEFAULT_METRICS, format_summary, load_dataset, summarize

    data = load_dataset(args.dataset, complete=not args.partial)
    metrics = args.metric or list(DEFAULT_METRICS)
    rows = summarize(data, args.by, metrics)
    figures = args.out is not None and not args.no_figures
    if figures:
        require_figures("drawing the figures (skip them with --no-figures)")
    names = ["summary.md", "summary.json"]
    if figures:
        from quadeso.study_plots import FIGURES

        names += FIGURES
    out = prepare_out(args.out, names)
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
