"""Estimation block: the linear extended state observer (17)-(18) of any order, per axis.

For an axis of relative degree r with y^(r) = v + d, the observer of order n >= r + 1 has the
states [y_hat, y_hat', ..., y_hat^(r-1), d_hat, d_hat', ...] and the gains
beta_i = C(n, i) omega^i of (22)-(25), which put every pole of the estimation error at -omega.
The translational axes x, y, z share (order_q, omega_q); yaw has its own ESO or none, as in the
paper.  "No estimator" is the same block with no axis (it has then no effect and costs nothing
but a few zero slots of state).

Execution:

* continuous: ``derivative`` is integrated with the plant by RK4;
* sampled at period h: ``advance`` applies either the exact zero-order-hold discretization of
  (17) (y and v held over the sample; ``zoh``) or forward Euler (``euler``, as flight code
  does; stable for omega h < 2).  The zero-order hold is applied in innovation form,
  x+ = (Ad + Bd_y C) x + Bd_y (y - y_hat) + Bd_v v: Bd_y grows as omega^n (3.1e7 for the
  d_hat of the fifth-order ESO at 150 rad/s and 2 kHz) and multiplies the small innovation
  instead of the position, so that a float32 export (``quadeso export --precision float32``)
  keeps its digits; Ad + Bd_y C is formed once, in float64, when the record is packed.

When an output is measured more slowly than the control rate (a 100 Hz motion-capture
position under 500 Hz control), :class:`MultiRate` says how the observer uses it: ``hold``
corrects at every control sample against the latest measurement (held in between), as a
single-rate observer fed a zero-order-held signal does; ``predict`` predicts with the model
(y^(r) = v + d_hat) at every control sample and corrects only when a measurement arrives, with
gains placed so that the error map over one measurement period has every eigenvalue at
exp(-omega H) (H: the measurement period), the discrete image of the continuous design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from quadeso._jit import jit_inline
from quadeso.blocks.estimation_base import EstimatorSettings
from quadeso.design import eso_error_matrix, eso_gains
from quadeso.errors import ConfigError
from quadeso.signal_names import SignalInfo
from quadeso.validation import check_enum, check_int, check_nonnegative, check_positive

if TYPE_CHECKING:
    from quadeso.blocks.context import Context

KIND = "estimation"
NAME = "linear-eso"

NEEDS_CHAIN = False
"""The ESO reads the measured outputs only, not the controller's chain state."""

MAX_ORDER = 8
"""Largest ESO order per axis the packed representation holds."""
N_AXES = 4
AXES = ("x", "y", "z", "psi")
RELATIVE_DEGREE = (4, 4, 4, 2)
N_STATE = N_AXES * MAX_ORDER

STATE: tuple[SignalInfo, ...] = tuple(
    SignalInfo(f"{a}_{i}", "", f"ESO state {i} of axis {a}: estimate of the output's derivative "
               f"{i} (i < r), then of the lumped disturbance and its derivatives")
    for a in AXES for i in range(MAX_ORDER))


class EsoInit(StrEnum):
    """Initial state of the ESO."""

    ZERO = "zero"  #: all estimates zero ("other states were set to zero")
    TRUE = "true"  #: the true output derivatives and the true lumped disturbance at t = 0
    MEASUREMENT = "measurement"
    """y_hat from the first measurement of the outputs, every other estimate zero: what a
    real system can do, and it removes the peaking that the output error of a start from zero
    drives (the disturbance estimate of a start from zero peaks at hundreds of m/s^4)."""


class MultiRate(StrEnum):
    """How the sampled ESO uses an output measured more slowly than the control rate."""

    HOLD = "hold"
    """Correct at every control sample against the latest measurement (held in between)."""
    PREDICT = "predict"
    """Predict at every control sample, correct when a new measurement arrives, with gains
    that put the error map over one measurement period at exp(-omega H)."""


