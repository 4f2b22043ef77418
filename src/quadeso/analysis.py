"""Quantities derived from a scenario or a result after the fact (never inside the loop).

The lumped disturbance d_j = y_j^(r_j) - v_j of eq. (14) is what the ESO estimates: the true
highest output derivative minus the controller's linearized input.  It is defined for
controllers with a linearized input (feedback linearization) and computed here from recorded
states and signals with the paper's model and the *true* plant parameters.
"""

from __future__ import annotations

from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from quadeso.blocks.plant import X
from quadeso.disturbances import DisturbanceEntry
from quadeso.dynamics import output_highest_derivatives, plant_derivative, translational_derivatives
from quadeso.states import N_STATES, S

if TYPE_CHECKING:
    from quadeso.scenario import Scenario

_PLANT_TO_EXTENDED = (S.X, S.VX, S.Y, S.VY, S.Z, S.VZ, S.PHI, S.DPHI, S.THETA, S.DTHETA, S.PSI,
                      S.DPSI)


def extended_state(x_plant: np.ndarray, zeta: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Extended state of eq. (9), (..., 14), from the plant state and the dynamic extension."""
    x_plant = np.asarray(x_plant, dtype=float)
    out = np.zeros((*x_plant.shape[:-1], N_STATES))
    out[..., list(_PLANT_TO_EXTENDED)] = x_plant
    out[..., S.ZETA] = zeta
    out[..., S.XI] = xi
    return out


def force_derivative(scenario: Scenario, t: np.ndarray | float, order: int) -> np.ndarray:
    """Order-th time derivative of the force on the plant, (..., 3) [N/s^order]."""
    t = np.asarray(t, dtype=float)
    if scenario.disturbance.entry is not DisturbanceEntry.FORCE:
        return np.zeros((*t.shape, 3))
    return np.moveaxis(np.asarray(scenario.disturbance(t, order))[:3], 0, -1)


def true_output_derivatives_at(scenario: Scenario, t: float) -> np.ndarray:
    """[q, q', q'', q'''] (x, y, z rows) and [psi, psi', 0, 0] at the initial state, (4, 4)."""
    from quadeso.blocks.plant import initial_state

    x0 = initial_state(scenario.initial.position, scenario.initial.yaw)
    x_ext = extended_state(x0, scenario.context.thrust, 0.0)
    p = scenario.plant.to_array()
    w = np.zeros((4, 4))
    w[:3] = translational_derivatives(x_ext, force_derivative(scenario, t, 0),
                                      force_derivative(scenario, t, 1), p)
    w[3, 0], w[3, 1] = x0[X.PSI], x0[X.DPSI]
    return w


def lumped_disturbance(scenario: Scenario, t: np.ndarray, x_plant: np.ndarray,
                       zeta: np.ndarray, xi: np.ndarray, u1_ddot: np.ndarray, u: np.ndarray,
                       force: np.ndarray, torque: np.ndarray, v: np.ndarray) -> np.ndarray:
    """D = [x'''', y'''', z'''', psi''] - v at each row, (n, 4).

    Parameters are time series of length n: plant states (n, 12), dynamic extension zeta, xi
    and its input u1_ddot (n,), applied thrust and torques u (n, 4), force and torque on the
    plant (n, 3), linearized input v (n, 4).
    """
    p = scenario.plant.to_array()
    force_ddot = force_derivative(scenario, t, 2)
    x_ext = extended_state(x_plant, zeta, xi)
    out = np.empty((len(t), 4))
    for i in range(len(t)):
        u_bar = np.array([u1_ddot[i], u[i, 1], u[i, 2], u[i, 3]])
        dx = plant_derivative(x_ext[i], u_bar, force[i], torque[i], p)
        out[i] = output_highest_derivatives(x_ext[i], dx, force_ddot[i], p) - v[i]
    return out


def lumped_disturbance_at(scenario: Scenario, t: float, z: np.ndarray, s: np.ndarray,
                          sig: np.ndarray, kernel: ModuleType) -> np.ndarray:
    """D at one point of the loop, from its state (z, s) and its signals ``sig`` (N_SIG,)."""
    x = z[:kernel.NP]
    xc = (s if kernel.SAMPLED else z)[kernel.OC:kernel.OC + kernel.NC]
    aux = sig[kernel.SIG_AUX:kernel.SIG_AUX + kernel.NAUX]
    u = sig[kernel.SIG_U:kernel.SIG_U + 4]
    return lumped_disturbance(
        scenario, np.array([t]), x[None], np.array([xc[0]]), np.array([xc[1]]),
        np.array([aux[0]]), u[None], sig[None, kernel.SIG_FORCE:kernel.SIG_FORCE + 3],
        sig[None, kernel.SIG_TORQUE:kernel.SIG_TORQUE + 3],
        sig[None, kernel.SIG_V:kernel.SIG_V + 4])[0]
