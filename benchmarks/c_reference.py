"""Hand-written C version of ``quadeso.closed_loop.integrate`` (stride 0), called through ctypes.

For a side-by-side speed benchmark: how fast would hand-written C be?  See benchmarks/c/README.md.

    from benchmarks import c_reference        # or: import c_reference from benchmarks/
    out = c_reference.run(config.pack())       # {"status", "steps_done", "z", "max_err"}
    seconds = c_reference.time_run(config.pack(), repeats=20)

The scenario record is flattened here into one float64 and one int64 array whose layout is
documented at the top of benchmarks/c/closed_loop.c; the thresholds are taken from quadeso and
passed in, and the C file's layout and code constants are checked against quadeso's on load.
"""

from __future__ import annotations

import ctypes
import hashlib
import pathlib
import shutil
import statistics
import subprocess
import time

import numpy as np

from quadeso import closed_loop as cl
from quadeso import dynamics as dyn
from quadeso import params as prm
from quadeso import signals as sig
from quadeso import states as st

HERE = pathlib.Path(__file__).resolve().parent
SOURCE = HERE / "c" / "closed_loop.c"
BUILD_DIR = HERE / "c" / "build"

COMMON_FLAGS = ["-O3", "-ffp-contract=off", "-shared", "-fPIC", "-std=gnu11"]
"""No fused multiply-add, so C rounds like numba (fastmath=False); see the README."""
FLAG_SETS = (["-march=native", *COMMON_FLAGS], COMMON_FLAGS)
"""Tried in order: the first that compiles is used."""

# Scenario fields, in the order of the C double block (D_* offsets in closed_loop.c).
DOUBLE_FIELDS = ("plant", "model", "k", "g", "eso_beta", "dist_amp", "dist_freq", "dist_phase",
                 "dist_offset", "ref_amp", "ref_freq", "ref_phase", "ref_offset", "x0", "eso0",
                 "dt")
THRESHOLDS = (cl.POSITION_LIMIT, cl.RATE_LIMIT, dyn.SINGULAR_THRUST_FRACTION,
              dyn.SINGULAR_COS_ROLL)
"""Appended to the double block: D_POSITION_LIMIT, D_RATE_LIMIT, D_SING_THRUST, D_SING_COS."""
INT_FIELDS = ("feedforward", "compensate", "feedback", "entry", "eso_order", "n_steps")

_LIB: ctypes.CDLL | None = None
_LIB_PATH: pathlib.Path | None = None
_LIB_FLAGS: list[str] | None = None


def _field_sizes(names) -> list[int]:
    return [int(np.prod(cl.SCENARIO_DTYPE[name].shape, dtype=int)) for name in names]


def _offsets(names) -> dict[str, int]:
    out, pos = {}, 0
    for name, size in zip(names, _field_sizes(names), strict=True):
        out[name] = pos
        pos += size
    return out


def _expected_layout() -> list[int]:
    """What qe_layout must report, computed from quadeso's own constants."""
    d = _offsets(DOUBLE_FIELDS)
    n_double = sum(_field_sizes(DOUBLE_FIELDS))
    i = _offsets(INT_FIELDS)
    n_int = sum(_field_sizes(INT_FIELDS))
    return [
        n_double + len(THRESHOLDS), n_int, cl.N_Z, st.N_STATES, st.N_AXES, st.N_DIST_CHANNELS,
        prm.N_PARAMS, sig.MAX_TERMS, cl.MAX_ESO_ORDER,
        cl.Z_PLANT, cl.Z_ESO, cl.Z_QUAD,
        *(d[name] for name in DOUBLE_FIELDS),
        n_double, n_double + 1, n_double + 2, n_double + 3,
        *(i[name] for name in INT_FIELDS),
        cl.FEEDBACK_TRUE, cl.FEEDBACK_NOMINAL, cl.FEEDBACK_ESTIMATED, cl.ENTRY_FORCE,
        cl.ENTRY_LINEARIZED,
        dyn.STATUS_OK, dyn.STATUS_SINGULAR_THRUST, dyn.STATUS_SINGULAR_ROLL,
        dyn.STATUS_DIVERGED, dyn.STATUS_NONFINITE,
    ]


