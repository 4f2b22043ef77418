"""quadeso: simulate disturbance-rejection control of a quadrotor.

Reproduce the paper's Tables I and II and Figures 2 and 3 (``quadeso reproduce``), run one
experiment with any controller and option (``quadeso simulate``), one scenario file
(``quadeso run``) or a study of many (``quadeso study``, ``quadeso summarize``; how each
controller holds up on random vehicles: ``quadeso uncertainty``), compare every
reading of the paper's open choices (``quadeso interpretations``), the controllers under ideal
and realistic conditions (``quadeso conditions``, ``quadeso compare``), analyse the linear loop
and choose the ESO's bandwidth, or measure the stability margins of any controller's loop
(``quadeso analyze``), estimate the external force on a real flight from its PX4 log
(``quadeso replay``), identify the vehicle's thrust scale, motor lag and drag from a flight
(``quadeso identify``), export the sampled controller as embedded C and check it in the
loop (``quadeso export``), gather results in one HTML page
(``quadeso report``) or time quadeso against scipy and python-control (``quadeso bench``).
``quadeso COMMAND --help`` lists each command's options and their defaults.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from quadeso.cli.common import EXIT_BROKEN_PIPE, EXIT_INTERRUPTED, EXIT_USAGE, Parser
from quadeso.errors import QuadesoError

COMMANDS = ("reproduce", "simulate", "run", "study", "summarize", "uncertainty",
            "interpretations", "conditions", "compare", "tune", "report", "analyze", "replay",
            "identify", "export", "bench")
"""Every command, in the order of ``quadeso --help``; ``quadeso.cli.NAME`` implements it with
``HELP``, ``add(parser)`` and ``run(args) -> exit code``."""


def _command(name: str):
    return importlib.import_module(f"quadeso.cli.{name}")


def build_parser() -> argparse.ArgumentParser:
    """The ``quadeso`` argument parser."""
    from quadeso import __version__

    parser = Parser(prog="quadeso", description=__doc__.replace("``", "'"),
                    formatter_class=argparse.RawDescriptionHelpFormatter,
                    epilog="exit codes: 0 done, 2 refused input, 3 a run failed (singular, "
                           "flipped or diverged), 130 interrupted (what finished is kept)")
    parser.add_argument("--version", action="version", version=f"quadeso {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name in COMMANDS:
        module = _command(name)
        module.add(sub.add_parser(name, help=module.HELP))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``quadeso`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        return _command(args.command).run(args)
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
