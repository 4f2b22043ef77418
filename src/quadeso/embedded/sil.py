"""Software in the loop: quadeso's sampled loop with the exported C step in place of its own.

:func:`compile_library` builds an export folder with the system C compiler into a shared
library; :class:`CController` loads it with ctypes and calls ``quadeso_init`` and
``quadeso_step`` on numpy buffers whose dtypes are the structs' mirrors
(:class:`quadeso.embedded.export.ControllerCode`), after checking that every struct has the
size the mirror says.  :func:`simulate_with_code` runs a scenario with the plant, actuation,
sensing, disturbance and reference of the compiled loop and the C code as controller and
estimator: the loop's RK4 driver runs as Python (as the ``reference`` engine does), and its
control sample calls the C step, which runs with the parameters compiled into it
(``quadeso_default_params``).
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import math
import os
import shutil
import subprocess
import types
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.embedded.export import (
    HEADER,
    PARAMS,
    SOURCE,
    ControllerCode,
    ExportError,
    copy_record,
    interface_sizes,
)
from quadeso.output import atomic_write

LIBRARY_STEM = "libquadeso_controller"
MANIFEST = "quadeso_export.json"
STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
"""Warnings the exported code must compile without."""
HOST_FLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off")
"""The host build of the software-in-the-loop run: no fused multiply-adds, as numba."""
WRITTEN = ("y", "chain", "w_hat", "d_hat", "has", "cmd", "v", "aux", "u_lim", "v_app")
"""Bus fields a control sample writes (copied from the C state into the loop's bus; the
actuation's work, which its limits write and the plant side reads, is copied too)."""


def compiler() -> str:
    """The C compiler: ``$CC``, else ``cc``, else ``gcc`` (ExportError if none)."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and shutil.which(name):
            return shutil.which(name)
    raise ExportError("no C compiler found (set CC, or install cc/gcc) for the "
                      "software-in-the-loop run")


def first_error(done: subprocess.CompletedProcess, default: str) -> str:
    """The first line a failed compiler run printed (errors, else output), or ``default``."""
    lines = (done.stderr or done.stdout).strip().splitlines()
    return lines[0] if lines else default


def compile_library(folder: str | Path, cc: str | None = None) -> Path:
    """Build the export in ``folder`` into ``folder/libquadeso_controller_HASH.so``.

    HASH is that of the sources and flags: a process loads a library once per path, so an
    edited or regenerated export gets a library of its own name.
    """
    folder = Path(folder)
    for name in (HEADER, SOURCE, PARAMS):
        if not (folder / name).is_file():
            raise ExportError(f"{folder} holds no {name}: not a folder 'quadeso export' wrote")
    cc = cc or compiler()
    digest = hashlib.sha256(" ".join([cc, *STRICT_FLAGS, *HOST_FLAGS]).encode())
    for name in (HEADER, SOURCE, PARAMS):
        digest.update((folder / name).read_bytes())
    out = folder / f"{LIBRARY_STEM}_{digest.hexdigest()[:16]}.so"
    if out.is_file():
        return out

    def build(tmp: Path) -> None:
        cmd = [cc, *STRICT_FLAGS, *HOST_FLAGS, "-o", str(tmp), SOURCE, PARAMS, "-lm"]
        done = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
        if done.returncode != 0:
            raise ExportError(f"{Path(cc).name} could not build {folder}: "
                              + first_error(done, f"exit code {done.returncode}"))

    # The library appears under its name complete or not at all (also on Ctrl-C).
    return atomic_write(out, build)


class CController:
    """The exported controller of a folder, loaded with ctypes.

    Parameters
    ----------
    library : path
        The shared library (:func:`compile_library`).
    code : ControllerCode
        The generated code of the same scenario and precision (for the struct mirrors).
    """

    def __init__(self, library: str | Path, code: ControllerCode) -> None:
        self.code = code
        self.lib = ctypes.CDLL(str(Path(library).resolve()))
        self.lib.quadeso_sizeof.restype = ctypes.c_int64
        self.lib.quadeso_sizeof.argtypes = [ctypes.c_int64]
        for k, name in enumerate(("params", "state", "measurement", "reference", "command")):
            size = self.lib.quadeso_sizeof(k)
            if size != code.mirror[name].itemsize:
                raise ExportError(f"the library's quadeso_{name} has {size} bytes, quadeso's "
                                  f"mirror {code.mirror[name].itemsize}: the folder's code "
                                  f"is not of this scenario and precision")
        for fn in (self.lib.quadeso_init, self.lib.quadeso_step):
            fn.restype = ctypes.c_int
        self.lib.quadeso_init.argtypes = [ctypes.c_void_p] * 2
        self.lib.quadeso_step.argtypes = [ctypes.c_void_p] * 5
        blob = (ctypes.c_ubyte * code.mirror["params"].itemsize).in_dll(
            self.lib, "quadeso_default_params")
        self.params = np.frombuffer(blob, dtype=code.mirror["params"], count=1)[0]
        self._params_address = ctypes.addressof(blob)

    def new_state(self) -> np.ndarray:
        """A fresh state (``quadeso_init``), as a (1,)-array of the state's mirror."""
        state = np.zeros(1, dtype=self.code.mirror["state"])
        self.lib.quadeso_init(self._params_address, state.ctypes.data)
        return state

    def step(self, state: np.ndarray, measurement: np.ndarray, reference: np.ndarray,
             command: np.ndarray) -> int:
        """One control sample on (1,)-arrays of the mirrors; returns the status code."""
        return self.lib.quadeso_step(self._params_address, state.ctypes.data,
                                     measurement.ctypes.data, reference.ctypes.data,
                                     command.ctypes.data)


def write_manifest(folder: str | Path, scenario: Any, code: ControllerCode) -> Path:
    """``quadeso_export.json``: the exported scenario and precision (what SIL runs)."""
    from quadeso import __version__
    from quadeso.export import write_json
    from quadeso.scenario_file import scenario_to_dict

    return write_json({"quadeso_version": __version__, "label": code.label,
                       "precision": code.precision.value, "sizes": code.sizes,
                       "scenario": scenario_to_dict(scenario)}, Path(folder) / MANIFEST)


def load_export(folder: str | Path, cc: str | None = None) -> tuple[Any, CController]:
    """(the exported scenario, its C controller built from the folder's files)."""
    from quadeso.embedded.export import generate
    from quadeso.scenario_file import scenario_from_dict

    folder = Path(folder)
    path = folder / MANIFEST
    if not path.is_file():
        raise ExportError(f"{folder} holds no {MANIFEST}: not a folder 'quadeso export' wrote")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ExportError(f"{path}: cannot be read: {err}") from None
    scenario = scenario_from_dict(manifest["scenario"])
    code = generate(scenario, manifest["precision"])
    return scenario, CController(compile_library(folder, cc), code)


def state_difference(a: Any, b: Any) -> float:
    """Largest |state difference| of two runs of one scenario, grid point by grid point.

    inf when the runs stored different numbers of points (one stopped earlier), NaN when
    neither stored any.
    """
    if len(a.t) != len(b.t):
        return math.inf
    return float(np.abs(a.states - b.states).max()) if len(a.t) else math.nan


def simulate_with_code(scenario: Any, controller: CController, progress: Any = None,
                       recorder: tuple[list, list] | None = None):
    """Run ``scenario`` with ``controller`` (C) as its controller and estimator.

    The scenario must have the composition the code was exported from (its blocks, sizes
    and control period; ExportError otherwise).  With ``recorder`` = (inputs, outputs), each
    sample appends its (measurement, reference) structs as bytes to ``inputs`` and its
    command, xc and xe (as floats) to ``outputs``.  Returns the
    :class:`~quadeso.result.SimulationResult` (engine ``"sil"``).
    """
    from quadeso.compose import composition
    from quadeso.kernel.build import kernel_for
    from quadeso.simulate import simulate_driven

    code = controller.code
    if not scenario.sampled:
        raise ExportError("software in the loop runs the sampled loop: give a control_rate")
    kernel = kernel_for(composition(scenario))
    sizes = interface_sizes(kernel)
    if sizes != code.sizes:
        raise ExportError(f"the scenario's loop has sizes {sizes}, the exported code "
                          f"{code.sizes}: export this scenario's controller")
    period = float(controller.params["period"])
    if abs(period - scenario.sample_period) > 1e-6 * period:  # float32 rounds it
        raise ExportError(f"the exported code samples every {period:g} s, the scenario every "
                          f"{scenario.sample_period:g} s")
    nc, ne = kernel.NC, kernel.NE
    mirror = code.mirror
    real = mirror["command"]["u"].base

    def driver(kernel: types.ModuleType):
        state = controller.new_state()
        meas = np.zeros(1, dtype=mirror["measurement"])
        ref = np.zeros(1, dtype=mirror["reference"])
        cmd = np.zeros(1, dtype=mirror["command"])
        m, r, c_state = meas[0], ref[0], state[0]

        def controller_step(t, first, xm, att_m, oracle, fresh, ref_now, v_dist, xc, xe, h, pa,
                            pe, pc, wa, we, wc, bus):
            m["t"] = t
            m["state"] = xm
            m["attitude_trig"] = att_m
            m["oracle"][:len(oracle)] = oracle
            m["fresh"] = fresh
            m["v_dist"] = v_dist
            r["r"] = ref_now
            if recorder is not None:
                recorder[0].append((meas.tobytes(), ref.tobytes()))
            status = controller.step(state, meas, ref, cmd)
            if recorder is not None:
                recorder[1].append(np.concatenate([
                    cmd.view(real).astype(float), c_state["xc"].astype(float),
                    c_state["xe"].astype(float)]))
            signals = c_state["signals"]
            for name in WRITTEN:
                bus[name] = signals[name]
            # The actuation's limits of the command are the plant side's too (its work).
            copy_record(wa, c_state["actuation_work"])
            xc[:] = c_state["xc"][:nc]
            xe[:] = c_state["xe"][:ne]
            return status

        scope = dict(vars(kernel))
        scope["controller_step"] = controller_step
        sample = kernel.sample_into.py_func
        scope["sample_into"] = types.FunctionType(sample.__code__, scope, sample.__name__,
                                                  sample.__defaults__)
        integrate = kernel.integrate.py_func
        return types.FunctionType(integrate.__code__, scope, integrate.__name__,
                                  integrate.__defaults__)

    return simulate_driven(scenario, driver, "sil", progress=progress)


__all__ = [
    "LIBRARY_STEM",
    "MANIFEST",
    "STRICT_FLAGS",
    "CController",
    "compile_library",
    "compiler",
    "load_export",
    "simulate_with_code",
    "state_difference",
    "write_manifest",
]
