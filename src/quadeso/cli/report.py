"""``quadeso report``: one self-contained HTML page of result folders."""

from __future__ import annotations

import argparse
from pathlib import Path

from quadeso.errors import ConfigError

HELP = "one self-contained HTML page of result folders"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    p.add_argument("folders", nargs="+", type=Path, metavar="DIR",
                   help="folders written by a command's --out (reproduce, compare, analyze, "
                        "interpretations, summarize, simulate)")
    p.add_argument("--out", type=Path, default=Path("report.html"), metavar="FILE",
                   help="the HTML file to write (default: %(default)s)")
    p.add_argument("--title", default="quadeso report", help="page title (default: "
                   "%(default)s)")


def run(args: argparse.Namespace) -> int:
    """Build the page and write it."""
    from quadeso.output import atomic_write_text
    from quadeso.report import build_report

    if args.out.is_dir():
        raise ConfigError(f"--out {args.out}: is a folder; give the HTML file to write")
    page = build_report(args.folders, args.title)
    atomic_write_text(args.out, page)
    print(f"wrote {args.out} ({len(page) / 1e6:.1f} MB, figures embedded)")
    return 0
