"""Disturbance block ``sines-wind``: the sines of :mod:`quadeso.blocks.disturbance` plus wind.

The forces and torques of the scenario's disturbance (constants and sums of sines) are those
of the ``sines`` block, computed by its functions from the same record fields.  To them this
block adds the aerodynamic drag of :mod:`quadeso.wind`: the air velocity is the steady wind
plus Dryden turbulence plus 1-cosine gusts, and the drag acts on the velocity of the plant
state relative to the air.  The drag depends on the state, so the force is written at every
call.  The turbulence advances once per RK4 step, at :func:`begin_step`, driven by the block's
own generator (:mod:`quadeso.rng`), seeded from the run's seed.
"""

from __future__ import annotations

import math

import numpy as np

from quadeso import rng
from quadeso._jit import jit_inline
from quadeso.blocks import disturbance as sines
from quadeso.blocks.disturbance import N_CHANNELS, OUTPUT
from quadeso.signal_names import SignalInfo
from quadeso.turbulence import discretize, dryden_advance, dryden_output, dryden_start
from quadeso.wind import MAX_GUSTS, Wind

KIND = "disturbance"
NAME = "sines-wind"

STATE: tuple[SignalInfo, ...] = ()
N_STATE = 0
STREAM = 2
"""Stream number of the turbulence's random numbers (the sensors draw from stream 1)."""

PARAMS_DTYPE = np.dtype([*sines.PARAMS_DTYPE.descr,
    ("mean", "f8", (3,)),                   # steady wind [m/s], earth frame
    ("drag_linear", "f8", (3,)),            # c1 [N s/m]
    ("drag_quadratic", "f8", (3,)),         # c2 [N s^2/m^2]
    ("heading", "f8", (2,)),                # cos, sin of the mean wind's direction
    ("turbulent", "i8"),                    # 1: Dryden turbulence
    ("ad", "f8", (3, 2, 2)),                # Dryden filter at the RK4 step
    ("chol", "f8", (3, 2, 2)),
    ("c", "f8", (3, 2)),
    ("p0chol", "f8", (3, 2, 2)),
    ("n_gusts", "i8"),
    ("gust_start", "f8", (MAX_GUSTS,)),     # [s]
    ("gust_duration", "f8", (MAX_GUSTS,)),  # [s]
    ("gust_peak", "f8", (MAX_GUSTS, 3)),    # [m/s], earth frame
    ("seed", "i8"),                         # the run's seed (0..2^63-1)
])

WORK_DTYPE = np.dtype([*sines.WORK_DTYPE.descr,
    ("turb", "f8", (6,)),                   # Dryden filter state
    ("tmp", "f8", (6,)),
    ("noise", "f8", (6,)),
    ("steps", "i8"),                        # grid points seen by begin_step
    ("gust_uvw", "f8", (3,)),               # turbulence velocity, mean-wind frame [m/s]
    ("turb_earth", "f8", (3,)),             # turbulence velocity, earth frame [m/s]
    ("rng", "u8", (rng.N_STATE,)),          # the turbulence generator's state
])


def pack(disturbance, wind: Wind, rate: bool = True, step: float = 0.0,
         seed: int = 0) -> np.ndarray:
    """The 0-d parameter record of ``disturbance`` (see the ``sines`` block) and ``wind``.

    ``step`` [s] is the RK4 step, at which the turbulence filter is discretized; ``seed``
    (0..2^63-1) seeds the turbulence of the run.
    """
    base = sines.pack(disturbance, rate, step)
    rec = np.zeros((), dtype=PARAMS_DTYPE)
    for name in sines.PARAMS_DTYPE.names:
        rec[name] = base[name]
    rec["mean"] = wind.mean
    rec["drag_linear"] = wind.drag_linear
    rec["drag_quadratic"] = wind.drag_quadratic
    rec["heading"] = (math.cos(wind.heading), math.sin(wind.heading))
    rec["seed"] = seed
    if wind.turbulence is not None and step > 0:
        f = discretize(wind.turbulence, wind.speed, step)
        rec["turbulent"] = 1
        rec["ad"], rec["chol"], rec["c"], rec["p0chol"] = f.ad, f.chol, f.c, f.p0chol
    rec["n_gusts"] = len(wind.gusts)
    for i, g in enumerate(wind.gusts):
        rec["gust_start"][i] = g.start
        rec["gust_duration"][i] = g.duration
        rec["gust_peak"][i] = g.peak
    return rec


@jit_inline
def _draw(w) -> None:
    noise = w["noise"]
    for i in range(6):
        noise[i] = rng.normal(w["rng"])


@jit_inline
def _turbulence_to_earth(p, w) -> None:
    out = w["gust_uvw"]
    dryden_output(p["c"], w["turb"], out)
    c, s = p["heading"][0], p["heading"][1]
    earth = w["turb_earth"]
    earth[0] = c * out[0] - s * out[1]
    earth[1] = s * out[0] + c * out[1]
    earth[2] = out[2]


@jit_inline
def init_work(p, w) -> None:
    """Prepare the zeroed scratch record ``w``: the sines' plan, a stationary turbulence start."""
    sines.init_work(p, w)
    rng.seed(w["rng"], p["seed"], STREAM)
    if p["turbulent"]:
        _draw(w)
        dryden_start(p["p0chol"], w["noise"], w["turb"])
        _turbulence_to_earth(p, w)


@jit_inline
def begin_step(t: float, p, w) -> None:
    """The loop is at a grid point: anchor the sines; advance the turbulence by one step."""
    sines.begin_step(t, p, w)
    if p["turbulent"]:
        if w["steps"] > 0:
            _draw(w)
            dryden_advance(p["ad"], p["chol"], w["noise"], w["turb"], w["tmp"])
            _turbulence_to_earth(p, w)
        w["steps"] += 1


@jit_inline
def evaluate(t: float, x: np.ndarray, p, w, force: np.ndarray, torque: np.ndarray,
             v_dist: np.ndarray, force_dot: np.ndarray, wind: np.ndarray) -> None:
    """Write the disturbance at time ``t`` and plant state ``x``.

    Outputs as the ``sines`` block's, the force including the drag; ``wind`` (3,) is the air
    velocity [m/s], earth frame.
    """
    if w["time"] != t:
        sines.update(t, p, w)
    value, rate = w["value"], w["rate"]
    for i in range(3):
        wind[i] = p["mean"][i] + w["turb_earth"][i]
    for g in range(p["n_gusts"]):
        tau = (t - p["gust_start"][g]) / p["gust_duration"][g]
        if 0.0 <= tau <= 1.0:
            shape = 0.5 * (1.0 - math.cos(2.0 * math.pi * tau))
            for i in range(3):
                wind[i] += shape * p["gust_peak"][g, i]
    rx, ry, rz = x[1] - wind[0], x[3] - wind[1], x[5] - wind[2]
    speed = math.sqrt(rx * rx + ry * ry + rz * rz)
    c1, c2 = p["drag_linear"], p["drag_quadratic"]
    drag = (-(c1[0] + c2[0] * speed) * rx, -(c1[1] + c2[1] * speed) * ry,
            -(c1[2] + c2[2] * speed) * rz)
    sines.write_channels(p["entry"], value, rate, drag[0], drag[1], drag[2], force, torque,
                         v_dist, force_dot)


__all__ = ["N_CHANNELS", "OUTPUT", "PARAMS_DTYPE", "begin_step", "evaluate", "init_work",
           "pack"]
