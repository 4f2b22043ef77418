"""``quadeso study``: a study file (sweeps, random draws, seeds) into a Parquet dataset."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from quadeso.cli.common import compute, number

HELP = "run a study file (sweeps, random draws, seeds) into a Parquet dataset"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    p.add_argument("file", type=Path, metavar="FILE", help="study file (TOML)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="dataset folder: one Parquet file per chunk and _study.json (default: "
                        "results/STEM, STEM the file's name without suffix)")
    p.add_argument("--resume", action="store_true",
                   help="run only the chunks missing from DIR (which must hold the same "
                        "study); without it a DIR holding a dataset is refused")
    p.add_argument("--chunk", type=int, default=None, metavar="N",
                   help="scenarios per chunk, one Parquet file each (default: the file's "
                        "study.chunk, else 1024; a resume keeps the folder's)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the chunks on the workers of this Dask distributed scheduler "
                        "(tcp://HOST:PORT; needs the 'cluster' extra); the chunks are written "
                        "here as they finish (default: run here on all cores)")
    p.add_argument("--connect-timeout", type=number("positive"), default=None,
                   metavar="SECONDS",
                   help="how long the scheduler has to answer (default: "
                        "quadeso.study.CONNECT_TIMEOUT, 5 s)")
    p.add_argument("--rerun-bad", action="store_true",
                   help="with --resume, move chunk files that fail verification (damaged, of "
                        "another study) into DIR/_set_aside/ and run their chunks again "
                        "(default: refuse, naming the file)")


def run(args: argparse.Namespace) -> int:
    """Run the study's missing chunks and say what the folder holds."""
    from dataclasses import replace

    from quadeso.errors import ConfigError
    from quadeso.study import default_folder, load_study, run_study

    study = load_study(args.file)
    if args.chunk is not None:
        study = replace(study, chunk=args.chunk)
    folder = args.out if args.out is not None else default_folder(args.file)
    if args.rerun_bad and not args.resume:
        raise ConfigError("--rerun-bad sets aside bad chunks of a resumed study; add --resume")
    done, code, elapsed = compute(None, lambda: run_study(
        study, folder, resume=args.resume, scheduler=args.scheduler,
        **({} if args.connect_timeout is None else {"connect_timeout": args.connect_timeout}),
        bad_chunks="rerun" if args.rerun_bad else "refuse"))
    print(f"{done.scenarios} of {len(study)} scenarios in {len(done.written) + len(done.kept)} "
          f"of {done.n_chunks} chunks ({len(done.written)} run in {elapsed:.1f} s, "
          f"{len(done.kept)} kept); {done.failures} did not reach their final time; dataset "
          f"in {folder}/")
    if code:
        print(f"quadeso study: interrupted; the chunks written are kept: run it again with "
              f"--resume --out {folder}", file=sys.stderr)
    return code
