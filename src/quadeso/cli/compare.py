"""``quadeso compare``: every controller on the same cases, ranked per metric."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from quadeso.blocks.control import CONTROLLERS
from quadeso.cli.common import (
    add_json,
    add_out,
    compute,
    number,
    prepare_out,
    require_figures,
    warm_core,
)

HELP = "every controller on the same cases, ranked per metric"


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    p.add_argument("--controllers", nargs="+", choices=list(CONTROLLERS), default=None,
                   metavar="NAME", help=f"controllers to compare (default: all: "
                   f"{' '.join(CONTROLLERS)})")
    p.add_argument("--cases", nargs="+", default=None, metavar="CASE",
                   help="experiments, optionally with ':realistic', or scenario files (.toml) "
                        "whose controller is swapped (default: hover circle hover:realistic "
                        "circle:realistic)")
    p.add_argument("--metric", nargs="+", default=None, metavar="NAME",
                   help="metrics to show, the first ranks: iae ise itae rms max_abs (sums over "
                        "x, y, z), thrust_effort torque_effort saturated_s (default: all, "
                        "ranked by iae)")
    p.add_argument("--omega-q", type=number("positive"), default=None, metavar="W",
                   help="observer bandwidth [rad/s] of every controller that runs one: the "
                        "ESO's omega_q, the LDO's lambda (default: each case's, the paper's 70)")
    p.add_argument("--tuned", type=Path, default=None, metavar="DIR",
                   help="judge the tuned controllers of DIR (the NAME.toml fragments of "
                        "'quadeso tune') on held-out draws of their training cases (or "
                        "--cases): mean and 95 %% interval of the tuning's objective, paired "
                        "tests between neighbours; controllers without a fragment run their "
                        "defaults")
    p.add_argument("--held-out", type=int, default=None, metavar="N",
                   help="with --tuned: held-out draws per case and controller (default 32)")
    p.add_argument("--duration", type=number("positive"), default=None, metavar="S",
                   help="with --tuned: duration of every run [s] (default: each case's)")
    add_out(p, "write compare.md, compare.csv, compare.json and one figure per case with the "
               "responses overlaid (default: print only)")
    add_json(p, "the rows")


def run(args: argparse.Namespace) -> int:
    """Plan every (case, controller), run them, print the ranking, write it with ``--out``.

    Every input is checked (metrics, cases, controllers, bandwidth, every scenario) before
    the output folder is created and before the first run.  With ``--json`` the JSON line is
    the last line of stdout.
    """
    from quadeso.compare import (
        BUILTIN_CASES,
        EXTRA_METRICS,
        RANKED_METRICS,
        cases_of,
        check_metrics,
        flat_rows,
        format_ranking,
        plan,
        run_comparison,
    )
    from quadeso.export import json_safe, write_json
    from quadeso.output import atomic_write_text
    from quadeso.watch import ProgressBar

    if args.tuned is not None:
        return _judge(args)
    if args.held_out is not None or args.duration is not None:
        from quadeso.errors import ConfigError

        raise ConfigError("--held-out and --duration judge tuned controllers: add --tuned DIR")
    metrics = args.metric or list(RANKED_METRICS + EXTRA_METRICS)
    check_metrics(metrics)
    controllers = args.controllers or list(CONTROLLERS)
    cases = cases_of(args.cases or BUILTIN_CASES, args.omega_q)
    if args.out is not None:
        require_figures("--out (it writes the overlaid responses)")
    # Every scenario is built and checked before the first run; with the default (every
    # controller), one that cannot run a case is listed with its reason instead.
    planned = plan(controllers, cases, skip_refused=not args.controllers)
    # The folder is created only now, when nothing is left to refuse.
    out = prepare_out(args.out, ["compare.md", "compare.csv", "compare.json"]
                      + [f"{c.name.replace(':', '_')}_time.png" for c in cases])
    scenarios = [p.scenario for p in planned if p.scenario is not None]
    compute(out, lambda: warm_core(scenarios), keep_partial=False)
    bar = ProgressBar(len(scenarios), "compare", "run")
    results: dict[str, dict] = {}

    def keep(case: str, controller: str, result) -> None:
        if out is not None:
            results.setdefault(case, {})[controller] = result

    try:
        rows, code, elapsed = compute(out, lambda: run_comparison(
            planned, lambda _: bar.advance(), keep))
    finally:
        bar.close()
    text = format_ranking(rows, metrics)
    if not args.json:
        print(text)
        print(f"\n{len(rows)} runs in {elapsed:.1f} s")
    if out is not None:
        import csv
        import io

        from quadeso.plots import ZOOM_SECONDS, save, time_response

        header, table = flat_rows(rows)
        buf = io.StringIO()
        writer = csv.writer(buf)
        writer.writerow(header)
        writer.writerows(table)
        atomic_write_text(out / "compare.csv", buf.getvalue())
        atomic_write_text(out / "compare.md", text + "\n")
        write_json({"rows": rows}, out / "compare.json")
        for case, by in results.items():
            good = {r.label: r for r in by.values() if r.ok}
            if good:
                save(time_response(good, f"{case}: every controller that finished",
                                   zoom=ZOOM_SECONDS), out / f"{case.replace(':', '_')}_time.png")
        print(f"wrote compare.md, compare.csv, compare.json and the figures to {args.out}/")
    if args.json:  # last, so that a reader of the last line of stdout gets the JSON
        print(json.dumps(json_safe({"rows": rows}), allow_nan=False))
    return code


def _judge(args: argparse.Namespace) -> int:
    """``compare --tuned DIR``: every controller on held-out draws, ranked with intervals."""
    from dataclasses import replace

    from quadeso.compare import BUILTIN_CASES
    from quadeso.errors import ConfigError
    from quadeso.export import json_safe, write_json
    from quadeso.output import atomic_write_text
    from quadeso.tuning import format_judgement, judge, load_fragments
    from quadeso.tuning.judge import DEFAULT_HELD_OUT, trained_cases

    if args.metric is not None or args.omega_q is not None:
        raise ConfigError("--tuned judges by the tuning's objective; --metric and --omega-q "
                          "do not apply (the fragments hold each observer's bandwidth)")
    fragments = load_fragments(args.tuned)
    controllers = args.controllers or list(CONTROLLERS)
    fragments = {k: v for k, v in fragments.items() if k in controllers}
    draws = DEFAULT_HELD_OUT if args.held_out is None else replace(DEFAULT_HELD_OUT,
                                                                   n=args.held_out)
    cases = args.cases or trained_cases(args.tuned, fragments) or list(BUILTIN_CASES)
    out = prepare_out(args.out, ["judge.md", "judge.json"])
    rows, code, elapsed = compute(out, lambda: judge(controllers, cases, fragments, draws,
                                                     duration=args.duration,
                                                     skip_refused=not args.controllers))
    text = format_judgement(rows)
    if not args.json:
        print(text)
        runs = sum(1 for r in rows if r["rank"] is not None) * draws.n
        print(f"\n{runs} held-out runs in {elapsed:.1f} s")
    if out is not None:
        atomic_write_text(out / "judge.md", text + "\n")
        write_json({"tuned": str(args.tuned), "held_out": vars(draws), "rows": rows},
                   out / "judge.json")
        print(f"wrote judge.md and judge.json to {args.out}/")
    if args.json:
        print(json.dumps(json_safe({"rows": rows}), allow_nan=False))
    return code
