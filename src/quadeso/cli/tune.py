"""``quadeso tune``: tune controllers by one rule on training draws, write the fragments."""

from __future__ import annotations

import argparse
import sys

from quadeso.cli.common import add_out, compute, number, prepare_out, require_figures

HELP = "tune controllers' declared parameters on training draws (CMA-ES, one batch a generation)"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    from quadeso.blocks.control import CONTROLLERS
    from quadeso.tuning.objective import Objective

    p.add_argument("--controller", nargs="+", required=True, metavar="NAME",
                   choices=[*CONTROLLERS, "all"],
                   help=f"controllers to tune, or all ({' '.join(CONTROLLERS)})")
    p.add_argument("--cases", nargs="+", default=None, metavar="CASE",
                   help="training cases: hover, circle, with ':realistic', or scenario files "
                        "(default: hover circle)")
    p.add_argument("--draws", type=int, default=None, metavar="N",
                   help="training draws per case (phases, noise seeds, plant mismatch; "
                        "default 4)")
    p.add_argument("--duration", type=number("positive"), default=None, metavar="S",
                   help="duration of every training run [s] (default: each case's, 50)")
    p.add_argument("--metric", default="iae", choices=["iae", "ise", "itae", "rms"],
                   help="metric of the objective, summed over x, y, z (default iae)")
    p.add_argument("--max-saturated", type=number("non-negative"), default=None,
                   metavar="S", help="seconds a rotor may spend at a limit per run before it "
                                     f"costs (default {Objective.max_saturated_s:g})")
    p.add_argument("--max-tilt", type=number("positive"), default=None, metavar="DEG",
                   help="largest tilt from vertical a run may reach before it costs "
                        f"(default {Objective.max_tilt_deg:g} deg)")
    p.add_argument("--max-thrust-rms", type=number("non-negative"), default=None,
                   metavar="F", help="RMS deviation of the thrust from the weight, as a "
                                     "fraction of the weight, a run may reach before it costs "
                                     f"(default {Objective.max_thrust_rms:g})")
    p.add_argument("--min-disk-margin", type=number("non-negative"), default=None,
                   metavar="ALPHA", help="disk margin at the plant input (all channels) a "
                                         "candidate's loop at hover needs before it costs "
                                         f"(default {Objective.min_disk_margin:g}: off)")
    p.add_argument("--generations", type=int, default=None, metavar="N",
                   help="most CMA-ES generations (default 12)")
    p.add_argument("--popsize", type=int, default=None, metavar="N",
                   help="candidates per generation (default: CMA-ES's, 4 + 3 ln d)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="seed of the search's sampling, >= 1 (default 1; the draws have their "
                        "own: --draw-seed)")
    p.add_argument("--draw-seed", type=int, default=None, metavar="N",
                   help="stream of the training draws (default 0)")
    p.add_argument("--resume", action="store_true",
                   help="continue each tuning from its saved state in DIR (NAME.state)")
    p.add_argument("--no-figures", action="store_true", help="skip the convergence figures")
    add_out(p, "write NAME.toml (the tuned fragment), NAME.json, NAME_history.csv, "
               "NAME_convergence.png and NAME.state into DIR (required)")


def run(args: argparse.Namespace) -> int:
    """Tune each controller in turn, writing its files as soon as it is done."""
    from quadeso.blocks.control import CONTROLLERS
    from quadeso.errors import ConfigError
    from quadeso.tuning import Draws, Objective, Search, Training, tune, write_tuning
    from quadeso.tuning.files import fragment
    from quadeso.tuning.space import Space
    from quadeso.watch import ProgressBar

    if args.out is None:
        raise ConfigError("tune needs --out DIR (where the tuned fragments are written)")
    names = list(CONTROLLERS) if "all" in args.controller else list(dict.fromkeys(
        args.controller))
    draws = Draws(**{k: v for k, v in (("n", args.draws), ("seed", args.draw_seed))
                     if v is not None})
    training = Training(**{k: v for k, v in (("cases", tuple(args.cases or ()) or None),
                                             ("duration", args.duration)) if v is not None},
                        draws=draws)
    objective = Objective(**{k: v for k, v in (("metric", args.metric),
                                               ("max_saturated_s", args.max_saturated),
                                               ("max_tilt_deg", args.max_tilt),
                                               ("max_thrust_rms", args.max_thrust_rms),
                                               ("min_disk_margin", args.min_disk_margin))
                             if v is not None})
    search = Search(**{k: v for k, v in (("generations", args.generations),
                                         ("popsize", args.popsize), ("seed", args.seed))
                       if v is not None})
    bases = {}
    for name in names:  # every case checked first; with "all", one that cannot run is named
        try:
            bases[name] = training.bases(name)
        except ConfigError as err:
            if "all" not in args.controller:
                raise
            print(f"{name}: not applicable to these cases: {err}", file=sys.stderr)
            continue
        Space.of(bases[name][0][1])
    names = list(bases)
    figures = not args.no_figures
    if figures:
        require_figures("the convergence figures (skip them with --no-figures)")
    files = [f"{n}{s}" for n in names for s in (".toml", ".json", "_history.csv", ".state")
             + (("_convergence.png",) if figures else ())]
    out = prepare_out(args.out, files)
    code = 0
    for name in names:
        bar = ProgressBar(search.generations, f"tune {name}", "generation")
        try:
            result, code, _ = compute(out, lambda name=name, bar=bar: tune(
                name, training, objective, search, state=out / f"{name}.state",
                resume=args.resume, on_generation=lambda g: (bar.update_to(g.number),
                                                             bar.note(f"best {g.best:.4g}"))))
        finally:
            bar.close()
        paths = write_tuning(result, out.path, figure=figures,
                             shown=str(args.out))
        tuned = fragment(result)
        print(f"{name}: cost {result.cost:.5g} (defaults {result.start_cost:.5g}) after "
              f"{len(result.history)} generations, {result.runs} runs in "
              f"{result.seconds:.1f} s ({result.runs_per_second:.1f} runs/s); "
              f"{', '.join(f'{k} = {v:.4g}' for k, v in result.values.items())}; wrote "
              f"{', '.join(p.name for p in paths)}")
        if not tuned:
            print(f"{name}: the defaults were not improved on", file=sys.stderr)
        if code:
            print(f"quadeso tune: interrupted; continue with --resume --out {args.out}",
                  file=sys.stderr)
            return code
    return code
