"""Building an export for flight computers, and the checks of ``quadeso export --check``.

* :func:`cross_build`: the exported files compiled for a Cortex-M4F (``arm-none-eabi-gcc``,
  hard float) or for 32-bit ARM Linux (``arm-linux-gnueabihf-gcc``), with the strict C99
  warnings as errors, and the code and data sizes of the objects (``size``).
* :func:`replay_on`: the exported step run under ``qemu-arm`` on inputs recorded on the host,
  sample for sample, so that its outputs are compared on another floating-point
  implementation (ARM's VFP and its C library).
* :func:`host_timing`: the time of one ``quadeso_step`` on this machine.
* :func:`write_integration`: the Crazyflie out-of-tree controller template.
* :func:`check_export`: all of the above, with the software-in-the-loop run against the
  compiled loop, as one :class:`CheckReport`.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.embedded.export import PARAMS, SOURCE, ControllerCode, Precision
from quadeso.embedded.sil import STRICT_FLAGS, first_error

TARGETS: dict[str, dict[str, Any]] = {
    "cortex-m4f": {"cc": "arm-none-eabi-gcc", "size": "arm-none-eabi-size",
                   "flags": ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard",
                             "-mfpu=fpv4-sp-d16", "-O2", "-ffunction-sections",
                             "-fdata-sections"),
                   "package": "gcc-arm-none-eabi"},
    "armhf": {"cc": "arm-linux-gnueabihf-gcc", "size": "arm-linux-gnueabihf-size",
              "flags": ("-O2", "-ffp-contract=off"), "package": "gcc-arm-linux-gnueabihf"},
}
"""Cross-compilers of the checks, and the Debian package of each."""

FLOAT64_BOUND = 1e-9
"""Largest |difference| of the plant states [m, m/s, rad, rad/s] a float64 export may show
against the compiled loop (it shows none: the same operations in the same order)."""
FLOAT32_IAE = 0.01
"""Largest relative change of an IAE a float32 export may show."""


@dataclass
class TargetBuild:
    """One cross build: sizes of the objects, or why there is none."""

    target: str
    built: bool
    text: int = 0
    data: int = 0
    bss: int = 0
    reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Plain data."""
        return {"target": self.target, "built": self.built, "text": self.text,
                "data": self.data, "bss": self.bss, "reason": self.reason}


def cross_build(folder: str | Path, target: str) -> TargetBuild:
    """Compile the export in ``folder`` for ``target`` (objects only) and measure it."""
    spec = TARGETS[target]
    cc = shutil.which(spec["cc"])
    size = shutil.which(spec["size"])
    if cc is None or size is None:
        return TargetBuild(target, False, reason=f"{spec['cc']} is not installed (Debian "
                                                 f"package {spec['package']})")
    folder = Path(folder)
    with tempfile.TemporaryDirectory() as tmp:
        objects = []
        for name in (SOURCE, PARAMS):
            obj = Path(tmp) / (Path(name).stem + ".o")
            done = subprocess.run([cc, *STRICT_FLAGS, *spec["flags"], "-c", name, "-o",
                                   str(obj)], cwd=folder, capture_output=True, text=True)
            if done.returncode != 0:
                return TargetBuild(target, False, reason=first_error(done, "failed"))
            objects.append(str(obj))
        done = subprocess.run([size, *objects], capture_output=True, text=True)
    totals = [0, 0, 0]
    for line in done.stdout.splitlines()[1:]:
        parts = line.split()
        for k in range(3):
            totals[k] += int(parts[k])
    return TargetBuild(target, True, *totals)