class Correction(StrEnum):
    """The function of the output error that corrects the estimates."""

    LINEAR = "linear"  #: beta_i e, eqs. (17)-(18)
    FAL = "fal"
    """Han's nonlinear ESO: beta_i delta^(1 - alpha_i) fal(e, alpha_i, delta), with
    fal(e, a, d) = e / d^(1 - a) for |e| <= d and |e|^a sign(e) beyond.  Inside |e| <= delta it
    is the linear ESO exactly; beyond, the correction grows only like |e|^alpha_i, which
    tempers the peaking of a large initial error."""


class Discretization(StrEnum):
    """How the ESO advances over one sample in sampled execution."""

    ZOH = "zoh"  #: exact zero-order-hold discretization of (17)
    EULER = "euler"  #: forward Euler, x_hat += h (A x_hat + B [y, v])


METHOD_ZOH = 0
METHOD_EULER = 1

EULER_STABILITY_LIMIT = 2.0
"""Forward Euler on the error dynamics (all poles at -omega) is stable for omega h < 2."""


@dataclass(frozen=True, slots=True)
class EsoSettings(EstimatorSettings):
    """Linear ESO (17)-(18) with bandwidth-parameterized gains (22)-(25).

    Attributes
    ----------
    omega_q : float
        Bandwidth of the ESO of each translational axis [rad/s] (paper: 70).
    order_q : int
        Order of the translational ESO: 5 as in the paper (4 states + disturbance); higher
        orders add estimates of the disturbance's derivatives (generalized ESO).
    omega_psi : float or None
        Bandwidth of the yaw ESO [rad/s]; None means no yaw ESO, as in the paper.
    order_psi : int
        Order of the yaw ESO (3 as in (18)).
    init : EsoInit
        Initial state.
    discretization : Discretization
        Used in sampled execution only.  Forward Euler is the default: with the paper's
        omega_q = 70 rad/s and SF-ESO, the exact ZOH form makes the sampled loop's linear
        model unstable at 500 Hz (largest eigenvalue modulus 1.0075; stable from about
        1.5 kHz), while forward Euler keeps it stable (0.9955).
    ramp_time : float
        Start-up remedy: the bandwidths rise linearly from ``ramp_start`` times their value
        at t = 0 to their value at t = ramp_time [s] (gains beta_i = C(n, i) omega(t)^i);
        0 (default) keeps them constant.
    ramp_start : float
        Fraction of the bandwidth at t = 0 when ``ramp_time`` > 0, in (0, 1].
    d_limit : float or None
        Start-up remedy: the disturbance estimate of the translational axes that the
        controller reads is limited to +-d_limit [m/s^4] (the observer's state is not);
        None: no limit.
    correction : Correction
        ``linear`` (default, the paper's) or ``fal`` (Han's nonlinear ESO).
    fal_alpha : float
        With ``fal``: alpha_i = fal_alpha^(i - 1) for the correction of estimate i = 1..n
        (Han's 1, 0.5, 0.25 for fal_alpha = 0.5), in (0, 1].
    fal_delta : float
        With ``fal``: half-width of the linear zone of fal [m for x, y, z; rad for psi].
    multirate : MultiRate
        Sampled execution with outputs measured below the control rate only (see the
        module): ``hold`` (default) or ``predict``.  ``predict`` is a discrete design of its
        own: with a measurement at every control sample it differs from ``hold`` (the
        forward-Euler or ZOH image of (17)) by its gains.  Not with ``ramp_time``.
    """

    MODULE: ClassVar[str] = __name__
    LABEL: ClassVar[str] = "ESO"

    omega_q: float = 70.0
    order_q: int = 5
    omega_psi: float | None = None
    order_psi: int = 3
    init: EsoInit = EsoInit.ZERO
    discretization: Discretization = Discretization.EULER
    ramp_time: float = 0.0
    ramp_start: float = 0.1
    d_limit: float | None = None
    multirate: MultiRate = MultiRate.HOLD
    correction: Correction = Correction.LINEAR
    fal_alpha: float = 0.5
    fal_delta: float = 0.01

    def __post_init__(self) -> None:
        # Numbers are stored as Python floats and ints (numpy scalars are welcome).
        object.__setattr__(self, "omega_q", check_positive("ESO omega_q", self.omega_q,
                                                           unit="rad/s"))
        if self.omega_psi is not None:
            object.__setattr__(self, "omega_psi", check_positive("ESO omega_psi",
                                                                 self.omega_psi, unit="rad/s"))
        for name, r in (("order_q", 4), ("order_psi", 2)):
            order = check_int(f"ESO {name}", getattr(self, name))
            if not (r + 1 <= order <= MAX_ORDER):
                raise ConfigError(f"ESO {name} must be between {r + 1} (relative degree + 1) "
                                  f"and {MAX_ORDER}, got {order}")
            object.__setattr__(self, name, order)
        for name, enum in (("init", EsoInit), ("discretization", Discretization),
                           ("multirate", MultiRate), ("correction", Correction)):
            object.__setattr__(self, name, check_enum(f"ESO {name}", getattr(self, name), enum))
        object.__setattr__(self, "ramp_time", check_nonnegative("ESO ramp_time",
                                                                self.ramp_time, unit="s"))
        start = check_positive("ESO ramp_start", self.ramp_start)
        if start > 1.0:
            raise ConfigError(f"ESO ramp_start is the fraction of the bandwidth at t = 0, in "
                              f"(0, 1]; got {start:g}")
        object.__setattr__(self, "ramp_start", start)
        if self.d_limit is not None:
            object.__setattr__(self, "d_limit", check_positive("ESO d_limit", self.d_limit,
                                                               unit="m/s^4"))
        if self.ramp_time > 0 and self.discretization is Discretization.ZOH:
            raise ConfigError("ESO ramp_time changes the gains over time, which the fixed ZOH "
                              "matrices cannot follow; use discretization 'euler'")
        alpha = check_positive("ESO fal_alpha", self.fal_alpha)
        if alpha > 1.0:
            raise ConfigError(f"ESO fal_alpha must be in (0, 1], got {alpha:g}")
        object.__setattr__(self, "fal_alpha", alpha)
        object.__setattr__(self, "fal_delta", check_positive("ESO fal_delta", self.fal_delta,
                                                             unit="m or rad"))
        if self.correction is Correction.FAL and (self.discretization is Discretization.ZOH
                                                  or self.multirate is MultiRate.PREDICT):
            raise ConfigError("ESO correction 'fal' is nonlinear: it runs continuous or with "
                              "discretization 'euler' and multirate 'hold', not with the "
                              "linear ZOH matrices or the gains placed for 'predict'")
        if self.ramp_time > 0 and self.multirate is MultiRate.PREDICT:
            raise ConfigError("ESO ramp_time changes the gains over time, which the gains "
                              "placed for multirate 'predict' cannot follow; use multirate "
                              "'hold'")
        for name, order, omega in (("omega_q", self.order_q, self.omega_q),
                                   ("omega_psi", self.order_psi, self.omega_psi)):
            if omega is None:
                continue
            try:
                eso_gains(order, omega)
            except ConfigError:
                raise ConfigError(f"ESO {name} = {omega:g} rad/s is too large: its gains "
                                  f"C(n, i) omega^i of order {order} overflow") from None

    def axis(self, j: int) -> tuple[int, float]:
        """(order, omega) of axis j; order 0 when the axis has no ESO."""
        if j < 3:
            return self.order_q, self.omega_q
        return (0, 0.0) if self.omega_psi is None else (self.order_psi, self.omega_psi)

    @property
    def estimates_outputs(self) -> bool:
        """The ESO estimates the outputs' derivatives as well as the disturbance."""
        return True

    @property
    def starts_at_true_state(self) -> bool:
        """With init 'true', the ESO starts at the true output derivatives and disturbance."""
        return self.init is EsoInit.TRUE

    def check(self, context: Context) -> None:
        """Refuse what the scenario cannot give: an initial state, a multi-rate mode, a step.

        ESO init 'true' needs ideal conditions, multirate 'predict' sampled execution, and the
        step must keep the observer's discretization stable.
        """
        if self.init is EsoInit.TRUE and not context.ideal:
            raise ConfigError("ESO init 'true' computes the true lumped disturbance with the "
                              "paper's model, exact only under ideal conditions (paper plant, "
                              "ideal actuation and sensing, no wind or payload); use ESO init "
                              "'zero' or 'measurement'")
        if self.multirate is MultiRate.PREDICT and not context.sampled:
            raise ConfigError("ESO multirate 'predict' corrects at the samples that bring a new "
                              "measurement: it needs sampled execution (give a control_rate)")
        check_step(self, context.dt, context.sample_period)


