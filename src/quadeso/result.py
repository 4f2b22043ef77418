"""Result of a simulation: named time series, the integrated metrics, and a status.

Columns are named ``block.signal`` after the blocks' own metadata (for example
``plant.x``, ``control.zeta``, ``estimation.d_hat_z``), each with its unit.  Metrics, tables,
figures and files read results only.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from quadeso.blocks.metrics import metric_values
from quadeso.errors import ConfigError
from quadeso.scenario import Scenario
from quadeso.states import AXES, RELATIVE_DEGREE
from quadeso.status import Status, status_of
from quadeso.validation import is_whole, show

DISTURBANCE_SIGNALS = ("force_x", "force_y", "force_z", "torque_phi", "torque_theta",
                       "torque_psi")
"""The disturbance's force and torque on the plant, as the loop's bus records them."""

__all__ = ["Metrics", "SignalTable", "SimulationResult", "Status", "status_of"]


@dataclass(frozen=True)
class SignalTable:
    """Named columns of equal length: ``table["plant.x"]`` is one (n,) series.

    Columns are looked up by name only: ``table[name]`` one, ``table.columns(names)``
    several, ``table.block("plant")`` every column of a block (:attr:`blocks` lists them);
    ``table.data`` is the whole array, its columns in the order of ``names``.

    Attributes
    ----------
    names : tuple of str
        ``block.signal`` names.
    units : tuple of str
    data : ndarray (n, len(names))
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    data: np.ndarray
    _index: dict[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_index", {n: i for i, n in enumerate(self.names)})

    def __getitem__(self, name: str) -> np.ndarray:
        if not isinstance(name, str):
            raise TypeError(f"signals are looked up by name, not by {type(name).__name__} "
                            f"{show(name)}: table['plant.x'] is one column, "
                            f"table.columns([...]) several, table.block('plant') a block's, "
                            f"table.data the (n, {len(self.names)}) array (columns in "
                            f"table.names' order)")
        return self.data[:, self._column(name)]

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self._index

    def _column(self, name: str) -> int:
        try:
            return self._index[name]
        except (KeyError, TypeError):
            raise KeyError(f"no signal {show(name)}; known: {', '.join(self.names)}") from None

    @property
    def blocks(self) -> tuple[str, ...]:
        """The blocks that have columns, in the order they first appear (``plant``, ...)."""
        return tuple(dict.fromkeys(n.partition(".")[0] for n in self.names))

    def columns(self, names: list[str] | tuple[str, ...]) -> np.ndarray:
        """The named columns side by side, (n, len(names))."""
        if isinstance(names, str) or not hasattr(names, "__iter__"):
            raise TypeError(f"columns takes a list of signal names, got {show(names)} (one "
                            f"column: table[name])")
        return self.data[:, [self._column(n) for n in names]]

    def block(self, prefix: str) -> tuple[list[str], np.ndarray]:
        """(names, (n, k) data) of every column whose name starts with ``prefix + '.'``.

        Raises KeyError naming the table's blocks for a ``prefix`` that is none of them.
        """
        if prefix not in self.blocks:
            raise KeyError(f"no block {show(prefix)}; the table's blocks: "
                           f"{', '.join(self.blocks)}")
        names = [n for n in self.names if n.startswith(prefix + ".")]
        return names, self.columns(names)

    def unit(self, name: str) -> str:
        """Unit of one column."""
        return self.units[self._column(name)]


Layout = list[tuple[str, str, int]]
"""(name, unit, column) of every column of a recorded row, in column order.

Made by :func:`quadeso.compose.signal_layout` from the blocks' own metadata."""


def signal_table(layout: Layout, rows: np.ndarray) -> SignalTable:
    """The named table of the recorded ``rows`` (n, len(layout)): no copy is made."""
    if [col for *_, col in layout] != list(range(rows.shape[1])):
        raise ValueError(f"the layout names columns {[col for *_, col in layout]} of rows "
                         f"with {rows.shape[1]} columns: every column, once, in order")
    return SignalTable(tuple(n for n, *_ in layout), tuple(u for _, u, _ in layout), rows)


@dataclass(frozen=True)
class Metrics:
    """Performance indices per axis (keys of :data:`quadeso.states.AXES`), over [0, t_stop].

    Attributes
    ----------
    iae, ise, itae : dict
        Integral of |e|, e^2 and t |e| with e = R - output (eq. (32) for IAE).
    rms : dict
        sqrt(ISE / t_stop) (NaN when t_stop = 0).
    max_abs : dict
        Largest |e| on the grid of integration steps.
    effort : dict
        Integral of v_j^2, the controller's per-axis command (the linearized input for
        feedback linearization).
    max_tilt : float
        Largest tilt (angle between body z and earth z) on the grid of integration steps
        [rad].
    thrust_rms : float
        sqrt(int ((zeta - W) / W)^2 / t_stop): the RMS deviation of the applied thrust zeta
        from the weight W, as a fraction of the weight (NaN when t_stop = 0).
    """

    iae: dict[str, float]
    ise: dict[str, float]
    itae: dict[str, float]
    rms: dict[str, float]
    max_abs: dict[str, float]
    effort: dict[str, float]
    max_tilt: float
    thrust_rms: float

    NAMES = ("iae", "ise", "itae", "rms", "max_abs", "effort")
    """The metrics given per axis."""
    SCALARS = ("max_tilt", "thrust_rms")
    """The metrics of the whole vehicle."""

    def as_dict(self) -> dict[str, dict[str, float] | float]:
        """Plain dict, for JSON: a dict per axis for :attr:`NAMES`, a number for :attr:`SCALARS`."""
        return {**{k: dict(getattr(self, k)) for k in self.NAMES},
                **{k: float(getattr(self, k)) for k in self.SCALARS}}


def metrics_from_quadrature(q: np.ndarray, max_abs: np.ndarray, t_stop: float,
                            max_tilt: float) -> Metrics:
    """Metrics from the quadrature states, the grid maxima of |e| and of the tilt [rad]."""
    values = metric_values(q)

    def named(a: np.ndarray) -> dict[str, float]:
        return {ax: float(a[j]) for j, ax in enumerate(AXES)}
    ise = named(values["ise"])
    rms = {a: float(np.sqrt(v / t_stop)) if t_stop > 0 else float("nan") for a, v in ise.items()}
    thrust_rms = float(np.sqrt(values["thrust_ise"] / t_stop)) if t_stop > 0 else float("nan")
    return Metrics(iae=named(values["iae"]), ise=ise, itae=named(values["itae"]), rms=rms,
                   max_abs=named(max_abs), effort=named(values["effort"]),
                   max_tilt=float(max_tilt), thrust_rms=thrust_rms)


@dataclass(frozen=True)
class SimulationResult:
    """What one simulation produced.  Plots, tables and files are made from this object only.

    Attributes
    ----------
    scenario : Scenario
    engine : str
    t : ndarray (n,)
        Stored times [s].
    signals : SignalTable
        Every recorded state and signal by name.
    metrics : Metrics
    status : Status
    t_stop : float
        Time reached; equals the duration when ``status`` is OK.
    message : str
    """

    scenario: Scenario
    engine: str
    t: np.ndarray
    signals: SignalTable
    metrics: Metrics
    status: Status
    t_stop: float
    message: str

    @property
    def ok(self) -> bool:
        """True when the run reached its final time."""
        return self.status.ok

    @property
    def label(self) -> str:
        """Name of the controller that ran."""
        return self.scenario.label

    @property
    def states(self) -> np.ndarray:
        """Plant states (n, 12), columns indexed by :class:`quadeso.blocks.plant.X`."""
        return self.signals.block("plant")[1]

    @property
    def outputs(self) -> np.ndarray:
        """Outputs [x, y, z, psi] (n, 4)."""
        return self.signals.columns(["plant.x", "plant.y", "plant.z", "plant.psi"])

    @property
    def reference(self) -> np.ndarray:
        """Reference [R_x, R_y, R_z, R_psi] (n, 4)."""
        return self.signals.block("reference")[1]

    @property
    def error(self) -> np.ndarray:
        """Tracking error E = R - output (n, 4), as in eq. (32)."""
        return self.reference - self.outputs

    @property
    def v(self) -> np.ndarray:
        """Per-axis command v of the controller (n, 4) (linearized input for SF / SF-ESO)."""
        return self.signals.columns([f"control.v_{a}" for a in AXES])

    @property
    def u(self) -> np.ndarray:
        """Applied thrust [N] and torques [N m] (n, 4)."""
        return self.signals.block("actuation")[1]

    @property
    def d_hat(self) -> np.ndarray:
        """ESO estimate of the lumped disturbance (n, 4); zero on axes without an ESO."""
        return self.signals.columns([f"estimation.d_hat_{a}" for a in AXES])

    @property
    def disturbance(self) -> np.ndarray:
        """Force [N] and torque [N m] on the plant (n, 6)."""
        return self.signals.columns([f"disturbance.{name}" for name in DISTURBANCE_SIGNALS])

    @functools.cached_property
    def d_true(self) -> np.ndarray:
        """True lumped disturbance d of (14): highest output derivative minus v (n, 4).

        Computed from the recorded series with the paper's model (see
        :mod:`quadeso.analysis`); all NaN for a controller without a linearized input and
        for a plant that is not the paper's model (rigid body, payload), where that model
        does not give the true derivatives.
        """
        from quadeso.analysis import lumped_disturbance

        n = len(self.t)
        sc = self.scenario
        if (not sc.controller.has_linearized_input or sc.plant_model.value != "paper"
                or sc.payload is not None):
            return np.full((n, 4), np.nan)
        sig = self.signals
        dist = self.disturbance
        return lumped_disturbance(self.scenario, self.t, self.states, sig["control.zeta"],
                                  sig["control.xi"], sig["control.u1_ddot"], self.u,
                                  dist[:, :3], dist[:, 3:], self.v)

    def eso_states(self, axis: int | str) -> np.ndarray:
        """ESO state of one axis (n, order): estimates of [q, q', ..., d, d', ...].

        ``axis`` is 0..3 or its name, one of :data:`quadeso.states.AXES` (x, y, z, psi).
        (n, 0) for an estimator that estimates no outputs (the LDO) and for an axis without
        an ESO.  ConfigError for any other ``axis``.
        """
        j = _axis_index(axis)
        est = self.scenario.estimator
        order = est.axis(j)[0] if est is not None and est.estimates_outputs else 0
        a = AXES[j]
        return self.signals.columns([f"estimation.{a}_{i}" for i in range(order)])

    def eso_output_estimates(self, axis: int | str) -> np.ndarray:
        """ESO estimates of the axis's output and its derivatives (n, relative degree)."""
        j = _axis_index(axis)
        return self.eso_states(j)[:, :RELATIVE_DEGREE[j]]


def _axis_index(axis: object) -> int:
    """0..3 for an axis given by its index or its name; ConfigError naming the valid ones."""
    valid = ", ".join(f"{j} ({a})" for j, a in enumerate(AXES))
    if isinstance(axis, str):
        if axis in AXES:
            return AXES.index(axis)
    elif is_whole(axis) and 0 <= int(axis) < len(AXES):
        return int(axis)
    raise ConfigError(f"axis must be one of {valid}, given by index or name, got "
                      f"{show(axis)}")