_HARNESS = r"""
#include "quadeso_controller.h"
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

int main(int argc, char **argv)
{
    static quadeso_state state;
    quadeso_measurement m;
    quadeso_reference r;
    quadeso_command u;
    quadeso_init(&quadeso_default_params, &state);
    if (argc == 3) {  /* replay: records of (measurement, reference) in, commands out */
        FILE *in = fopen(argv[1], "rb");
        FILE *out = fopen(argv[2], "wb");
        int status;
        if (!in || !out) {
            return 2;
        }
        while (fread(&m, sizeof m, 1, in) == 1 && fread(&r, sizeof r, 1, in) == 1) {
            status = quadeso_step(&quadeso_default_params, &state, &m, &r, &u);
            fwrite(&u, sizeof u, 1, out);
            fwrite(state.xc, sizeof state.xc, 1, out);
            fwrite(state.xe, sizeof state.xe, 1, out);
            if (status != QUADESO_OK) {
                break;
            }
        }
        fclose(in);
        fclose(out);
        return 0;
    } else {  /* timing of a hover: N steps */
        long n = argc == 2 ? atol(argv[1]) : 100000;
        long i;
        struct timespec a, b;
        volatile quadeso_real sink = 0;
        for (i = 0; i < (long)(sizeof m / sizeof(quadeso_real)); i++) {
            ((quadeso_real *)&m)[i] = 0;
        }
        for (i = 0; i < (long)(sizeof r / sizeof(quadeso_real)); i++) {
            ((quadeso_real *)&r)[i] = 0;
        }
        m.fresh[0] = m.fresh[1] = m.fresh[2] = m.fresh[3] = 1;
        quadeso_attitude_trig(m.state, m.attitude_trig);
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (i = 0; i < n; i++) {
            m.t = (quadeso_real)i * QUADESO_PERIOD;
            quadeso_step(&quadeso_default_params, &state, &m, &r, &u);
            sink += u.u[0];
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        printf("%.3f\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / n);
        return 0;
    }
}
"""


def _harness(folder: Path, cc: str, flags: tuple[str, ...], exe: Path) -> str | None:
    """Build the timing/replay program; the compiler's first error line on failure."""
    src = exe.with_suffix(".c")
    src.write_text(_HARNESS)
    done = subprocess.run([cc, "-std=gnu99", *flags, "-I", str(folder), "-o", str(exe),
                           str(src), str(folder / SOURCE), str(folder / PARAMS), "-lm"],
                          capture_output=True, text=True)
    return first_error(done, "failed") if done.returncode != 0 else None


def host_timing(folder: str | Path, steps: int = 200_000) -> float:
    """Nanoseconds per ``quadeso_step`` on this machine (-O2), in a hover at rest."""
    from quadeso.embedded.sil import compiler

    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "bench"
        err = _harness(Path(folder), compiler(), ("-O2", "-ffp-contract=off"), exe)
        if err:
            raise RuntimeError(err)
        done = subprocess.run([str(exe), str(steps)], capture_output=True, text=True,
                              check=True)
    return float(done.stdout.strip())


def replay_on(folder: str | Path, code: ControllerCode, inputs: list[tuple[bytes, bytes]],
              target: str = "armhf") -> tuple[np.ndarray | None, str]:
    """Outputs (n, command + xc + xe) of the export stepped under qemu on ``inputs``.

    ``inputs`` are the (measurement, reference) structs as bytes, in order.  Returns
    (None, reason) when the cross-compiler or qemu is missing.
    """
    spec = TARGETS[target]
    cc, qemu = shutil.which(spec["cc"]), shutil.which("qemu-arm")
    if cc is None or qemu is None:
        missing = spec["cc"] if cc is None else "qemu-arm (Debian package qemu-user)"
        return None, f"{missing} is not installed"
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "replay"
        err = _harness(Path(folder), cc, (*spec["flags"], "-static"), exe)
        if err:
            return None, f"{spec['cc']}: {err}"
        (Path(tmp) / "in.bin").write_bytes(b"".join(a + b for a, b in inputs))
        done = subprocess.run([qemu, str(exe), str(Path(tmp) / "in.bin"),
                               str(Path(tmp) / "out.bin")], capture_output=True, text=True)
        if done.returncode != 0:
            return None, f"qemu-arm: exit code {done.returncode}"
        raw = (Path(tmp) / "out.bin").read_bytes()
    real = code.mirror["command"]["u"].base
    row = (code.mirror["command"].itemsize + code.mirror["state"]["xc"].itemsize
           + code.mirror["state"]["xe"].itemsize)
    n = len(raw) // row
    out = np.frombuffer(raw[:n * row], dtype=np.uint8).reshape(n, row)
    return out.view(real).astype(float), ""