PARAMS_DTYPE = np.dtype([
    ("order", "i8", (N_AXES,)),                     # 0: no ESO on this axis
    ("beta", "f8", (N_AXES, MAX_ORDER)),            # gains (22)-(25)
    ("estimates", "i8"),                            # 1: also output the estimates w_hat
    ("method", "i8"),                               # METHOD_ZOH or METHOD_EULER (sampled)
    ("h", "f8"),                                    # sample period [s] (sampled)
    ("ad", "f8", (N_AXES, MAX_ORDER, MAX_ORDER)),   # ZOH Ad + Bd_y C per axis (innovation form)
    ("bd", "f8", (N_AXES, MAX_ORDER, 2)),           # ZOH input matrix, inputs [y - y_hat, v]
    ("start_measured", "i8"),                       # 1: y_hat from the first measurement
    ("ramp_time", "f8"),                            # [s] (0: constant gains)
    ("ramp_start", "f8"),                           # bandwidth fraction at t = 0
    ("d_limit", "f8", (N_AXES,)),                   # |d_hat| read by the controller (inf: none)
    ("predict", "i8"),                              # 1: multirate predict (sampled)
    ("gain", "f8", (N_AXES, MAX_ORDER)),            # correction at a new measurement (predict)
    ("fal", "i8"),                                  # 1: Han's fal correction
    ("alpha", "f8", (MAX_ORDER,)),                  # fal exponents alpha_i
    ("delta", "f8"),                                # fal linear zone
])

