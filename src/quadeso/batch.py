"""Many scenarios at once: packing, validation before the kernel runs, and the parallel run."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from quadeso import closed_loop as cl
from quadeso.config import RK4_REAL_STABILITY_LIMIT, SimulationConfig, observer_step_error
from quadeso.errors import ConfigError
from quadeso.result import Status, metrics_from_quadrature, status_message, status_of
from quadeso.states import AXES, N_AXES


def pack_batch(configs: Sequence[SimulationConfig]) -> np.ndarray:
    """Pack validated configurations into a structured array of scenario records."""
    out = np.zeros(len(configs), dtype=cl.SCENARIO_DTYPE)
    for i, c in enumerate(configs):
        out[i] = c.pack()
    return out


def replicate(config: SimulationConfig, n: int) -> np.ndarray:
    """``n`` copies of one scenario, to be varied field by field (e.g. ``b['plant'][:, 0]``)."""
    if n < 1:
        raise ConfigError(f"a batch needs at least one scenario, got n = {n}")
    return np.repeat(config.pack()[None], n, axis=0)


def validate_batch(scenarios: np.ndarray, offset: int = 0) -> None:
    """Check every scenario before the kernel runs; raise ConfigError naming the first bad index.

    ``offset`` is added to the indices in messages (for a chunk of a larger batch).

    Checks: non-finite numbers in any field, non-positive physical parameters, step or count of
    steps not positive, ESO orders out of range, and an RK4 step at which some scenario's
    observer would be numerically unstable (omega * dt beyond the RK4 limit).
    """
    if scenarios.dtype != cl.SCENARIO_DTYPE or scenarios.ndim != 1:
        raise ConfigError("a batch must be a 1-D array of quadeso.closed_loop.SCENARIO_DTYPE")
    n = scenarios.shape[0]
    if n == 0:
        raise ConfigError("the batch is empty")
    for name in scenarios.dtype.names:
        values = scenarios[name]
        if values.dtype.kind == "f":
            bad = ~np.isfinite(values.reshape(n, -1)).all(axis=1)
            if bad.any():
                i = int(np.argmax(bad))
                raise ConfigError(f"scenario {i + offset}: field '{name}' has a non-finite value")
    for name in ("plant", "model"):
        bad = (scenarios[name] <= 0).any(axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            raise ConfigError(f"scenario {i + offset}: {name} parameters must be positive, got "
                              f"{scenarios[name][i].tolist()}")
    for check, what in ((scenarios["dt"] <= 0, "dt must be > 0"),
                        (scenarios["n_steps"] < 1, "n_steps must be >= 1")):
        if check.any():
            raise ConfigError(f"scenario {int(np.argmax(check)) + offset}: {what}")
    order = scenarios["eso_order"]
    if ((order < 0) | (order > cl.MAX_ESO_ORDER)).any():
        i = int(np.argmax(((order < 0) | (order > cl.MAX_ESO_ORDER)).any(axis=1)))
        raise ConfigError(f"scenario {i + offset}: ESO order out of range 0..{cl.MAX_ESO_ORDER}")
    # beta_1 = n omega for bandwidth-parameterized gains, so omega = beta_1 / n.
    with np.errstate(divide="ignore", invalid="ignore"):
        omega = np.where(order > 0, scenarios["eso_beta"][:, :, 0] / np.maximum(order, 1), 0.0)
    h = omega * scenarios["dt"][:, None]
    bad = (h >= RK4_REAL_STABILITY_LIMIT).any(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        j = int(np.argmax(h[i]))
        message = observer_step_error(float(scenarios["dt"][i]), float(omega[i, j]),
                                      f"omega of axis {AXES[j]}")
        raise ConfigError(f"scenario {i + offset}: {message}")


@dataclass(frozen=True)
class BatchResult:
    """End results of a batch (no time series).

    Attributes
    ----------
    status : ndarray of str (N,)
        :class:`quadeso.result.Status` value of each scenario; ``"not-run"`` for scenarios an
        interruption left undone.
    t_stop : ndarray (N,)
        Time each scenario reached [s].
    iae, ise, itae, effort, max_abs, rms : ndarray (N, 4)
        Metrics per scenario and axis (x, y, z, psi), over [0, t_stop].
    z_final : ndarray (N, N_Z)
    dt : ndarray (N,)
        RK4 step of each scenario [s].
    completed : int
        Number of scenarios that ran (all of them unless interrupted).
    """

    status: np.ndarray
    t_stop: np.ndarray
    iae: np.ndarray
    ise: np.ndarray
    itae: np.ndarray
    effort: np.ndarray
    max_abs: np.ndarray
    rms: np.ndarray
    z_final: np.ndarray
    dt: np.ndarray
    completed: int

    @property
    def ok(self) -> np.ndarray:
        """Boolean mask of scenarios that reached their final time."""
        return self.status == Status.OK.value

    def failures(self) -> list[str]:
        """One message per failed scenario, naming its index, time and reason."""
        out = []
        for i in np.flatnonzero((~self.ok) & (self.status != "not-run")):
            msg = status_message(Status(self.status[i]), float(self.t_stop[i]),
                                 float(self.dt[i]))
            out.append(f"scenario {i}: {msg}")
        return out


DEFAULT_CHUNK = 8192


@dataclass(frozen=True)
class VariedBatch:
    """N scenarios that share a base scenario and differ in some fields.

    Only the varied fields are held for all N; full records are made a chunk at a time, so a
    Monte Carlo study of 100,000 scenarios needs memory for its parameters, not for 100,000
    records.

    Attributes
    ----------
    base : ndarray
        0-d record of :data:`quadeso.closed_loop.SCENARIO_DTYPE` (``config.pack()``).
    vary : dict
        Field name -> array whose first axis has length N and whose other axes are the field's
        shape, e.g. ``{"dist_phase": phases}`` with phases of shape (N, 6, MAX_TERMS).
    """

    base: np.ndarray
    vary: dict[str, np.ndarray]

    def __post_init__(self) -> None:
        if self.base.dtype != cl.SCENARIO_DTYPE or self.base.shape != ():
            raise ConfigError("VariedBatch.base must be one scenario record (config.pack())")
        if not self.vary:
            raise ConfigError("VariedBatch needs at least one varied field")
        lengths = {}
        for name, values in self.vary.items():
            if name not in cl.SCENARIO_DTYPE.names:
                raise ConfigError(f"unknown scenario field '{name}'; known: "
                                  f"{', '.join(cl.SCENARIO_DTYPE.names)}")
            shape = cl.SCENARIO_DTYPE[name].shape
            values = np.asarray(values)
            if values.ndim != 1 + len(shape) or values.shape[1:] != shape:
                raise ConfigError(f"varied field '{name}' needs shape (N, {shape}), got "
                                  f"{values.shape}")
            lengths[name] = values.shape[0]
        if len(set(lengths.values())) != 1:
            raise ConfigError(f"varied fields have different numbers of scenarios: {lengths}")

    @classmethod
    def from_config(cls, config: SimulationConfig, **vary: np.ndarray) -> VariedBatch:
        """The batch of ``config`` with the given fields varied."""
        return cls(config.pack(), dict(vary))

    def __len__(self) -> int:
        return len(next(iter(self.vary.values())))

    def chunk(self, start: int, stop: int) -> np.ndarray:
        """Full records of scenarios start..stop-1."""
        out = np.repeat(self.base[None], stop - start, axis=0)
        for name, values in self.vary.items():
            out[name] = values[start:stop]
        return out


def _chunks(scenarios: np.ndarray | VariedBatch, chunk: int):
    n = len(scenarios)
    for start in range(0, n, chunk):
        stop = min(n, start + chunk)
        block = (scenarios.chunk(start, stop) if isinstance(scenarios, VariedBatch)
                 else scenarios[start:stop])
        yield start, stop, block


def run_batch(scenarios: np.ndarray | VariedBatch, *, chunk: int = DEFAULT_CHUNK,
              progress: Callable[[int, int], None] | None = None) -> BatchResult:
    """Validate every scenario, then run them all on all cores.

    Memory does not grow with the number of steps: only end results are kept.  ``scenarios``
    is an array of records or a :class:`VariedBatch`.  They run in chunks of ``chunk``;
    ``progress(done, total)`` is called after each.  On KeyboardInterrupt the finished chunks
    are returned (``completed`` < N, the rest "not-run").
    """
    if isinstance(scenarios, np.ndarray) and (scenarios.dtype != cl.SCENARIO_DTYPE
                                              or scenarios.ndim != 1):
        raise ConfigError("a batch must be a 1-D array of quadeso.closed_loop.SCENARIO_DTYPE "
                          "or a VariedBatch")
    n = len(scenarios)
    if n == 0:
        raise ConfigError("the batch is empty")
    dt = np.zeros(n)
    for start, stop, block in _chunks(scenarios, chunk):  # every check before any run
        validate_batch(block, offset=start)
        dt[start:stop] = block["dt"]
    status = np.full(n, cl.STATUS_NOT_RUN, dtype=np.int64)
    steps = np.zeros(n, dtype=np.int64)
    z_final = np.zeros((n, cl.N_Z))
    max_err = np.zeros((n, N_AXES))
    done = 0
    try:
        for start, stop, block in _chunks(scenarios, chunk):
            cl.integrate_batch(block, status[start:stop], steps[start:stop],
                               z_final[start:stop], max_err[start:stop])
            done = stop
            if progress is not None:
                progress(done, n)
    except KeyboardInterrupt:
        pass
    t_stop = steps * dt
    names = np.array(["not-run" if s == cl.STATUS_NOT_RUN else status_of(s).value
                      for s in status], dtype=object)
    q = z_final[:, cl.Z_QUAD:cl.Z_QUAD + cl.N_QUAD * N_AXES].reshape(n, cl.N_QUAD, N_AXES)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(q[:, cl.QUAD_ISE] / t_stop[:, None])
    return BatchResult(status=names, t_stop=t_stop, iae=q[:, cl.QUAD_IAE].copy(),
                       ise=q[:, cl.QUAD_ISE].copy(), itae=q[:, cl.QUAD_ITAE].copy(),
                       effort=q[:, cl.QUAD_EFFORT].copy(), max_abs=max_err, rms=rms,
                       z_final=z_final, dt=dt, completed=done)


def single_metrics(result: BatchResult, i: int):
    """Metrics of scenario i in the same form a single run reports."""
    return metrics_from_quadrature(result.z_final[i], result.max_abs[i], float(result.t_stop[i]))

