"""Tuning a controller: CMA-ES over its declared parameters, a population per batch.

Each generation's candidates are run on every training case and draw as one batch per case
(all cores), scored by the :class:`~quadeso.tuning.objective.Objective`, and told to CMA-ES
(pycma's ask-and-tell interface).  After each generation the search's whole state (the
strategy, its random generator, the history) is saved, so Ctrl-C keeps the best so far and a
resumed tuning continues exactly where it stopped: it equals an uninterrupted one.

Why CMA-ES (pycma) rather than scipy's differential evolution: the design parameters are a
few continuous bandwidths and gains on log scales, where CMA-ES needs few generations; its
ask-and-tell form hands over a whole population at once, which is what a batch runs; and its
state pickles, which is what an exact resume needs (scipy's solver keeps its state in a
private class).
"""

from __future__ import annotations

import json
import math
import pickle
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.errors import ConfigError, Interrupted
from quadeso.scenario import Scenario
from quadeso.tuning.draws import Draws, Role, case_scenarios
from quadeso.tuning.objective import Objective
from quadeso.tuning.space import Space
from quadeso.validation import check_int, check_positive

DEFAULT_CASES = ("hover", "circle")
"""Training cases when none are given."""


@dataclass(frozen=True)
class Search:
    """How CMA-ES searches.

    Attributes
    ----------
    generations : int
        Most generations (populations) to run.
    popsize : int or None
        Candidates per generation (None: CMA-ES's default, 4 + 3 ln d).
    sigma : float
        Initial step size in the unit cube of the parameters.
    seed : int
        Seed of the search (its sampling), >= 1.
    """

    generations: int = 12
    popsize: int | None = None
    sigma: float = 0.25
    seed: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "generations", check_int("generations", self.generations, 1,
                                                          10_000))
        if self.popsize is not None:
            object.__setattr__(self, "popsize", check_int("popsize", self.popsize, 2, 10_000))
        sigma = check_positive("sigma", self.sigma)
        if sigma > 1.0:
            raise ConfigError(f"sigma must be <= 1 (a step in the unit cube), got {sigma:g}")
        object.__setattr__(self, "sigma", sigma)
        object.__setattr__(self, "seed", check_int("search seed", self.seed, 1, 2**31 - 1))


@dataclass(frozen=True)
class Training:
    """The runs a candidate is scored on: cases times draws.

    Attributes
    ----------
    cases : tuple of str
        Case names (``hover``, ``circle``, with ``:realistic``; or scenario files).
    draws : Draws
        The training draws of each case.
    duration : float or None
        Duration of every run [s] (None: each case's own).
    """

    cases: tuple[str, ...] = DEFAULT_CASES
    draws: Draws = field(default_factory=Draws)
    duration: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.cases, str) or not self.cases:
            raise ConfigError(f"training cases must be a non-empty list of names, got "
                              f"{self.cases!r}")
        object.__setattr__(self, "cases", tuple(str(c) for c in self.cases))
        if not isinstance(self.draws, Draws):
            raise ConfigError(f"training draws must be a quadeso Draws, got "
                              f"{type(self.draws).__name__}")
        if self.duration is not None:
            object.__setattr__(self, "duration", check_positive("duration", self.duration,
                                                                "s"))

    def bases(self, controller: str) -> list[tuple[str, Scenario]]:
        """(case, scenario of ``controller``) of every case, at this duration."""
        out = case_scenarios(self.cases, controller)
        if self.duration is not None:
            out = [(name, sc.with_(duration=self.duration)) for name, sc in out]
        return out

    def spec(self) -> dict[str, Any]:
        """As plain data."""
        return {"cases": list(self.cases), "draws": asdict(self.draws),
                "duration": self.duration}


@dataclass
class Generation:
    """One generation of a tuning: its best and median cost and its best candidate."""

    number: int
    evaluations: int
    best: float
    median: float
    values: dict[str, float]
    seconds: float


