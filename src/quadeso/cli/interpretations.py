"""``quadeso interpretations``: how close every reading of the paper's open choices gets."""

from __future__ import annotations

import argparse
import sys

from quadeso.cli.common import add_out, compute, number, prepare_out
from quadeso.scenario import DEFAULT_DT

HELP = "how close every reading of the paper's open choices gets"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    p.add_argument("--dt", type=number("positive"), default=DEFAULT_DT, metavar="S",
                   help="RK4 step [s] of every run (default: %(default)g)")
    add_out(p, "write interpretations.md and interpretations.json here (default: print only)")


def run(args: argparse.Namespace) -> int:
    """Run every reading, print the table, write it with ``--out``."""
    from quadeso.export import write_json
    from quadeso.output import atomic_write_text
    from quadeso.reproduce import (
        INTERPRETATION_ROWS,
        format_interpretation_markdown,
        interpretation_table,
    )
    from quadeso.watch import ProgressBar

    out = prepare_out(args.out, ["interpretations.md", "interpretations.json"])
    bar = ProgressBar(INTERPRETATION_ROWS, "interpretations", "reading")
    done = [0]

    def advance(_: str) -> None:
        done[0] += 1
        bar.update_to(done[0])

    try:
        rows, code, _ = compute(out, lambda: interpretation_table(progress=advance,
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
