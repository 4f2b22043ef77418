"""Check the hand-written C integrator (benchmarks/c_reference.py) against quadeso's compiled core.

For every scenario: same status and steps_done, and per component group of the final state z
(plant, ESO, each metric) and of max_err, max|C - quadeso| / max(max|quadeso|, 1) < TOLERANCE.
Prints a table and exits non-zero on any mismatch.

    python benchmarks/check_c_reference.py
"""

from __future__ import annotations

import math
import pathlib
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import c_reference

from quadeso import closed_loop as cl
from quadeso import dynamics as dyn
from quadeso.config import EsoSettings, InitialCondition
from quadeso.experiments import experiment_config
from quadeso.states import N_AXES, N_STATES, S

TOLERANCE = 1e-9

GROUPS = {
    "plant": slice(cl.Z_PLANT, cl.Z_PLANT + N_STATES),
    "eso": slice(cl.Z_ESO, cl.Z_QUAD),
    "iae": slice(cl.Z_QUAD + cl.QUAD_IAE * N_AXES, cl.Z_QUAD + (cl.QUAD_IAE + 1) * N_AXES),
    "ise": slice(cl.Z_QUAD + cl.QUAD_ISE * N_AXES, cl.Z_QUAD + (cl.QUAD_ISE + 1) * N_AXES),
    "itae": slice(cl.Z_QUAD + cl.QUAD_ITAE * N_AXES, cl.Z_QUAD + (cl.QUAD_ITAE + 1) * N_AXES),
    "effort": slice(cl.Z_QUAD + cl.QUAD_EFFORT * N_AXES,
                    cl.Z_QUAD + (cl.QUAD_EFFORT + 1) * N_AXES),
}

KWARGS = ({}, {"feedback": "estimated"}, {"feedback": "nominal"},
          {"entry": "linearized-input"}, {"eso_init": "true"}, {"reference_feedforward": True})


def _modified(cfg, **fields):
    """cfg.pack() with some record fields overwritten (for states no config can express)."""
    sc = cfg.pack()
    for name, (index, value) in fields.items():
        sc[name][index] = value
    return sc


def scenarios():
    """(label, packed record, expected status or None)."""
    out = []
    for exp in ("hover", "circle"):
        for ctrl in ("sf", "sf-eso"):
            for kw in KWARGS:
                label = f"{exp} {ctrl} {kw}"
                out.append((label, experiment_config(exp, ctrl, **kw).pack(), None))
    # Brief's two extra cases.
    out.append(("hover sf-eso eso omega_psi=10",
                experiment_config("hover", "sf-eso", eso=EsoSettings(omega_psi=10.0)).pack(),
                None))
    out.append(("hover sf-eso initial thrust=0",
                experiment_config("hover", "sf-eso",
                                  initial=InitialCondition(thrust=0.0)).pack(),
                dyn.STATUS_SINGULAR_THRUST))
    # More coverage: yaw ESO + estimated feedback, largest ESO orders, model mismatch, modes
    # combined, and the other stop reasons.
    more = {
        "circle sf-eso omega_psi=10 estimated ff": dict(
            eso=EsoSettings(omega_psi=10.0), feedback="estimated", reference_feedforward=True),
        "circle sf-eso order_q=8 order_psi=8": dict(
            eso=EsoSettings(order_q=8, omega_psi=10.0, order_psi=8)),
        "hover sf estimated order_q=6 omega_psi=10": dict(
            feedback="estimated", eso=EsoSettings(order_q=6, omega_psi=10.0)),
        "circle sf-eso linearized estimated eso_init=true": dict(
            entry="linearized-input", feedback="estimated", eso_init="true"),
        "circle sf-eso model mass*1.3 izz*0.7 nominal ff": dict(
            feedback="nominal", reference_feedforward=True),
    }
    for label, kw in more.items():
        exp, ctrl = label.split()[:2]
        if "model" in label:
            base = experiment_config(exp, ctrl)
            kw = dict(kw, model=base.plant.scaled(mass=1.3, izz=0.7))
        out.append((label, experiment_config(exp, ctrl, **kw).pack(), None))
    base = experiment_config("hover", "sf-eso", duration=2.0)
    out.append(("hover sf-eso roll=pi/2 (singular roll)",
                _modified(base, x0=(S.PHI, math.pi / 2)), dyn.STATUS_SINGULAR_ROLL))
    out.append(("hover sf-eso x0=2e4 (diverged)",
                _modified(base, x0=(S.X, 2.0e4)), dyn.STATUS_DIVERGED))
    out.append(("hover sf-eso dphi0=2e4 (diverged)",
                _modified(base, x0=(S.DPHI, 2.0e4)), dyn.STATUS_DIVERGED))
    out.append(("hover sf-eso beta=1e300 (nonfinite)",
                _modified(base, eso_beta=((0, 0), 1e300)), dyn.STATUS_NONFINITE))
    out.append(("hover sf-eso mass*50 model (runaway)",
                experiment_config("hover", "sf-eso", duration=20.0,
                                  model=base.plant.scaled(mass=50.0)).pack(), None))
    return out