def _compile(flags: list[str], target: pathlib.Path) -> subprocess.CompletedProcess:
    tmp = target.with_suffix(".tmp.so")
    cmd = ["gcc", *flags, "-o", str(tmp), str(SOURCE), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode == 0:
        tmp.replace(target)
    else:
        tmp.unlink(missing_ok=True)
    return proc


def build(force: bool = False) -> pathlib.Path:
    """Compile closed_loop.c into BUILD_DIR (cached by source and flags); return the .so path.

    Tries ``-march=native`` first and falls back to the portable flags if that fails.
    """
    global _LIB_FLAGS
    if shutil.which("gcc") is None:
        raise RuntimeError("gcc not found on PATH")
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    gitignore = BUILD_DIR / ".gitignore"
    if not gitignore.exists():
        gitignore.write_text("*\n")
    source = SOURCE.read_bytes()
    errors = []
    for flags in FLAG_SETS:
        key = hashlib.sha256(source + " ".join(flags).encode()).hexdigest()[:16]
        target = BUILD_DIR / f"closed_loop_{key}.so"
        if target.exists() and not force:
            _LIB_FLAGS = flags
            return target
        proc = _compile(flags, target)
        if proc.returncode == 0:
            _LIB_FLAGS = flags
            return target
        errors.append(f"gcc {' '.join(flags)}:\n{proc.stderr}")
    raise RuntimeError("could not compile " + str(SOURCE) + "\n" + "\n".join(errors))


def build_flags() -> list[str]:
    """The gcc flags of the library in use."""
    _library()
    return list(_LIB_FLAGS or [])


def _library() -> ctypes.CDLL:
    global _LIB, _LIB_PATH
    if _LIB is None:
        path = build()
        lib = ctypes.CDLL(str(path))
        i64p = np.ctypeslib.ndpointer(np.int64, flags="C_CONTIGUOUS")
        f64p = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")
        lib.qe_integrate.restype = ctypes.c_int64
        lib.qe_integrate.argtypes = [f64p, i64p, i64p, f64p, f64p]
        lib.qe_layout.restype = ctypes.c_int64
        lib.qe_layout.argtypes = [i64p, ctypes.c_int64]
        buf = np.zeros(256, dtype=np.int64)
        count = lib.qe_layout(buf, buf.size)
        got = buf[:count].tolist()
        expected = _expected_layout()
        if got != expected:
            raise RuntimeError(f"layout of {SOURCE.name} does not match quadeso:\n"
                               f"  C:       {got}\n  quadeso: {expected}")
        _LIB, _LIB_PATH = lib, path
    return _LIB


def pack_scenario(sc) -> tuple[np.ndarray, np.ndarray]:
    """The (double, int64) blocks qe_integrate reads, from one SCENARIO_DTYPE record."""
    doubles = [np.asarray(sc[name], dtype=np.float64).ravel() for name in DOUBLE_FIELDS]
    doubles.append(np.asarray(THRESHOLDS, dtype=np.float64))
    ints = [np.asarray(sc[name], dtype=np.int64).ravel() for name in INT_FIELDS]
    return (np.ascontiguousarray(np.concatenate(doubles)),
            np.ascontiguousarray(np.concatenate(ints)))


def _call(lib, dp, ip, steps, z, max_err) -> int:
    return int(lib.qe_integrate(dp, ip, steps, z, max_err))


def run(sc) -> dict:
    """Integrate one scenario in C; same meaning as ``integrate(sc, 0, empty, empty)``."""
    lib = _library()
    dp, ip = pack_scenario(sc)
    steps = np.zeros(1, dtype=np.int64)
    z = np.zeros(cl.N_Z)
    max_err = np.zeros(st.N_AXES)
    status = _call(lib, dp, ip, steps, z, max_err)
    return {"status": status, "steps_done": int(steps[0]), "z": z, "max_err": max_err}


def time_run(sc, repeats: int) -> float:
    """Median wall time [s] of one C integration (perf_counter around the ctypes call).

    The scenario is flattened once, outside the timed region; one untimed call warms caches.
    """
    lib = _library()
    dp, ip = pack_scenario(sc)
    steps = np.zeros(1, dtype=np.int64)
    z = np.zeros(cl.N_Z)
    max_err = np.zeros(st.N_AXES)
    fn = lib.qe_integrate
    fn(dp, ip, steps, z, max_err)
    times = []
    for _ in range(max(1, int(repeats))):
        t0 = time.perf_counter()
        fn(dp, ip, steps, z, max_err)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


if __name__ == "__main__":
    from quadeso.experiments import experiment_config

    sc = experiment_config("hover", "sf-eso").pack()
    print(build(), build_flags())
    print(run(sc))
    print(f"{time_run(sc, 20) * 1e3:.3f} ms")