@dataclass
class TuneResult:
    """What :func:`tune` found.

    Attributes
    ----------
    controller : str
    values : dict
        The best parameters found, by key (``controller.position_bandwidth``, ...).
    cost : float
        Their objective on the training runs.
    start_cost : float
        The objective of the controller's own defaults on the same runs.
    history : list of Generation
    runs : int
        Runs simulated (candidates times training runs).
    seconds : float
        Time spent simulating and scoring.
    complete : bool
        False when Ctrl-C stopped it.
    scenario : Scenario
        The first training case with the best parameters (for its file form).
    untuned : Scenario
        The same case with the controller's own defaults.
    spec : dict
        The tuning as plain data: controller, training, objective, search and space (what
        its record and its saved state hold).
    """

    controller: str
    values: dict[str, float]
    cost: float
    start_cost: float
    history: list[Generation]
    runs: int
    seconds: float
    complete: bool
    scenario: Scenario
    untuned: Scenario
    spec: dict[str, Any]

    @property
    def runs_per_second(self) -> float:
        """Simulated runs per second of tuning."""
        return self.runs / self.seconds if self.seconds > 0 else math.nan


def evaluate(space: Space, bases: Sequence[tuple[str, Scenario]], draws: Draws, role: Role,
             objective: Objective, points: np.ndarray) -> tuple[np.ndarray, int]:
    """(mean cost of each point of ``points`` (P, d), runs simulated).

    Each case runs as one batch: every candidate on every draw.  A candidate that a record
    or scenario check refuses costs twice the failure cost, without running.
    """
    from quadeso.batch import Batch, run_batch

    points = np.atleast_2d(np.asarray(points, dtype=float))
    total = np.zeros(len(points))
    runs = 0
    for _, base in bases:
        changes = draws.changes(base, role)
        refused = np.zeros(len(points), dtype=bool)
        records: list[tuple[Any, Any]] = []
        for p, u in enumerate(points):
            try:
                ctrl, est = space.records(base, space.values(u))
                replace(base, controller=ctrl, estimator=est)  # the scenario's own checks
            except ConfigError:
                refused[p] = True
                ctrl, est = base.controller, base.estimator
            records.append((ctrl, est))
        good = np.flatnonzero(~refused)
        cost = np.full(len(points), 2.0 * objective.failure_cost)
        if len(good):
            n = draws.n
            vary = {k: [v for _ in good for v in vals] for k, vals in changes.items()}
            vary["controller"] = [records[p][0] for p in good for _ in range(n)]
            if base.estimator is not None:
                vary["estimator"] = [records[p][1] for p in good for _ in range(n)]
            result = run_batch(Batch(base, vary), progress=False)
            runs += len(good) * n
            each = objective.costs(result, np.full(len(good) * n, base.duration))
            cost[good] = each.reshape(len(good), n).mean(axis=1) + [
                objective.margin_penalty(replace(base, controller=records[p][0],
                                                 estimator=records[p][1])) for p in good]
        total += cost
    return total / len(bases), runs


