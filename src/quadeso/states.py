"""The paper's extended state (9) and the names of its outputs, written once.

The extended state is the 14-dimensional state of eq. (9) in the paper's order: the plant's 12
states with the thrust zeta and its rate xi (the dynamic extension (8)) after the velocities.
quadeso's loop keeps the 12 in the plant block (:class:`quadeso.blocks.plant.X`) and (zeta, xi)
in the feedback-linearization controller; the paper's model (:mod:`quadeso.dynamics`) and the
analysis of results use this layout.  Positions are in the earth-fixed frame F_e (z up); the
attitude is given by the Euler angles roll phi, pitch theta and yaw psi of the body frame F_b,
which the paper's model (4)-(6) treats as having the body angular accelerations as second
derivatives.
"""

from __future__ import annotations

from enum import IntEnum


class S(IntEnum):
    """Index of each plant state in the extended state vector x of eq. (9)."""

    X = 0  #: position x [m], earth frame
    VX = 1  #: velocity dx/dt [m/s]
    Y = 2  #: position y [m]
    VY = 3  #: velocity dy/dt [m/s]
    Z = 4  #: position z [m], up
    VZ = 5  #: velocity dz/dt [m/s]
    ZETA = 6  #: thrust zeta = u1 [N], along body z
    XI = 7  #: thrust rate xi = dzeta/dt [N/s]
    PHI = 8  #: roll angle phi [rad]
    DPHI = 9  #: roll rate dphi/dt [rad/s]
    THETA = 10  #: pitch angle theta [rad]
    DTHETA = 11  #: pitch rate [rad/s]
    PSI = 12  #: yaw angle psi [rad]
    DPSI = 13  #: yaw rate [rad/s]


N_STATES = 14

AXES: tuple[str, ...] = ("x", "y", "z", "psi")
"""The four controlled outputs h = [x, y, z, psi] of eq. (9), in this order everywhere."""

N_AXES = 4
N_TRANSLATIONAL = 3
RELATIVE_DEGREE: tuple[int, ...] = (4, 4, 4, 2)
"""Relative degree of each output after the thrust is delayed by the double integrator (8)."""

AXIS_UNITS: tuple[str, ...] = ("m", "m", "m", "rad")
"""Unit of each output; its r-th derivative (the linearized input v) has unit/s^r."""

DISTURBANCE_CHANNELS: tuple[str, ...] = ("Tx", "Ty", "Tz", "Tphi", "Ttheta", "Tpsi")
"""External disturbance channels: forces [N] in the earth frame, then torques [N m]."""
