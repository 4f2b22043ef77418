"""Sensing block ``sensors``: noisy measurements at their own rates (see :mod:`quadeso.sensors`).

Called once per control sample (sampled execution).  Each quantity is refreshed every
``k``-th call and held in between:

* position: true position plus white Gaussian noise; velocity: difference of the last two
  position samples over their period (zero until there are two);
* Euler angles: true angles plus noise;
* body rates (p, q, r) = W(eta) eta' of the ZYX Euler angles, plus noise and bias; the
  measured Euler-angle rates are W(eta_m)^-1 (p, q, r)_m with the measured angles.

The oracle (external force, its rate, mass and gravity) is passed as by the ideal block; a
scenario with sensors refuses the controllers that read it.  The noise comes from the block's
own generator (:mod:`quadeso.rng`, stream :data:`STREAM`), seeded from the run's seed.
"""

from __future__ import annotations

import math

import numpy as np

from quadeso import rng
from quadeso._jit import jit_inline
from quadeso.blocks.sensing import N_ORACLE, ORACLE, write_oracle
from quadeso.sensors import Sensors
from quadeso.signal_names import SignalInfo

KIND = "sensing"
NAME = "sensors"

STATE: tuple[SignalInfo, ...] = ()
N_STATE = 0
STREAM = 1
"""Stream number of the sensor noise (other blocks draw from other streams of the seed)."""

PARAMS_DTYPE = np.dtype([
    ("position_noise", "f8"),       # [m]
    ("attitude_noise", "f8"),       # [rad]
    ("gyro_noise", "f8"),           # [rad/s]
    ("gyro_bias", "f8", (3,)),      # [rad/s] on p, q, r
    ("every", "i8", (3,)),          # control samples per update: position, attitude, gyro
    ("position_period", "f8"),      # [s] between two position samples
    ("seed", "i8"),                 # the run's seed (0..2^63-1)
])

WORK_DTYPE = np.dtype([
    ("count", "i8"),                # samples taken
    ("position", "f8", (3,)),       # [m] last position sample
    ("velocity", "f8", (3,)),       # [m/s] difference of the last two position samples
    ("angles", "f8", (3,)),         # [rad] last attitude sample
    ("rates", "f8", (3,)),          # [rad/s] last body-rate sample
    ("rng", "u8", (rng.N_STATE,)),  # the noise generator's state
])


def pack(sensors: Sensors, control_rate: float, seed: int = 0) -> np.ndarray:
    """The 0-d parameter record of ``sensors`` for a loop sampled at ``control_rate`` [Hz].

    ``seed`` (0..2^63-1) seeds the noise of the run.
    """
    rec = np.zeros((), dtype=PARAMS_DTYPE)
    rec["position_noise"] = sensors.position_noise
    rec["attitude_noise"] = sensors.attitude_noise
    rec["gyro_noise"] = sensors.gyro_noise
    rec["gyro_bias"] = sensors.gyro_bias
    rec["seed"] = seed
    every = sensors.samples_per_update(control_rate)
    rec["every"] = every
    rec["position_period"] = every[0] / control_rate
    return rec


@jit_inline
def init_work(p, w) -> None:
    """Prepare the zeroed scratch record ``w`` for a run: no sample yet, the noise seeded."""
    w["count"] = 0
    rng.seed(w["rng"], p["seed"], STREAM)


@jit_inline
def measure(t: float, x: np.ndarray, att: np.ndarray, force: np.ndarray,
            force_dot: np.ndarray, p_plant, p, w, xm: np.ndarray, att_m: np.ndarray,
            oracle: np.ndarray, fresh: np.ndarray) -> None:
    """Write the measurement of this control sample.

    Plant state ``xm`` (12,), its attitude ``att_m`` (sin, cos of the measured angles), the
    oracle (8,), and ``fresh`` (4,): for the outputs x, y, z (position) and psi (attitude),
    1.0 at a sample that brings a new value, 0.0 at one that holds the last value (see the
    estimation block's multirate option).
    """
    k = w["count"]
    every = p["every"]
    pos, vel, ang, rates = w["position"], w["velocity"], w["angles"], w["rates"]
    for j in range(3):
        fresh[j] = 1.0 if k % every[0] == 0 else 0.0
    fresh[3] = 1.0 if k % every[1] == 0 else 0.0
    if k % every[0] == 0:
        sigma = p["position_noise"]
        for i in range(3):
            sample = x[2 * i] + sigma * rng.normal(w["rng"])
            vel[i] = (sample - pos[i]) / p["position_period"] if k > 0 else 0.0
            pos[i] = sample
    if k % every[1] == 0:
        sigma = p["attitude_noise"]
        for i in range(3):
            ang[i] = x[6 + 2 * i] + sigma * rng.normal(w["rng"])
    if k % every[2] == 0:
        sf, cf, st, ct = att[0], att[1], att[2], att[3]
        dphi, dtheta, dpsi = x[7], x[9], x[11]
        true_rates = (dphi - dpsi * st, dtheta * cf + dpsi * sf * ct,
                      -dtheta * sf + dpsi * cf * ct)
        sigma = p["gyro_noise"]
        for i in range(3):
            rates[i] = true_rates[i] + p["gyro_bias"][i] + sigma * rng.normal(w["rng"])
    w["count"] = k + 1
    for i in range(3):
        att_m[2 * i] = math.sin(ang[i])
        att_m[2 * i + 1] = math.cos(ang[i])
        xm[2 * i] = pos[i]
        xm[2 * i + 1] = vel[i]
        xm[6 + 2 * i] = ang[i]
    sf, cf, ct = att_m[0], att_m[1], att_m[3]
    dtheta = cf * rates[1] - sf * rates[2]
    dpsi = (sf * rates[1] + cf * rates[2]) / ct
    xm[7] = rates[0] + att_m[2] * dpsi
    xm[9] = dtheta
    xm[11] = dpsi
    write_oracle(t, force, force_dot, p_plant, oracle)


__all__ = ["N_ORACLE", "ORACLE", "PARAMS_DTYPE", "init_work", "measure", "pack"]
