"""Linear design of the outer loop: state-feedback gains and ESO gains.

The feedback-linearized plant is a chain of integrators per axis, eq. (26); state feedback (27)
places its poles, and the ESO's gains come from the bandwidth parameterization (22)-(25).
python-control does the pole placement and the analysis.
"""

from __future__ import annotations

import functools
import math
import numbers
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from quadeso.errors import ConfigError
from quadeso.states import AXES, RELATIVE_DEGREE
from quadeso.validation import check_int, check_numbers, show


def integrator_chain(order: int) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of eq. (26): ``order`` integrators in series, input at the last one."""
    a = np.diag(np.ones(order - 1), 1)
    b = np.zeros((order, 1))
    b[-1, 0] = 1.0
    return a, b


def _is_sequence(value: object) -> bool:
    """A list, tuple or array (not text or a mapping) whose length can be taken."""
    return (not isinstance(value, str | bytes | dict) and hasattr(value, "__len__")
            and hasattr(value, "__getitem__"))


@dataclass(frozen=True, slots=True)
class StateFeedbackGains:
    """Gains of the state feedback (27), v = -K w + G R, per axis.

    Attributes
    ----------
    k : tuple of tuples
        K_j for j = x, y, z (4 entries each, acting on [q, q', q'', q''']) and psi (2 entries,
        acting on [psi, psi']).
    g : tuple of float
        Feed-forward gain G_j of each axis.
    """

    k: tuple[tuple[float, ...], ...]
    g: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (_is_sequence(self.k) and _is_sequence(self.g)) or len(self.k) != 4 \
                or len(self.g) != 4:
            raise ConfigError("state-feedback gains need K and G for the four axes x, y, z, psi, "
                              f"got K = {show(self.k)}, G = {show(self.g)}")
        rows = []
        for axis, kj, r in zip(AXES, self.k, RELATIVE_DEGREE, strict=True):
            if not _is_sequence(kj):
                raise ConfigError(f"K_{axis} must be {r} numbers (one per state of the axis), "
                                  f"got {show(kj)}")
            if len(kj) != r:
                raise ConfigError(f"K_{axis} needs {r} entries (one per state of the axis), "
                                  f"got {len(kj)}")
            for v in kj:
                if isinstance(v, bool) or not isinstance(v, numbers.Real):
                    raise ConfigError(f"K_{axis} entries must be numbers, got {show(v)} in "
                                      f"{show(kj)}")
            if not all(math.isfinite(v) for v in kj):
                raise ConfigError(f"K_{axis} has a non-finite entry: {kj}")
            kj = tuple(float(v) for v in kj)
            rows.append(kj)
            poles = closed_loop_poles(kj)
            if np.max(poles.real) >= 0:
                raise ConfigError(
                    f"K_{axis} = {list(kj)} makes the {axis} loop unstable: closed-loop poles "
                    f"{np.round(poles, 4).tolist()} (all need a negative real part)")
        g = check_numbers("G", self.g, 4, labels=[f"of axis {a}" for a in AXES])
        # Stored as tuples of Python floats (numpy arrays and scalars are welcome).
        object.__setattr__(self, "k", tuple(rows))
        object.__setattr__(self, "g", g)

    @classmethod
    def from_k(cls, k: Sequence[Sequence[float]]) -> StateFeedbackGains:
        """Gains K with G chosen for unit DC gain from R to the output (G_j = K_j[0])."""
        if not _is_sequence(k) or len(k) != 4 or not all(_is_sequence(kj) and len(kj) > 0
                                                         for kj in k):
            raise ConfigError(f"state-feedback gains need K for the four axes x, y, z, psi, "
                              f"got {show(k)}")
        k_t = tuple(tuple(kj) for kj in k)
        return cls(k=k_t, g=tuple(kj[0] for kj in k_t))

    @classmethod
    def from_poles(cls, translational: Sequence[complex],
                   yaw: Sequence[complex]) -> StateFeedbackGains:
        """Place the poles of each axis's loop (A - B K) with python-control.

        ``translational`` (4 poles) is used for x, y and z, ``yaw`` (2 poles) for psi.  Repeated
        poles are placed with Ackermann's formula (``control.acker``), distinct ones with
        ``control.place``.
        """
        return cls.from_k([place_chain(translational, 4)] * 3 + [place_chain(yaw, 2)])


PLACEMENT_RTOL = 1e-2
"""Largest relative distance between a desired pole and the pole its gains give back (the
eigenvalues of A - B K): a pole of multiplicity 4 comes back within about eps^(1/4) = 1e-4 of
itself, poles that double precision cannot place are off by 100 % and more."""

GAIN_RTOL = 1e-4
"""Largest relative error of a placed gain against the coefficient of prod(s - p) it equals
(the closed-loop polynomial of the integrator chain is s^n + K[n-1] s^(n-1) + ... + K[0])."""


def _show_poles(poles: np.ndarray) -> str:
    """The poles as one line: real ones as reals, complex ones as a+bj, 4 significant digits."""
    def one(p: complex) -> str:
        if p.imag == 0:
            return f"{p.real:.4g}"
        return f"{p.real:.4g}{p.imag:+.4g}j"

    return "[" + ", ".join(one(complex(p)) for p in poles) + "]"


def _unpaired(poles: np.ndarray) -> list[complex]:
    """The complex poles whose conjugate is not among ``poles`` (with multiplicity)."""
    rest = [complex(p) for p in poles if p.imag != 0]
    unpaired = []
    while rest:
        p = rest.pop(0)
        if rest:
            dist = [abs(q - p.conjugate()) for q in rest]
            j = int(np.argmin(dist))
            if dist[j] <= 1e-9 * abs(p):
                rest.pop(j)
                continue
        unpaired.append(p)
    return unpaired


def _mismatch(got: np.ndarray, want: np.ndarray) -> float:
    """Largest relative distance between ``want`` and ``got`` paired one to one (best pairing)."""
    from scipy.optimize import linear_sum_assignment

    cost = np.abs(got[None, :] - want[:, None]) / np.abs(want[:, None])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


def place_chain(poles: Sequence[complex], order: int) -> tuple[float, ...]:
    """Feedback gain that gives the integrator chain of ``order`` the closed-loop ``poles``.

    ConfigError, naming the poles and the reason, unless ``order`` numbers are given that are
    finite, in the open left half-plane, closed under conjugation (a real gain places a
    complex pole only with its conjugate), and placeable in double precision: python-control's
    gains must be finite, equal the coefficients of prod(s - p) to :data:`GAIN_RTOL` and give
    back each pole to :data:`PLACEMENT_RTOL` (poles whose magnitudes span many decades, such
    as -1e50 with -2, are not).
    """
    if isinstance(poles, str | bytes) or not _is_sequence(poles) or any(
            isinstance(p, bool | str | bytes) for p in poles):
        raise ConfigError(f"need {order} poles (numbers) for an axis of relative degree "
                          f"{order}, got {show(poles)}")
    try:
        poles = np.asarray(poles, dtype=complex)
    except (TypeError, ValueError):
        raise ConfigError(f"need {order} poles (numbers) for an axis of relative degree "
                          f"{order}, got {show(poles)}") from None
    if poles.shape != (order,):
        raise ConfigError(f"need {order} poles for an axis of relative degree {order}, "
                          f"got {poles.size}")
    if not np.isfinite(poles).all():
        raise ConfigError(f"desired poles {poles.tolist()} must be finite numbers")
    if np.max(poles.real) >= 0:
        raise ConfigError(f"desired poles {poles.tolist()} are not all in the open left half-plane")
    unpaired = _unpaired(poles)
    if unpaired:
        raise ConfigError(f"desired poles {_show_poles(poles)} are not closed under "
                          f"conjugation: {_show_poles(np.array(unpaired))} lack their "
                          f"conjugates, and a real gain places a complex pole only with its "
                          f"conjugate")
    import control  # imported here: it takes about 1 s, and only pole placement needs it

    a, b = integrator_chain(order)
    size = np.abs(poles)
    magnitudes = (f"magnitudes {size.min():.3g} to {size.max():.3g}" if size.max() > size.min()
                  else f"magnitude {size.min():.3g}")
    cannot = (f"desired poles {_show_poles(poles)} cannot be placed in double precision "
              f"({magnitudes} rad/s)")
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        repeated = len(np.unique(np.round(poles, 12))) < order
        try:
            k = control.acker(a, b, poles) if repeated else control.place(a, b, poles)
        except (ValueError, ArithmeticError) as err:  # numpy's LinAlgError is a ValueError
            reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise ConfigError(f"{cannot}: python-control refuses them: {reason}") from None
        # The poles are closed under conjugation: the gains are real up to rounding.
        k = np.real(np.asarray(k, dtype=complex).ravel())
        if not np.isfinite(k).all():
            raise ConfigError(f"{cannot}: python-control's gains {_show_poles(k)} are not "
                              f"finite")
        # All poles in the left half-plane: every coefficient of prod(s - p) is > 0.
        want = np.real(np.poly(poles))[:0:-1]  # K[0] ... K[n-1]
        if not (np.isfinite(want).all() and (want > 0).all()):
            raise ConfigError(f"{cannot}: the coefficients of prod(s - p) {_show_poles(want)}, "
                              f"which are the gains, under- or overflow")
        gain_error = float(np.max(np.abs(k - want) / want))
        if gain_error > GAIN_RTOL:
            raise ConfigError(f"{cannot}: python-control's gains {_show_poles(k)} differ by "
                              f"{gain_error:.2g} (relative) from the coefficients of "
                              f"prod(s - p) {_show_poles(want)}")
        back = closed_loop_poles(k)
        if not np.isfinite(back).all() or _mismatch(back, poles) > PLACEMENT_RTOL:
            raise ConfigError(f"{cannot}: their gains {_show_poles(k)} give back the "
                              f"closed-loop poles {_show_poles(back)}")
    return tuple(float(v) for v in k)


def rk4_amplification(h_lambda: np.ndarray) -> np.ndarray:
    """|R(h lambda)| of classical RK4, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24."""
    z = np.asarray(h_lambda, dtype=complex)
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def closed_loop_poles(k: Sequence[float]) -> np.ndarray:
    """Eigenvalues of A - B K for the integrator chain of len(k).

    ConfigError unless ``k`` is one or more finite numbers.
    """
    try:
        gains = tuple(float(v) for v in k)
    except (TypeError, ValueError):
        raise ConfigError(f"gains K must be numbers, got {show(k)}") from None
    if not gains or not all(math.isfinite(v) for v in gains):
        raise ConfigError(f"gains K must be one or more finite numbers, got {list(gains)}")
    return _closed_loop_poles(gains).copy()


@functools.lru_cache(maxsize=1024)
def _closed_loop_poles(k: tuple[float, ...]) -> np.ndarray:
    a, b = integrator_chain(len(k))
    return np.linalg.eigvals(a - b @ np.asarray(k, dtype=float).reshape(1, -1))


PAPER_GAINS = StateFeedbackGains.from_k([[81.0, 108.0, 54.0, 12.0]] * 3 + [[6.0, 9.0]])
"""Section IV: K_x = K_y = K_z = [81 108 54 12] ((s + 3)^4) and K_psi = [6 9] on [psi, psi'].

K_psi is applied literally, so the yaw loop is s^2 + 9 s + 6; Table I's psi IAE 2.3562 =
1.5 * pi/2 is exactly that loop's IAE from an error of pi/2 (its IAE is 9/6 of the initial error).
"""


def eso_gains(order: int, omega: float) -> np.ndarray:
    """Bandwidth-parameterized ESO gains, eqs. (22)-(25): beta_i = C(n, i) omega^i, i = 1..n."""
    order = check_int("ESO order", order, minimum=1)
    if isinstance(omega, bool) or not isinstance(omega, numbers.Real) or not (
            math.isfinite(omega) and omega > 0):
        raise ConfigError(f"ESO bandwidth omega must be a positive finite number [rad/s], "
                          f"got {show(omega)}")
    omega = float(omega)
    try:
        beta = np.array([math.comb(order, i) * omega ** i for i in range(1, order + 1)])
    except OverflowError:
        beta = np.array([math.inf])
    if not np.isfinite(beta).all():
        raise ConfigError(f"ESO bandwidth omega = {omega:g} rad/s overflows the ESO gains "
                          f"C(n, i) omega^i of order {order}")
    return beta


def eso_error_matrix(beta: Sequence[float]) -> np.ndarray:
    """Matrix of the estimation-error dynamics (20)-(21): e' = A_e e (disturbance rate zero)."""
    n = len(beta)
    a = np.diag(np.ones(n - 1), 1)
    a[:, 0] -= np.asarray(beta, dtype=float)
    return a