@dataclass
class CheckReport:
    """What ``quadeso export --check`` measured."""

    label: str
    precision: str
    duration: float
    samples: int
    max_state_difference: float
    iae_loop: dict[str, float]
    iae_code: dict[str, float]
    status_loop: str
    status_code: str
    sil_seconds: float
    host_ns: float
    builds: list[TargetBuild] = field(default_factory=list)
    replay: dict[str, Any] = field(default_factory=dict)

    @property
    def iae_change(self) -> float:
        """Largest |IAE_code / IAE_loop - 1| over the axes."""
        return max((abs(self.iae_code[a] / self.iae_loop[a] - 1.0) for a in self.iae_loop
                    if self.iae_loop[a] > 0), default=0.0)

    @property
    def failure(self) -> str | None:
        """Why the check failed, or None.

        float64 needs the states within :data:`FLOAT64_BOUND`, float32 the IAE within
        :data:`FLOAT32_IAE`, both the status of the compiled loop.
        """
        if self.status_code != self.status_loop:
            return "the status differs"
        if self.precision == Precision.FLOAT64.value:
            return (None if self.max_state_difference <= FLOAT64_BOUND else
                    f"beyond the bound ({FLOAT64_BOUND:g} on states)")
        return None if self.iae_change <= FLOAT32_IAE else (
            f"IAE changed by more than {FLOAT32_IAE:.0%}")

    @property
    def passed(self) -> bool:
        """Whether the check passed (see :attr:`failure`)."""
        return self.failure is None

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON)."""
        return {"label": self.label, "precision": self.precision, "duration": self.duration,
                "samples": self.samples, "max_state_difference": self.max_state_difference,
                "iae_loop": self.iae_loop, "iae_code": self.iae_code,
                "iae_change": self.iae_change, "status_loop": self.status_loop,
                "status_code": self.status_code, "sil_seconds": self.sil_seconds,
                "host_ns_per_step": self.host_ns, "passed": self.passed,
                "builds": [b.to_dict() for b in self.builds], "replay": self.replay}

    def format(self) -> str:
        """The report in a few lines."""
        lines = [f"software in the loop, {self.label} {self.precision}, {self.duration:g} s "
                 f"({self.samples} samples, {self.sil_seconds:.1f} s): status {self.status_code}"
                 f" (compiled loop: {self.status_loop})",
                 f"  largest |state difference| against the compiled loop: "
                 f"{self.max_state_difference:.3g}",
                 "  IAE code / loop: " + ", ".join(
                     f"{a} {self.iae_code[a]:.6g} / {self.iae_loop[a]:.6g}"
                     for a in self.iae_loop) + f" (largest change {self.iae_change:.2e})",
                 f"  host: {self.host_ns:.0f} ns per step"]
        for b in self.builds:
            lines.append(f"  {b.target}: " + (f"text {b.text} B, data {b.data} B, bss {b.bss} B"
                                              if b.built else f"not built ({b.reason})"))
        if self.replay:
            if self.replay.get("samples"):
                lines.append(f"  armhf under qemu, {self.replay['samples']} samples replayed: "
                             f"largest |difference| of command and states "
                             f"{self.replay['max_difference']:.3g}")
            else:
                lines.append(f"  armhf replay skipped: {self.replay.get('reason')}")
        lines.append("  passed" if self.passed else f"  FAILED: {self.failure}")
        return "\n".join(lines)


def check_export(folder: str | Path, scenario: Any, code: ControllerCode,
                 cross: bool = True) -> CheckReport:
    """Build, run in the loop against the compiled loop, time, cross-build and replay."""
    from quadeso.embedded.sil import (
        CController,
        compile_library,
        simulate_with_code,
        state_difference,
    )
    from quadeso.simulate import simulate

    folder = Path(folder)
    controller = CController(compile_library(folder), code)
    inputs: list[tuple[bytes, bytes]] = []
    outputs: list[np.ndarray] = []
    start = time.perf_counter()
    sil = simulate_with_code(scenario, controller, recorder=(inputs, outputs))
    seconds = time.perf_counter() - start
    loop = simulate(scenario)
    diff = state_difference(sil, loop)
    report = CheckReport(label=code.label, precision=code.precision.value,
                         duration=scenario.duration, samples=len(inputs),
                         max_state_difference=diff,
                         iae_loop={a: float(v) for a, v in loop.metrics.iae.items()},
                         iae_code={a: float(v) for a, v in sil.metrics.iae.items()},
                         status_loop=loop.status.value, status_code=sil.status.value,
                         sil_seconds=seconds, host_ns=host_timing(folder))
    if cross:
        report.builds = [cross_build(folder, t) for t in TARGETS]
        replayed, reason = replay_on(folder, code, inputs)
        if replayed is None:
            report.replay = {"reason": reason}
        else:
            host = np.array(outputs)
            m = min(len(host), len(replayed))
            report.replay = {"samples": m, "max_difference": float(
                np.abs(replayed[:m] - host[:m]).max()) if m else math.nan}
    return report


CRAZYFLIE = r"""/* Crazyflie out-of-tree controller: the quadeso export ({label}, {precision}).
 *
 * Build it as an out-of-tree app of crazyflie-firmware (see its "out of tree build"
 * documentation): put this folder's quadeso_controller.h/.c and quadeso_params.c next to this
 * file, list the three objects in Kbuild, and set in app-config:
 *     CONFIG_APP_ENABLE=y
 *     CONFIG_CONTROLLER_OOT=y
 * then select the controller with the parameter stabilizer.controller = OOT.
 *
 * Why the Crazyflie: its out-of-tree controller is one C function called by the stabilizer
 * loop with the state estimate, the set point and the sensors, and a force/torque command
 * (controlModeForceTorque) goes through its own power distribution to the motors: exactly the
 * shape of quadeso_step.  A PX4 module would need uORB subscriptions and a mixer module on top.
 *
 * What to map (check each against your firmware version):
 *  - frames: the Crazyflie's world frame is x forward, y left, z up and its body frame FLU,
 *    as quadeso's; no sign flips for position, velocity and body rates;
 *  - units: state->attitude is in degrees, sensors->gyro in deg/s: converted to rad below;
 *    state->attitude.pitch uses the legacy sign (nose down positive): negated below;
 *  - Euler rates: quadeso's state holds phi', theta', psi' (the Euler angle rates), not the
 *    body rates p, q, r; they are computed from the gyro with the ZYX kinematics below;
 *  - rate: the stabilizer runs at RATE_MAIN_LOOP (1000 Hz); the export steps every
 *    QUADESO_PERIOD s, so the loop below steps it at RATE_{rate_hz}_HZ and holds the command;
 *  - mass and inertia: the export's model is quadeso's scenario; fill quadeso_params with the
 *    Crazyflie's values (quadeso identify gives mass, thrust and drag from a flight);
 *  - rotor order and spin directions are the firmware's power distribution's, not quadeso's.
 */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>