def compare(ref: dict, got: dict) -> dict[str, float]:
    """Relative difference per group of z, and of max_err."""
    out = {}
    for name, sl in GROUPS.items():
        a, b = got["z"][sl], ref["z"][sl]
        out[name] = _rel(a, b)
    out["max_err"] = _rel(got["max_err"], ref["max_err"])
    return out


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    if a.shape != b.shape:
        return math.inf
    both_nan = np.isnan(a) & np.isnan(b)
    diff = np.where(both_nan, 0.0, np.abs(a - b))
    if not np.all(np.isfinite(diff)):
        same = (a == b) | both_nan
        if np.all(same):
            return 0.0
        return math.inf
    scale = max(float(np.max(np.abs(b), initial=0.0)), 1.0)
    return float(np.max(diff, initial=0.0)) / scale


def main() -> int:
    empty_z = np.zeros((0, cl.N_Z))
    empty_sig = np.zeros((0, cl.N_SIG))
    rows = []
    failures = 0
    bitwise = 0
    print(f"C library: {c_reference.build()}")
    print(f"flags: {' '.join(c_reference.build_flags())}")
    print(f"{'scenario':58s} {'status':>6s} {'steps':>6s} {'worst rel diff':>14s}  result")
    for label, sc, expect in scenarios():
        status, steps, _, z, max_err = cl.integrate(sc[()], 0, empty_z, empty_sig)
        ref = {"status": int(status), "steps_done": int(steps), "z": np.asarray(z),
               "max_err": np.asarray(max_err)}
        got = c_reference.run(sc)
        got_void = c_reference.run(sc[()])  # the record form must give the same
        diffs = compare(ref, got)
        worst = max(diffs.values())
        problems = []
        if got["status"] != ref["status"]:
            problems.append(f"status C {got['status']} vs quadeso {ref['status']}")
        if got["steps_done"] != ref["steps_done"]:
            problems.append(f"steps C {got['steps_done']} vs quadeso {ref['steps_done']}")
        if expect is not None and ref["status"] != expect:
            problems.append(f"expected status {expect}, quadeso gave {ref['status']}")
        if not worst < TOLERANCE:
            bad = {k: f"{v:.2e}" for k, v in diffs.items() if not v < TOLERANCE}
            problems.append(f"z/max_err differ: {bad}")
        if not (np.array_equal(got_void["z"], got["z"], equal_nan=True)
                and got_void["status"] == got["status"]):
            problems.append("0-d array and record inputs disagree")
        if (np.array_equal(got["z"], ref["z"], equal_nan=True)
                and np.array_equal(got["max_err"], ref["max_err"], equal_nan=True)):
            bitwise += 1
        failures += bool(problems)
        rows.append((label, ref, worst, problems))
        result = "ok" if not problems else "FAIL: " + "; ".join(problems)
        print(f"{label[:58]:58s} {got['status']:6d} {got['steps_done']:6d} {worst:14.3e}  "
              f"{result}")
    print(f"\n{len(rows) - failures}/{len(rows)} scenarios agree (tolerance {TOLERANCE:g}); "
          f"{bitwise}/{len(rows)} bit-identical in z and max_err")
    if "--no-timing" not in sys.argv:
        timing()
    return 1 if failures else 0


def timing(repeats: int = 31) -> None:
    """C vs compiled quadeso for hover sf-eso (default dt, 50 s), warm medians, same process."""
    sc = experiment_config("hover", "sf-eso").pack()
    n = int(sc["n_steps"])
    empty_z = np.zeros((0, cl.N_Z))
    empty_sig = np.zeros((0, cl.N_SIG))
    rec = sc[()]
    cl.integrate(rec, 0, empty_z, empty_sig)  # compile / load from cache
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        cl.integrate(rec, 0, empty_z, empty_sig)
        times.append(time.perf_counter() - t0)
    t_numba = statistics.median(times)
    t_c = c_reference.time_run(sc, repeats)
    print(f"\ntiming, hover sf-eso, {n} RK4 steps, median of {repeats} warm calls:")
    print(f"  C (ctypes)        {t_c * 1e3:9.3f} ms  {t_c / n * 1e9:8.1f} ns/step")
    print(f"  quadeso integrate {t_numba * 1e3:9.3f} ms  {t_numba / n * 1e9:8.1f} ns/step")
    print(f"  ratio quadeso / C {t_numba / t_c:9.2f}")


if __name__ == "__main__":
    sys.exit(main())