WORK_DTYPE = np.dtype([("next", "f8", (MAX_ORDER,)), ("deriv", "f8", (N_STATE,)),
                       ("weight", "f8", (N_AXES,))])


def continuous_matrices(order: int, r: int, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of x_hat' = A x_hat + B [y, v] for one axis."""
    beta = eso_gains(order, omega)
    a = eso_error_matrix(beta)
    b = np.zeros((order, 2))
    b[:, 0] = beta
    b[r - 1, 1] = 1.0
    return a, b


def zoh_matrices(order: int, r: int, omega: float, h: float,
                 correct: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold (Ad, Bd) of one axis at sample period ``h`` [s].

    ``correct`` False gives the prediction alone (the observer without its correction: the
    integrator chain driven by v; the y column of Bd is then zero).
    """
    from scipy.linalg import expm

    a, b = continuous_matrices(order, r, omega)
    if not correct:
        a = np.diag(np.ones(order - 1), 1)
        b[:, 0] = 0.0
    block = np.zeros((order + 2, order + 2))
    block[:order, :order] = a * h
    block[:order, order:] = b * h
    phi = expm(block)
    return phi[:order, :order], phi[:order, order:]


def prediction_matrix(order: int, h: float, method: Discretization) -> np.ndarray:
    """Transition of the prediction over one control sample ``h`` [s] (the chain, no correction)."""
    shift = np.diag(np.ones(order - 1), 1)
    if method is Discretization.EULER:
        return np.eye(order) + h * shift
    return zoh_matrices(order, 1, 1.0, h, correct=False)[0]


def multirate_gains(order: int, omega: float, h: float, every: int,
                    method: Discretization) -> np.ndarray:
    """Correction gains L (order,) of multirate 'predict' for one axis.

    The observer corrects x_hat += L (y - y_hat) at a new measurement, then predicts over
    ``every`` control samples of ``h`` [s] (transition Phi each); the estimation error over one
    measurement period H = every h maps by Phi^every (I - L C).  L places all of that map's
    eigenvalues at exp(-omega H) (Ackermann's formula, python-control ``acker``), computed in
    the states scaled by H^i so the observability matrix is well conditioned.
    """
    import control  # imported here: it takes about 1 s, and only this design needs it

    period = every * h
    scale = period ** np.arange(order)  # z_i = x_i H^i
    phi = prediction_matrix(order, h, method)
    phi_m = np.linalg.matrix_power(phi, every)
    phi_s = phi_m * scale[:, None] / scale[None, :]
    c = np.zeros((1, order))
    c[0, 0] = 1.0
    pole = math.exp(-omega * period)
    m = np.asarray(control.acker(phi_s.T, c.T, [pole] * order)).ravel()  # eig(Phi - M C)
    return np.linalg.solve(phi_s, m) / scale


def error_map(order: int, gain: np.ndarray, h: float, every: int,
              method: Discretization) -> np.ndarray:
    """Map of the multirate 'predict' estimation error over one measurement period."""
    phi_m = np.linalg.matrix_power(prediction_matrix(order, h, method), every)
    c = np.zeros((1, order))
    c[0, 0] = 1.0
    return phi_m @ (np.eye(order) - np.asarray(gain).reshape(-1, 1) @ c)


def pack(settings: EsoSettings | None, sample_period: float | None = None,
         estimates: bool = True, every: tuple[int, int] = (1, 1)) -> np.ndarray:
    """The 0-d parameter record; ``settings`` None is the block with no axis.

    ``sample_period`` [s] is given in sampled execution; the ZOH matrices are made for it.
    ``estimates``: whether the controller reads the estimates of the outputs' derivatives
    (otherwise only d_hat is written).  ``every``: control samples per new measurement of
    position and of attitude (multirate 'predict' places its gains for that period).
    """
    rec = np.zeros((), dtype=PARAMS_DTYPE)
    rec["estimates"] = int(estimates)
    rec["d_limit"] = np.inf
    rec["ramp_start"] = 1.0
    if settings is None:
        return rec
    rec["start_measured"] = int(settings.init is EsoInit.MEASUREMENT)
    rec["fal"] = int(settings.correction is Correction.FAL)
    rec["alpha"] = settings.fal_alpha ** np.arange(MAX_ORDER)
    rec["delta"] = settings.fal_delta
    rec["ramp_time"] = settings.ramp_time
    rec["ramp_start"] = settings.ramp_start
    if settings.d_limit is not None:
        rec["d_limit"][:3] = settings.d_limit
    rec["method"] = (METHOD_ZOH if settings.discretization is Discretization.ZOH
                     else METHOD_EULER)
    rec["h"] = 0.0 if sample_period is None else sample_period
    rec["predict"] = int(sample_period is not None and settings.multirate is MultiRate.PREDICT)
    for j in range(N_AXES):
        order, omega = settings.axis(j)
        if order:
            set_axis(rec, settings, j, omega, every[0 if j < 3 else 1])
    return rec


def set_axis(rec: np.ndarray, settings: EsoSettings, j: int, omega: float,
             every: int = 1) -> None:
    """Write the gains (and sampled matrices) of axis ``j`` at bandwidth ``omega`` into ``rec``.

    ``rec``: a packed record of :func:`pack` with its method, sample period and multirate
    flag set; ``every``: control samples per new measurement of this axis.
    """
    order = settings.axis(j)[0]
    rec["order"][j] = order
    rec["beta"][j, :order] = eso_gains(order, omega)
    h = float(rec["h"])
    if not h:
        return
    predict = bool(rec["predict"])
    if predict:
        rec["gain"][j, :order] = multirate_gains(order, omega, h, every,
                                                 settings.discretization)
    if rec["method"] == METHOD_ZOH:
        ad, bd = zoh_matrices(order, RELATIVE_DEGREE[j], omega, h, correct=not predict)
        ad[:, 0] += bd[:, 0]  # innovation form (see the module)
        rec["ad"][j, :order, :order] = ad
        rec["bd"][j, :order, :] = bd


def bandwidths(p: np.ndarray) -> np.ndarray:
    """Omega of each axis (..., 4) from packed records (beta_1 = n omega); 0 without an ESO."""
    order = p["order"]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(order > 0, p["beta"][..., 0] / np.maximum(order, 1), 0.0)


def initial_state(values: np.ndarray | None = None) -> np.ndarray:
    """Initial observer state (zero unless ``values`` (4, MAX_ORDER) is given)."""
    x0 = np.zeros(N_STATE)
    if values is not None:
        x0[:] = np.asarray(values, dtype=float).reshape(N_STATE)
    return x0


@jit_inline
def init_work(p, w) -> None:
    """Prepare the zeroed scratch record ``w`` of WORK_DTYPE for a run (nothing to do)."""


@jit_inline
def start(xe: np.ndarray, y: np.ndarray, chain: np.ndarray, p) -> None:
    """At the first measurement: y_hat = the measured outputs ``y`` (init 'measurement').

    ``chain`` is not read.
    """
    if p["start_measured"]:
        for j in range(N_AXES):
            if p["order"][j] > 0:
                xe[j * MAX_ORDER] = y[j]


@jit_inline
def output(xe: np.ndarray, chain: np.ndarray, p, w_hat: np.ndarray, d_hat: np.ndarray,
           has: np.ndarray) -> None:
    """Write the estimates: w_hat (4, 4) of [y, y', ...], d_hat (4,), has (4,) 1.0 or 0.0.

    w_hat is left at zero unless the parameter ``estimates`` asks for it; d_hat is limited to
    +-d_limit.
    """
    order = p["order"]
    limit = p["d_limit"]
    for j in range(N_AXES):
        r = RELATIVE_DEGREE[j]
        base = j * MAX_ORDER
        if order[j] > 0:
            has[j] = 1.0
            d_hat[j] = max(-limit[j], min(limit[j], xe[base + r]))
            if p["estimates"]:
                for i in range(r):
                    w_hat[j, i] = xe[base + i]
        else:
            has[j] = 0.0
            d_hat[j] = 0.0


@jit_inline
def fal(e: float, alpha: float, delta: float) -> float:
    """Han's fal(e, alpha, delta) scaled by delta^(1 - alpha).

    e for |e| <= delta, and delta^(1 - alpha) |e|^alpha sign(e) beyond (continuous at
    |e| = delta).
    """
    if abs(e) <= delta:
        return e
    return math.copysign(delta ** (1.0 - alpha) * abs(e) ** alpha, e)


@jit_inline
def derivative(t: float, xe: np.ndarray, y: np.ndarray, chain: np.ndarray, v: np.ndarray,
               fresh: np.ndarray, p, dxe: np.ndarray) -> None:
    """Write d(x_hat)/dt of (17) at time ``t`` into ``dxe``.

    ``y`` (4,) are the measured outputs, ``v`` (4,) the inputs; the correction of each axis is
    weighted by ``fresh`` (4,) (1.0: corrected, 0.0: prediction alone).  ``chain`` is not
    read.
    """
    order = p["order"]
    beta = p["beta"]
    # Bandwidth ramp: omega(t) = s omega, so beta_i(t) = beta_i s^i.
    ramp = p["ramp_time"] > 0.0 and t < p["ramp_time"]
    s = p["ramp_start"] + (1.0 - p["ramp_start"]) * t / p["ramp_time"] if ramp else 1.0
    for j in range(N_AXES):
        n = order[j]
        base = j * MAX_ORDER
        for i in range(MAX_ORDER):  # slots beyond the observer's order stay zero
            dxe[base + i] = 0.0
        if n > 0:
            innov = (xe[base] - y[j]) * fresh[j]
            nonlinear = p["fal"] != 0
            scale = 1.0
            for i in range(n - 1):
                if ramp:
                    scale *= s
                e = fal(innov, p["alpha"][i], p["delta"]) if nonlinear else innov
                dxe[base + i] = xe[base + i + 1] - beta[j, i] * scale * e
            if ramp:
                scale *= s
            e = fal(innov, p["alpha"][n - 1], p["delta"]) if nonlinear else innov
            dxe[base + n - 1] = -beta[j, n - 1] * scale * e
            dxe[base + RELATIVE_DEGREE[j] - 1] += v[j]


@jit_inline
def advance(t: float, xe: np.ndarray, y: np.ndarray, chain: np.ndarray, v: np.ndarray,
            fresh: np.ndarray, p, w) -> None:
    """Advance ``xe`` from ``t`` over one sample period with y and v held.

    ZOH or Euler, see the module.  ``fresh`` (4,) is 1.0 for an output measured anew at this
    sample, 0.0 for one held from an earlier sample: multirate 'hold' ignores it, 'predict'
    corrects only where it is 1.0 and then predicts.
    """
    order = p["order"]
    weight = w["weight"]
    predict = p["predict"]
    for j in range(N_AXES):
        weight[j] = 0.0 if predict else 1.0
        n = order[j]
        if predict and n > 0 and fresh[j] > 0.0:
            base = j * MAX_ORDER
            innov = y[j] - xe[base]
            for i in range(n):
                xe[base + i] += p["gain"][j, i] * innov
    if p["method"] == METHOD_EULER:
        deriv = w["deriv"]
        derivative(t, xe, y, chain, v, weight, p, deriv)
        h = p["h"]
        for i in range(N_STATE):
            xe[i] += h * deriv[i]
        return
    nxt = w["next"]
    ad, bd = p["ad"], p["bd"]
    for j in range(N_AXES):
        n = order[j]
        base = j * MAX_ORDER
        innov = y[j] - xe[base]
        for i in range(n):
            acc = bd[j, i, 0] * innov + bd[j, i, 1] * v[j]
            for k in range(n):
                acc += ad[j, i, k] * xe[base + k]
            nxt[i] = acc
        for i in range(n):
            xe[base + i] = nxt[i]


def check_step(settings: EstimatorSettings, dt: float, sample_period: float | None) -> None:
    """Refuse a step at which the observer's discretization is unstable (ConfigError).

    For any estimator whose error poles sit at -omega on each axis (the ESO, the LDO), with
    its ``axis`` and ``discretization``.  A discretization other than Euler is the observer's
    own step at the control rate: continuous execution, which integrates the observer with
    the plant, refuses it rather than ignore it.
    """
    if sample_period is None and settings.discretization is not Discretization.EULER:
        raise ConfigError(f"{settings.LABEL} discretization "
                          f"{settings.discretization.value!r} is for sampled execution (the "
                          f"observer's own step at the control rate); continuous execution "
                          f"integrates the {settings.LABEL} with the plant: leave "
                          f"discretization 'euler' or give a control_rate")
    for j in range(N_AXES):
        order, omega = settings.axis(j)
        if not order:
            continue
        name = "omega_q" if j < 3 else "omega_psi"
        if sample_period is None:
            if omega * dt >= RK4_REAL_STABILITY_LIMIT:
                raise ConfigError(observer_step_error(dt, omega, name, settings.LABEL))
        elif (settings.discretization is Discretization.EULER
              and omega * sample_period >= EULER_STABILITY_LIMIT):
            raise ConfigError(
                f"control period {sample_period:g} s is too long for the forward-Euler "
                f"{settings.LABEL} with {name} = {omega:g} rad/s: omega*h = "
                f"{omega * sample_period:.4g} >= 2, where Euler is unstable on the error "
                f"dynamics; use a control rate above {omega / EULER_STABILITY_LIMIT:.4g} Hz or "
                f"discretization 'zoh'")


RK4_REAL_STABILITY_LIMIT = 2.785293563405282
"""Classical RK4 is stable for h*lambda on the negative real axis down to -2.7853."""


def observer_step_error(dt: float, omega: float, name: str, label: str = "ESO") -> str:
    """Message refusing an RK4 step ``dt`` at which an observer is unstable.

    ``label`` names the observer (ESO, LDO), ``name`` its bandwidth field, ``omega`` its value.
    """
    limit = RK4_REAL_STABILITY_LIMIT
    return (f"dt = {dt:g} s is too large for the {label} bandwidth {name} = {omega:g} rad/s: "
            f"omega*dt = {omega * dt:.4g}, and RK4 is unstable on the observer's error dynamics "
            f"(all poles at -omega) beyond omega*dt = {limit:.4f}; use dt < {limit / omega:.4g} s")


__all__ = ["Correction", "Discretization", "EsoInit", "EsoSettings", "MultiRate"]