#include "app.h"
#include "controller.h"
#include "FreeRTOS.h"
#include "task.h"

#include "quadeso_controller.h"

static quadeso_state qstate;
static quadeso_measurement qmeas;
static quadeso_reference qref;
static quadeso_command qcmd;
static bool qok;

void appMain(void)
{{
    while (1) {{
        vTaskDelay(M2T(2000));
    }}
}}

void controllerOutOfTreeInit(void)
{{
    quadeso_init(&quadeso_default_params, &qstate);
    qok = true;
}}

bool controllerOutOfTreeTest(void)
{{
    return true;
}}

void controllerOutOfTree(control_t *control, const setpoint_t *setpoint,
                         const sensorData_t *sensors, const state_t *state,
                         const uint32_t tick)
{{
    const float d2r = (float)M_PI / 180.0f;
    float phi, theta, psi, p, q, r;
    int i;
    control->controlMode = controlModeForceTorque;
    if (!RATE_DO_EXECUTE(RATE_{rate_hz}_HZ, tick)) {{
        return;  /* the command of the last sample is held */
    }}
    phi = state->attitude.roll * d2r;
    theta = -state->attitude.pitch * d2r;
    psi = state->attitude.yaw * d2r;
    p = sensors->gyro.x * d2r;
    q = sensors->gyro.y * d2r;
    r = sensors->gyro.z * d2r;
    qmeas.t = (quadeso_real)tick / (quadeso_real)RATE_MAIN_LOOP;
    qmeas.state[0] = state->position.x;
    qmeas.state[1] = state->velocity.x;
    qmeas.state[2] = state->position.y;
    qmeas.state[3] = state->velocity.y;
    qmeas.state[4] = state->position.z;
    qmeas.state[5] = state->velocity.z;
    qmeas.state[6] = phi;
    qmeas.state[7] = p + (q * sinf(phi) + r * cosf(phi)) * tanf(theta);
    qmeas.state[8] = theta;
    qmeas.state[9] = q * cosf(phi) - r * sinf(phi);
    qmeas.state[10] = psi;
    qmeas.state[11] = (q * sinf(phi) + r * cosf(phi)) / cosf(theta);
    quadeso_attitude_trig(qmeas.state, qmeas.attitude_trig);
    for (i = 0; i < 4; i++) {{
        qmeas.fresh[i] = 1;
    }}
    qref.r[0][0] = setpoint->position.x;
    qref.r[1][0] = setpoint->position.y;
    qref.r[2][0] = setpoint->position.z;
    qref.r[3][0] = setpoint->attitude.yaw * d2r;
    if (qok && quadeso_step(&quadeso_default_params, &qstate, &qmeas, &qref, &qcmd)
               != QUADESO_OK) {{
        qok = false;  /* a singularity: stop commanding, as the simulation would */
    }}
    control->thrustSi = qok ? (float)qcmd.u[0] : 0.0f;
    control->torqueX = qok ? (float)qcmd.u[1] : 0.0f;
    control->torqueY = qok ? (float)qcmd.u[2] : 0.0f;
    control->torqueZ = qok ? (float)qcmd.u[3] : 0.0f;
}}
"""

KBUILD = """obj-y += controller_quadeso.o
obj-y += quadeso_controller.o
obj-y += quadeso_params.o
"""


def write_integration(folder: str | Path, code: ControllerCode) -> list[Path]:
    """The Crazyflie out-of-tree controller template in ``folder/crazyflie/``."""
    from quadeso.output import atomic_write_text, ensure_folder

    target = Path(folder) / "crazyflie"
    ensure_folder(target)
    rate = round(1.0 / float(code.params["period"]))
    text = CRAZYFLIE.format(label=code.label, precision=code.precision.value, rate_hz=rate)
    return [atomic_write_text(target / "controller_quadeso.c", text),
            atomic_write_text(target / "Kbuild", KBUILD)]


__all__ = ["FLOAT32_IAE", "FLOAT64_BOUND", "TARGETS", "CheckReport", "TargetBuild",
           "check_export", "cross_build", "host_timing", "replay_on", "write_integration"]
