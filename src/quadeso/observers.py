"""The linear ESO (17)-(18) as a stand-alone observer with its state outside the object.

Use it to study or deploy the observer on its own (for example in a discrete-time loop on
hardware); the closed-loop simulator integrates the same equations in its estimation block
(``quadeso.blocks.estimation``), and a test checks that the two agree.

    eso = LinearESO(order=5, relative_degree=4, omega=70.0)
    state = eso.init(y0=0.0)
    deriv = eso.derivative(state, y, v)           # continuous time
    step = eso.discretize(dt=0.005)               # exact zero-order-hold discretization
    state = step.step(state, y, v)                # discrete time; estimates = state
    d_hat = eso.disturbance(state)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from quadeso.blocks.estimation import continuous_matrices, zoh_matrices
from quadeso.design import eso_gains
from quadeso.errors import ConfigError

if TYPE_CHECKING:
    import control


@dataclass(frozen=True)
class LinearESO:
    """Linear extended state observer of ``order`` n for an output of relative degree r.

    States: estimates of [y, y', ..., y^(r-1), d, d', ..., d^(n-r-1)], where d is the lumped
    disturbance of y^(r) = v + d.  Gains beta_i = C(n, i) omega^i place every pole of the
    estimation error at -omega, eqs. (22)-(25).

    Attributes
    ----------
    order : int
        n >= r + 1.
    relative_degree : int
        r >= 1 (4 for x, y, z and 2 for psi in the paper).
    omega : float
        Observer bandwidth [rad/s].
    """

    order: int
    relative_degree: int
    omega: float
    beta: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.relative_degree < 1 or self.order < self.relative_degree + 1:
            raise ConfigError(f"an ESO needs order >= relative degree + 1, got order "
                              f"{self.order} for relative degree {self.relative_degree}")
        object.__setattr__(self, "beta", eso_gains(self.order, self.omega))

    @property
    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of xhat' = A xhat + B [y, v]."""
        return continuous_matrices(self.order, self.relative_degree, self.omega)

    def as_statespace(self) -> control.StateSpace:
        """The observer as a python-control system, inputs [y, v], outputs all estimates."""
        import control  # imported here: it takes about 1 s to import

        a, b = self.matrices
        return control.ss(a, b, np.eye(self.order), np.zeros((self.order, 2)),
                          inputs=["y", "v"], name="eso")

    def init(self, y0: float = 0.0, derivatives: np.ndarray | None = None,
             disturbance: float = 0.0) -> np.ndarray:
        """Initial observer state: output y0, its derivatives (default zero), disturbance."""
        state = np.zeros(self.order)
        state[0] = y0
        r = self.relative_degree
        if derivatives is not None:
            derivatives = np.asarray(derivatives, dtype=float)
            if derivatives.shape != (r - 1,):
                raise ConfigError(f"need {r - 1} initial output derivatives, got "
                                  f"{derivatives.shape}")
            state[1:r] = derivatives
        state[r] = disturbance
        return state

    def derivative(self, state: np.ndarray, y: float, v: float) -> np.ndarray:
        """d(state)/dt given the measured output y and the applied linearized input v."""
        a, b = self.matrices
        return a @ state + b @ np.array([y, v])

    def disturbance(self, state: np.ndarray) -> float:
        """The lumped-disturbance estimate d_hat, eq. (19)."""
        return float(state[self.relative_degree])

    def discretize(self, dt: float) -> DiscreteESO:
        """Exact zero-order-hold discretization at sample time ``dt`` [s]."""
        if not dt > 0:
            raise ConfigError(f"sample time dt must be > 0, got {dt}")
        ad, bd = zoh_matrices(self.order, self.relative_degree, self.omega, dt)
        return DiscreteESO(self, dt, ad, bd)


@dataclass(frozen=True)
class DiscreteESO:
    """A :class:`LinearESO` sampled with a zero-order hold: state_{k+1} = Ad state_k + Bd u_k."""

    continuous: LinearESO
    dt: float
    ad: np.ndarray = field(repr=False)
    bd: np.ndarray = field(repr=False)

    def init(self, *args, **kwargs) -> np.ndarray:
        """Same as :meth:`LinearESO.init`."""
        return self.continuous.init(*args, **kwargs)

    def step(self, state: np.ndarray, y: float, v: float) -> np.ndarray:
        """State one sample later, with y and v held over the sample."""
        return self.ad @ state + self.bd @ np.array([y, v])

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of Ad; all equal exp(-omega dt)."""
        return np.linalg.eigvals(self.ad)
