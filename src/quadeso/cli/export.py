"""``quadeso export``: the sampled controller and observer as embedded C, checked in the loop."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from quadeso.blocks.control import CONTROLLERS
from quadeso.cli.common import add_json, compute, prepare_out
from quadeso.cli.options import add_scenario_options, scenario_namespace, scenario_of
from quadeso.errors import ConfigError
from quadeso.experiments import Experiment

HELP = ("write the sampled controller and estimator of a scenario as C99 (header, source, "
        "parameters, a Crazyflie template) and check it in the loop")


def add(p: argparse.ArgumentParser) -> None:
    """The command's options."""
    from quadeso.embedded.export import Precision

    p.add_argument("--controller", choices=list(CONTROLLERS), default=None,
                   help="export this controller in --experiment, with the scenario options "
                        "(the run must be sampled: --execution sampled --control-rate HZ, or "
                        "--conditions realistic)")
    p.add_argument("--experiment", choices=[e.value for e in Experiment], default="hover",
                   help="the experiment of --controller (default: %(default)s)")
    p.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                   help="export the controller of this scenario file instead")
    add_scenario_options(p, ["reading", "feedback", "dt", "duration", "omega_q", "execution",
                             "conditions", "plant", "seed", "control_rate",
                             "measurement_delay", "eso_discretization"])
    p.add_argument("--precision", choices=[e.value for e in Precision],
                   default=Precision.FLOAT64.value,
                   help="floating-point type of the C code (default: %(default)s)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="folder for quadeso_controller.h/.c, quadeso_params.c, "
                        "quadeso_export.json and crazyflie/")
    p.add_argument("--check", action="store_true",
                   help="also build it with the system C compiler (strict C99 warnings as "
                        "errors), run the scenario with the C step in the loop against the "
                        "compiled loop, time the step on this machine, and cross-compile "
                        "where a compiler for Cortex-M4F or armhf is installed")
    add_json(p, "the check's numbers")


def scenario_from(args: argparse.Namespace):
    """The scenario of the options: a file, or the experiment with --controller."""
    from quadeso.scenario_file import load_scenario

    if (args.scenario is None) == (args.controller is None):
        raise ConfigError("give --controller NAME or --scenario FILE (one of them)")
    if args.scenario is not None:
        return load_scenario(args.scenario)
    return scenario_of(scenario_namespace(args), args.experiment, args.controller)


def run(args: argparse.Namespace) -> int:
    """Write the export; with --check, build, run in the loop and report."""
    from quadeso.embedded.export import generate
    from quadeso.embedded.sil import write_manifest
    from quadeso.embedded.targets import write_integration

    scenario = scenario_from(args)
    code = generate(scenario, args.precision)
    out = prepare_out(args.out, list(code.files))

    def write():
        paths = code.write(args.out)
        paths.append(write_manifest(args.out, scenario, code))
        paths += write_integration(args.out, code)
        return paths

    paths, _, _ = compute(out, write, keep_partial=False)
    print(f"{code.label} ({code.precision.value}): wrote "
          f"{', '.join(str(p.relative_to(args.out)) for p in paths)} to {args.out}/")
    if not args.check:
        return 0
    from quadeso.embedded.targets import check_export

    # Ctrl-C during the check ends the command (130); the written folder stays.
    report, _, _ = compute(out, lambda: check_export(args.out, scenario, code),
                           keep_partial=False)
    print(report.format())
    if args.json:
        print(json.dumps(report.to_dict()))
    return 0 if report.passed else 3
