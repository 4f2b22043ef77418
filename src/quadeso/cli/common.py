"""What every command shares: the parser class, number arguments, output folders, exit codes."""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from pathlib import Path

from quadeso.errors import ConfigError, Interrupted

EXIT_USAGE = 2
EXIT_SIMULATION_FAILED = 3
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141

COMPILE_NOTICE_AFTER_S = 1.5
"""Seconds of loading the compiled loops after which a notice says that numba compiles."""


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print a one-line error naming the argument and exit with code 2."""
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def number(kind: str):
    """An argparse type: a finite number, ``positive``, ``non-negative`` or ``any``."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        if kind == "positive" and value <= 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        if kind == "non-negative" and value < 0:
            raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
        return value
    parse.__name__ = f"{kind} number"
    return parse


def numbers(text: str, n: int, what: str) -> tuple[float, ...]:
    """``n`` finite numbers separated by commas."""
    parts = text.split(",")
    if len(parts) != n:
        raise argparse.ArgumentTypeError(f"{what}: expected {n} numbers separated by commas, "
                                         f"got {text!r}")
    return tuple(number("any")(part) for part in parts)


def add_out(p: argparse.ArgumentParser, help: str, default: Path | None = None) -> None:
    """The ``--out DIR`` option of a command that writes a folder."""
    p.add_argument("--out", type=Path, default=default, metavar="DIR", help=help)


def add_json(p: argparse.ArgumentParser, what: str = "the metrics") -> None:
    """The ``--json`` option: print the command's result as one JSON line."""
    p.add_argument("--json", action="store_true", help=f"print {what} as one JSON line")


def prepare_out(path: Path | None, names: list[str]):
    """Check an output folder before computing (None when no files are written)."""
    if path is None:
        return None
    from quadeso.output import prepare_output_dir

    return prepare_output_dir(path, names)


def figures_installed() -> bool:
    """Whether matplotlib, which quadeso's figures need, is installed."""
    import importlib.util

    return importlib.util.find_spec("matplotlib") is not None


def optional_figures(command: str, wanted: bool, needs: str) -> bool:
    """Whether to draw the figures asked for: False, saying so on stderr, without matplotlib.

    ``needs`` is the subject of the one-line message, verb included (``"replay.png needs"``);
    the command then writes its other files.
    """
    if not wanted:
        return False
    if figures_installed():
        return True
    print(f"quadeso {command}: {needs} matplotlib, which is not installed: pip install "
          f"'quadeso[figures]' (or matplotlib); writing the other files only", file=sys.stderr)
    return False


def require_figures(what: str) -> None:
    """ConfigError before any work when figures are asked for and matplotlib is missing."""
    if not figures_installed():
        raise ConfigError(f"{what} needs matplotlib, which is not installed: pip install "
                          f"'quadeso[figures]' (or matplotlib)")


def compute(out, work, keep_partial: bool = True):
    """(value, exit code, seconds) of ``work()``, keeping what an interrupt left.

    With ``keep_partial``, Ctrl-C gives the partial value of :class:`Interrupted` and code 130;
    any other failure (and, without it, Ctrl-C too) removes the output folders created for
    ``out`` (still empty) before it propagates.
    """
    start = time.perf_counter()
    try:
        try:
            value, code = work(), 0
        except Interrupted as stop:
            if not keep_partial:
                raise
            value, code = stop.partial, EXIT_INTERRUPTED
    except BaseException:
        if out is not None:
            out.discard_if_empty()
        raise
    return value, code, time.perf_counter() - start


def warm_core(scenarios) -> None:
    """Load the compiled loops the scenarios need, saying so on stderr if that takes long.

    A first, cold compile of a loop takes a while (several loops compile at once, one per
    core: :func:`quadeso.kernel.warm.warm_loops`); later processes load them from the cache.
    """
    from quadeso.compose import composition
    from quadeso.kernel.warm import warm_loops
    from quadeso.watch import ProgressBar

    n = len({composition(sc) for sc in scenarios})
    notice = threading.Timer(COMPILE_NOTICE_AFTER_S, lambda: print(
        "quadeso: compiling the closed loop (first use of this controller and execution after "
        "installing; then cached)...", file=sys.stderr, flush=True))
    # On a terminal a bar shows the loops done and the time elapsed while numba compiles.
    bar = ProgressBar(n, "compiling the closed loop", "loop")
    done = threading.Event()

    def tick() -> None:
        while not done.wait(0.5):
            bar.refresh()

    ticker = threading.Thread(target=tick, daemon=True)
    notice.start()
    ticker.start()
    try:
        warm_loops(scenarios, bar.update_to)
    finally:
        notice.cancel()
        done.set()
        ticker.join()
        bar.close()


def print_metrics(result, header: str) -> None:
    """The header line, then one row per metric and a column per axis."""
    m = result.metrics
    print(header)
    print(f"{'':8s}" + "".join(f"{a:>12s}" for a in m.iae))
    for name in ("iae", "ise", "itae", "rms", "max_abs", "effort"):
        values = getattr(m, name)
        print(f"{name:8s}" + "".join(f"{values[a]:12.5g}" if math.isfinite(values[a])
                                     else f"{'-':>12s}" for a in values))


def run_one(scenario, engine: str, budget: float, out, title: str):
    """(result, exit code, seconds) of one checked scenario, its metrics printed under ``title``.

    The loop is compiled (or loaded) first, so that the time printed is the run's.
    """
    from quadeso.simulate import simulate

    compute(out, lambda: warm_core([scenario]), keep_partial=False)
    result, code, elapsed = compute(out, lambda: simulate(scenario, engine,
                                                          memory_budget=budget))
    print_metrics(result, f"{title} / {result.label} / {scenario.execution.value}: "
                          f"{result.message} ({elapsed:.3f} s, {engine})")
    return result, code, elapsed


def finish_run(command: str, result, code: int, elapsed: float, as_json: bool) -> int:
    """The JSON line (with ``--json``) and the exit code of a single run."""
    if as_json:
        from quadeso.export import json_safe

        print(json.dumps(json_safe({**result.metrics.as_dict(), "status": result.status.value,
                                    "message": result.message, "t_stop": result.t_stop,
                                    "wall_time_s": elapsed}), allow_nan=False))
    if code:
        print(f"quadeso {command}: {result.message}", file=sys.stderr)
        return code
    return 0 if result.ok else EXIT_SIMULATION_FAILED


def read_flight(command: str, path, rate: float | None):
    """The flight log at ``path`` (quadeso.logs.store.load_flight), its warnings on stderr.

    A reader's repairs (timestamps that went backwards) are printed as
    ``quadeso COMMAND: warning: ...``, one line each.
    """
    import warnings

    from quadeso.logs.store import load_flight

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = load_flight(path, rate=rate)
    for w in caught:
        print(f"quadeso {command}: warning: {w.message}", file=sys.stderr)
    return log
