"""Long computations that Ctrl-C stops within a moment, with a progress bar on a terminal.

The compiled loop runs without the GIL in a worker thread and looks at a small ``control`` array
every few thousand steps: ``control[0]`` is the stop request, ``control[1:]`` the steps each run
has done.  The main thread waits in short slices, so it receives Ctrl-C (which Python delivers to
the main thread only), sets the stop request and collects what the worker finished.  The
interpreted engines poll the same array.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from typing import TypeVar

import numpy as np

from quadeso.errors import ConfigError

T = TypeVar("T")

POLL_S = 0.1
"""How often the waiting thread wakes to draw progress [s]."""
PROGRESS_DELAY_S = 2.0
"""Work shorter than this never shows a progress bar [s]."""

ProgressOption = bool | None
"""``None``: a bar when stderr is a terminal; ``True``: always; ``False``: never."""


def new_control(n_runs: int) -> np.ndarray:
    """The (1 + n_runs,) int64 control array: stop request, then steps done per run."""
    return np.zeros(1 + n_runs, dtype=np.int64)


def check_progress_option(value: object, name: str = "progress") -> ProgressOption:
    """``value`` if it is None, True or False; ConfigError otherwise."""
    if value is None or isinstance(value, bool):
        return value
    raise ConfigError(f"{name} must be None (a bar on a terminal), True or False, got {value!r}")


class ProgressBar:
    """A tqdm bar on stderr that appears only for work longer than PROGRESS_DELAY_S.

    Parameters
    ----------
    total : float
        Amount of work in ``unit``.
    description : str
        What is being done.
    unit : str
    option : bool or None
        See :data:`ProgressOption`.
    """

    def __init__(self, total: float, description: str, unit: str,
                 option: ProgressOption = None) -> None:
        enabled = sys.stderr.isatty() if option is None else option
        self._bar = None
        if enabled:
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=description, unit=unit, file=sys.stderr,
                             delay=PROGRESS_DELAY_S, dynamic_ncols=True, leave=False,
                             unit_scale=True)

    # Every change goes through tqdm's update(), which draws nothing before the delay and
    # keeps the time of the last drawing, so that close() erases a bar that was drawn.

    def update_to(self, done: float) -> None:
        """Show ``done`` units finished."""
        if self._bar is not None:
            self._bar.update(done - self._bar.n)

    def advance(self, n: float = 1) -> None:
        """Show ``n`` more units finished."""
        if self._bar is not None:
            self._bar.update(n)

    def note(self, text: str) -> None:
        """Show ``text`` after the counts (e.g. the failures so far)."""
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)
            self._bar.update(0)

    def refresh(self) -> None:
        """Redraw the bar, whose elapsed time moves on although no unit finished."""
        if self._bar is not None:
            self._bar.update(0)

    def close(self) -> None:
        """Remove the bar."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def run_watched(work: Callable[[], T], control: np.ndarray,
                on_poll: Callable[[], None] | None = None) -> tuple[T, bool]:
    """Run ``work()`` in a worker thread; return (its value, whether Ctrl-C stopped it).

    On KeyboardInterrupt the stop request ``control[0]`` is set and the worker is awaited (it
    returns within about a millisecond of compiled loop, or one step of an interpreted engine);
    further Ctrl-C presses while it finishes are absorbed.  ``on_poll()`` runs every POLL_S.
    An exception of ``work`` is raised again here.
    """
    outcome: dict[str, object] = {}
    finished = threading.Event()

    def target() -> None:
        try:
            outcome["value"] = work()
        except BaseException as err:  # handed to the main thread below
            outcome["error"] = err
        finally:
            finished.set()

    # Waiting on an event rather than Thread.join: a join that Ctrl-C interrupts can leave the
    # thread marked as stopped while it still runs (CPython before 3.12).
    worker = threading.Thread(target=target, name="quadeso-worker", daemon=True)
    interrupted = False
    worker.start()
    try:
        while not finished.wait(POLL_S):
            if on_poll is not None:
                on_poll()
    except KeyboardInterrupt:
        interrupted = True
        control[0] = 1
        while not finished.is_set():
            try:
                finished.wait(POLL_S)
            except KeyboardInterrupt:
                continue
    worker.join()
    if "error" in outcome:
        raise outcome["error"]  # type: ignore[misc]
    return outcome["value"], interrupted  # type: ignore[return-value]