def tune(controller: str, training: Training | None = None,
         objective: Objective | None = None, search: Search | None = None, *,
         state: str | Path | None = None, resume: bool = False,
         on_generation: Callable[[Generation], None] | None = None) -> TuneResult:
    """Tune ``controller``'s declared parameters on ``training`` by ``objective``.

    ``state``: a file where the search's state is saved after each generation (atomically);
    with ``resume`` the search continues from it (it must be of the same controller,
    training, objective and search, else ConfigError).  Ctrl-C stops after the runs in
    flight and raises :class:`quadeso.errors.Interrupted` whose ``partial`` is the
    TuneResult of the generations done.
    """
    import cma

    from quadeso.output import atomic_write

    training = Training() if training is None else training
    objective = Objective() if objective is None else objective
    search = Search() if search is None else search
    bases = training.bases(controller)
    space = Space.of(bases[0][1])
    spec = {"controller": controller, "training": training.spec(),
            "objective": objective.spec(), "search": asdict(search),
            "space": [[p.key, p.tunable.low, p.tunable.high] for p in space.parameters]}
    state_path = Path(state) if state is not None else None
    saved = _load_state(state_path, spec) if resume and state_path is not None else None
    start = time.monotonic()
    runs = 0
    if saved is None:
        x0 = space.point(bases[0][1])
        start_cost, n = evaluate(space, bases, training.draws, Role.TRAINING, objective,
                                 x0[None, :])
        runs += n
        # maxstd: no cap on the step sizes (the bounds hold the search in the cube; pycma's
        # cap derived from them fails in one dimension).
        opts = {"bounds": [0.0, 1.0], "seed": search.seed, "verbose": -9,
                "maxiter": search.generations, "tolfun": 0.0, "tolx": 1e-6,
                "maxstd": math.inf}
        if search.popsize is not None:
            opts["popsize"] = search.popsize
        # pycma draws its samples through ``randn``: a generator of the search's own, which
        # pickles with it (numpy's global one would not survive a resume), and its
        # constructor seeds numpy's global generator, which the caller keeps as it was.
        opts["randn"] = np.random.RandomState(search.seed).randn
        es = _keeping_global_generator(lambda: cma.CMAEvolutionStrategy(list(x0),
                                                                        search.sigma, opts))
        history: list[Generation] = []
        best = (float(start_cost[0]), space.values(x0))
    else:
        es, history = saved["es"], saved["history"]
        best, start_cost = saved["best"], np.array([saved["start_cost"]])
        runs, start = saved["runs"], start - saved["seconds"]
    try:
        while not es.stop() and len(history) < search.generations:
            candidates = es.ask()
            costs, n = evaluate(space, bases, training.draws, Role.TRAINING, objective,
                                np.array(candidates))
            runs += n
            es.tell(candidates, list(costs))
            j = int(np.argmin(costs))
            if costs[j] < best[0]:
                best = (float(costs[j]), space.values(candidates[j]))
            gen = Generation(len(history) + 1, runs, float(costs[j]),
                             float(np.median(costs)), space.values(candidates[j]),
                             time.monotonic() - start)
            history.append(gen)
            if state_path is not None:
                data = pickle.dumps({"spec": spec, "es": es,
                                     "history": history, "best": best,
                                     "start_cost": float(start_cost[0]), "runs": runs,
                                     "seconds": time.monotonic() - start})
                atomic_write(state_path, lambda tmp, data=data: tmp.write_bytes(data))
            if on_generation is not None:
                on_generation(gen)
    except KeyboardInterrupt:
        partial = _result(controller, space, bases, best, start_cost, history, runs, start,
                          False, spec)
        raise Interrupted(f"tuning of {controller} interrupted after {len(history)} "
                          f"generations; the best so far is kept", partial) from None
    return _result(controller, space, bases, best, start_cost, history, runs, start, True,
                   spec)


def _result(controller: str, space: Space, bases: Sequence[tuple[str, Scenario]],
            best: tuple[float, dict[str, float]], start_cost: np.ndarray,
            history: list[Generation], runs: int, start: float, complete: bool,
            spec: dict[str, Any]) -> TuneResult:
    return TuneResult(controller, dict(best[1]), best[0], float(start_cost[0]), list(history),
                      runs, time.monotonic() - start, complete,
                      space.apply(bases[0][1], best[1]), bases[0][1], spec)


def _keeping_global_generator(call: Callable[[], Any]) -> Any:
    """``call()`` with numpy's global generator state restored afterwards."""
    state = np.random.get_state()  # noqa: NPY002 - the caller's, which pycma reseeds
    try:
        return call()
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _load_state(path: Path, spec: dict[str, Any]) -> dict[str, Any] | None:
    """The saved state at ``path``, None when there is none.

    ConfigError when it is of another tuning or damaged.
    """
    if not path.exists():
        return None
    try:
        saved = pickle.loads(path.read_bytes())
        if not isinstance(saved, dict) or "spec" not in saved:
            raise ValueError
    except (OSError, ValueError, EOFError, pickle.UnpicklingError, AttributeError,
            ImportError, TypeError):
        raise ConfigError(f"{path}: not a quadeso tuning state (damaged or of another "
                          f"version); remove it to start afresh") from None
    if json.dumps(saved["spec"], sort_keys=True) != json.dumps(spec, sort_keys=True):
        raise ConfigError(f"{path}: holds another tuning (its controller, training, objective "
                          f"or search differ); remove it or tune into another folder")
    return saved
