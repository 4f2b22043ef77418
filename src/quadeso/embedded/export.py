"""Flight code: the sampled controller and estimator of a scenario as embedded C99.

:func:`generate` translates the composed loop's control sample, ``controller_step`` of
:mod:`quadeso.kernel.loop` with the scenario's blocks, into C (:mod:`.translate`), and wraps
it in a small public interface:

* ``quadeso_init(params, state)``: a fresh state (the blocks' ``init_work`` and the initial
  controller and estimator states of the scenario);
* ``quadeso_step(params, state, measurement, reference, command)``: one control sample, as
  the compiled loop runs it; returns 0 or the code of the singularity that stopped it;
* ``quadeso_attitude_trig(state, trig)``: the sines and cosines of the measured Euler angles
  the step takes (the plant block's ``attitude``);
* ``quadeso_default_params``: the scenario's parameters, a const struct (a user may fill
  another one at run time).

Every struct is generated from a numpy record dtype, field for field, so that the C layout
and :meth:`ControllerCode.mirror` (the dtype with the C layout at the chosen precision) are
the same memory; the software-in-the-loop run (:mod:`.sil`) passes numpy buffers to the C
functions directly.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np

from quadeso.embedded.translate import Array, Record, Scalar, TranslationError, Translator
from quadeso.errors import ConfigError
from quadeso.validation import check_enum


class Precision(StrEnum):
    """Floating-point type of the exported code."""

    FLOAT64 = "float64"
    FLOAT32 = "float32"


class ExportError(ConfigError):
    """A scenario whose controller cannot be exported, with the reason."""


HEADER = "quadeso_controller.h"
SOURCE = "quadeso_controller.c"
PARAMS = "quadeso_params.c"


def check_exportable(scenario: Any) -> None:
    """Raise :class:`ExportError` when the scenario's control sample has no flight form."""
    from quadeso.blocks.control.dfl import Feedback, FeedbackLinearization
    from quadeso.blocks.estimation_ldo import LdoSettings

    if not scenario.sampled:
        raise ExportError("export writes one control sample: the scenario must run sampled "
                          "(give a control_rate, or --execution sampled --control-rate HZ)")
    ctrl = scenario.controller
    if isinstance(ctrl, FeedbackLinearization) and ctrl.feedback is Feedback.TRUE:
        raise ExportError("feedback 'true' feeds back the true force and its rate (an oracle "
                          "of the simulation), which no flight computer measures; export "
                          "feedback 'nominal' or 'estimated'")
    if isinstance(scenario.estimator, LdoSettings):
        raise ExportError("the LDO observes the true linearized state of the simulation (an "
                          "oracle), which no flight computer has; export the ESO")


@dataclass
class ControllerCode:
    """The generated C of one scenario's controller and estimator.

    Attributes
    ----------
    label : str
        The controller's name (with its estimator).
    precision : Precision
    files : dict
        File name -> text (header, source, parameters).
    mirror : dict
        Struct name -> numpy dtype with the C layout at this precision (``params``,
        ``state``, ``measurement``, ``reference``, ``command``).
    params : ndarray
        0-d record of ``mirror["params"]``: the scenario's parameters.
    sizes : dict
        NC, NE, NP, NT, NO, NREF, NAUX: the sizes of the interface's arrays.
    """

    label: str
    precision: Precision
    files: dict[str, str]
    mirror: dict[str, np.dtype]
    params: np.ndarray
    sizes: dict[str, int]

    def write(self, folder: str | Path) -> list[Path]:
        """Write the files into ``folder`` (created); returns their paths."""
        from quadeso.output import atomic_write_text, ensure_folder

        folder = Path(folder)
        ensure_folder(folder)
        return [atomic_write_text(folder / name, text) for name, text in self.files.items()]


def _at_least_one(n: int) -> int:
    return max(1, int(n))


def _signals(info) -> str:
    return ", ".join(f"{s.name} [{s.unit}]" if s.unit else s.name for s in info)


def interface_sizes(kernel: Any) -> dict[str, int]:
    """The sizes of the interface's arrays in the loop ``kernel``: what an export fixes."""
    return {name: int(getattr(kernel, name))
            for name in ("NC", "NE", "NP", "NT", "NO", "NREF", "NAUX")}


def generate(scenario: Any, precision: Precision | str = Precision.FLOAT64) -> ControllerCode:
    """The C of the scenario's control sample at ``precision`` (see the module).

    Raises
    ------
    ExportError
        When the scenario cannot be exported (:func:`check_exportable`), or a block's code
        does not translate (the message names the file and line).
    """
    from quadeso import __version__
    from quadeso import status as st
    from quadeso.compose import composition, pack
    from quadeso.kernel.build import kernel_for

    try:
        precision = check_enum("precision", precision, Precision)
    except ConfigError as err:  # refused as every export refusal is
        raise ExportError(str(err)) from None
    check_exportable(scenario)
    comp = composition(scenario)
    kernel = kernel_for(comp)
    P, A, E, C = kernel.P, kernel.A, kernel.E, kernel.C
    nc, ne = _at_least_one(kernel.NC), _at_least_one(kernel.NE)
    sizes = interface_sizes(kernel)
    real = "float" if precision is Precision.FLOAT32 else "double"
    tr = Translator(real)
    S = tr.structs
    S.name(C.PARAMS_DTYPE, "quadeso_control_params",
           f"Parameters of the control block {comp.control}.")
    S.name(C.WORK_DTYPE, "quadeso_control_work", "Scratch of the control block, kept between "
                                                  "samples as the compiled loop keeps it.")
    S.name(E.PARAMS_DTYPE, "quadeso_estimation_params",
           f"Parameters of the estimation block {comp.estimation}.")
    S.name(E.WORK_DTYPE, "quadeso_estimation_work", "Scratch of the estimation block.")
    S.name(A.PARAMS_DTYPE, "quadeso_actuation_params",
           f"Parameters of the actuation block {comp.actuation} (its limits, which the "
           f"controller's anti-windup reads).")
    S.name(A.WORK_DTYPE, "quadeso_actuation_work", "Scratch of the actuation block.")
    S.name(kernel.BUS_DTYPE, "quadeso_signals",
           "The loop's signal bus: what the blocks of one control sample write and read.")
    params_dt = np.dtype([("control", C.PARAMS_DTYPE), ("estimation", E.PARAMS_DTYPE),
                          ("actuation", A.PARAMS_DTYPE), ("period", "f8"),
                          ("xc0", "f8", (nc,)), ("xe0", "f8", (ne,))])
    state_dt = np.dtype([("samples", "i8"), ("xc", "f8", (nc,)), ("xe", "f8", (ne,)),
                         ("control_work", C.WORK_DTYPE), ("estimation_work", E.WORK_DTYPE),
                         ("actuation_work", A.WORK_DTYPE), ("signals", kernel.BUS_DTYPE)])
    meas_dt = np.dtype([("t", "f8"), ("state", "f8", (kernel.NP,)),
                        ("attitude_trig", "f8", (kernel.NT,)), ("fresh", "f8", (4,)),
                        ("oracle", "f8", (_at_least_one(kernel.NO),)), ("v_dist", "f8", (4,))])
    ref_dt = np.dtype([("r", "f8", (4, kernel.NREF))])
    cmd_dt = np.dtype([("u", "f8", (4,)), ("v", "f8", (4,)), ("d_hat", "f8", (4,)),
                       ("u_lim", "f8", (4,)), ("aux", "f8", (_at_least_one(kernel.NAUX),))])
    S.name(params_dt, "quadeso_params", "Everything the controller and estimator are given: "
                                         "gains, observer coefficients, model, limits.")
    S.name(state_dt, "quadeso_state", "The controller's and estimator's state between "
                                       "samples (no globals hold any).")
    S.name(meas_dt, "quadeso_measurement", "What one control sample reads of the vehicle.")
    S.name(ref_dt, "quadeso_reference", "The reference and its derivatives.")
    S.name(cmd_dt, "quadeso_command", "What one control sample commands, and diagnostics.")

    F = lambda *shape: Array("f", shape)  # noqa: E731
    real_t, int_t = Scalar("f"), Scalar("i")
    try:
        step = tr.function(kernel.controller_step, [
            real_t, int_t, F(kernel.NP), F(kernel.NT), F(_at_least_one(kernel.NO)), F(4),
            F(4, kernel.NREF), F(4), F(nc), F(ne), real_t, Record(A.PARAMS_DTYPE),
            Record(E.PARAMS_DTYPE), Record(C.PARAMS_DTYPE), Record(A.WORK_DTYPE),
            Record(E.WORK_DTYPE), Record(C.WORK_DTYPE), Record(kernel.BUS_DTYPE)],
            name="qd_controller_step")
        inits = [tr.function(block.init_work, [Record(block.PARAMS_DTYPE),
                                               Record(block.WORK_DTYPE)])
                 for block in (C, E, A)]
        trig = tr.function(P.attitude, [F(kernel.NP), F(kernel.NT)])
    except TranslationError as err:
        raise ExportError(f"{scenario.label} does not export: {err}") from None

    # The loop's own initial discrete state: with init "true", the ESO starts from the plant.
    packed = pack(scenario, kernel, copy=False, comp=comp)
    s0 = packed.s0
    rec = np.zeros((), dtype=params_dt)
    rec["control"] = packed.params["control"]
    rec["estimation"] = packed.params["estimation"]
    rec["actuation"] = packed.params["actuation"]
    rec["period"] = scenario.sample_period
    rec["xc0"][:kernel.NC] = s0[kernel.OC:kernel.OC + kernel.NC]
    rec["xe0"][:kernel.NE] = s0[kernel.OE:kernel.OE + kernel.NE]
    mirror = {name: S.mirror(dt) for name, dt in (
        ("params", params_dt), ("state", state_dt), ("measurement", meas_dt),
        ("reference", ref_dt), ("command", cmd_dt))}
    values = np.zeros((), dtype=mirror["params"])
    copy_record(values, rec)

    state_names = ", ".join(f"{k} {s.name} [{s.unit}]" for k, s in enumerate(P.STATE))
    comments = {
        "quadeso_params": {
            "period": "control period h [s]",
            "xc0": f"controller state at the first sample: {_signals(C.STATE) or 'none'}",
            "xe0": "estimator state at the first sample"},
        "quadeso_state": {
            "samples": "control samples taken since quadeso_init",
            "xc": f"controller state: {_signals(C.STATE) or 'none (one unused entry)'}",
            "xe": "estimator state (per axis x, y, z, psi: its estimates y, y', ..., d)"},
        "quadeso_measurement": {
            "t": "time of the sample [s]",
            "state": f"measured plant state: {state_names}",
            "attitude_trig": "sin and cos of the measured phi, theta, psi "
                             "(quadeso_attitude_trig)",
            "fresh": "1 for an output (x, y, z, psi) measured anew at this sample, 0 for one "
                     "held from an earlier sample",
            "oracle": "simulation only (true force, force rate, mass, gravity); 0 on a "
                      "vehicle: the exported controllers do not read it",
            "v_dist": "simulation only (a disturbance the simulation adds to the linearized "
                      "input); 0 on a vehicle"},
        "quadeso_reference": {
            "r": f"R_j^(k): row j = x [m], y [m], z [m], psi [rad], column k = derivative "
                 f"order 0..{kernel.NREF - 1} (those the controller does not read may be 0)"},
        "quadeso_command": {
            "u": "command: thrust [N] along body z, torques tau_phi, tau_theta, tau_psi "
                 "[N m] about body x, y, z",
            "v": "the controller's per-axis input (diagnostic)",
            "d_hat": "the estimator's lumped disturbance per axis (diagnostic)",
            "u_lim": "the command after the actuation's limits (diagnostic)",
            "aux": f"the controller's auxiliary signals: {_signals(C.AUX) or 'none'}"},
    }
    for block, prefix in ((C, "quadeso_control"), (E, "quadeso_estimation"),
                          (A, "quadeso_actuation")):
        for dtype_name, suffix in (("PARAMS_DTYPE", "params"), ("WORK_DTYPE", "work")):
            struct = S.name(getattr(block, dtype_name))
            if struct == f"{prefix}_{suffix}":
                comments.setdefault(struct, {}).update(dtype_comments(block, dtype_name))
    status_lines = "\n".join(f"#define QUADESO_{m.name} {m.code}  /* {m.value} */"
                             for m in st.Status if m.code >= 0)
    guard = "QUADESO_CONTROLLER_H"
    conventions = textwrap.dedent("""\
        Conventions (quadeso's): earth frame x, y horizontal, z up (a PX4 NED position is
        (x, -y, -z)); body frame x forward, y left, z up (FLU; FRD rates are (p, -q, -r));
        attitude as ZYX Euler angles phi (roll), theta (pitch), psi (yaw) in rad, from earth to
        body; the command is the collective thrust along body z and the body torques: the
        flight stack's mixer maps them onto its rotors (rotor numbering and spin directions
        are the mixer's).  Units SI.  The step is one sample of period QUADESO_PERIOD.""")
    header = "\n".join([
        f"/* {HEADER}: {scenario.label} as one control sample, generated by quadeso "
        f"{__version__}.",
        " *",
        *[f" * {line}" for line in textwrap.wrap(
            f"Translated from the blocks the compiled loop runs ({comp.control}, "
            f"{comp.estimation}, {comp.actuation}, {comp.plant}); precision "
            f"{precision.value}.  C99, no dynamic memory, no state in globals, nothing "
            f"beyond math.h.", 90)],
        " *",
        *[f" * {line}" for line in conventions.splitlines()],
        " */",
        f"#ifndef {guard}", f"#define {guard}", "", "#include <stdint.h>", "",
        f"typedef {real} quadeso_real;",
        f'#define QUADESO_PRECISION "{precision.value}"',
        f"#define QUADESO_PERIOD {tr.real_literal(float(scenario.sample_period))}",
        status_lines, "",
        S.definitions(comments), "",
        "/* The scenario's parameters (quadeso_params.c). */",
        "extern const quadeso_params quadeso_default_params;", "",
        "/* A fresh state: returns 0. */",
        "int quadeso_init(const quadeso_params *params, quadeso_state *state);",
        "/* One control sample: returns QUADESO_OK, or the code of the singularity that "
        "stopped it. */",
        "int quadeso_step(const quadeso_params *params, quadeso_state *state,",
        "                 const quadeso_measurement *measurement, "
        "const quadeso_reference *reference,",
        "                 quadeso_command *command);",
        "/* The sines and cosines of phi, theta, psi of a measured plant state. */",
        "void quadeso_attitude_trig(const quadeso_real *state, quadeso_real *trig);",
        "/* sizeof of params, state, measurement, reference, command (0 to 4). */",
        "int64_t quadeso_sizeof(int64_t which);", "",
        f"#endif /* {guard} */", ""])

    def ptr(t: str, expr: str) -> str:
        return f"(({t} *){expr})"

    init_body = [
        "    unsigned char *bytes = (unsigned char *)state;",
        "    quadeso_params *p = (quadeso_params *)params;",
        "    uint64_t i;",
        "    for (i = 0; i < sizeof(*state); i++) {",
        "        bytes[i] = 0;",
        "    }",
        f"    for (i = 0; i < {nc}; i++) {{", "        state->xc[i] = p->xc0[i];", "    }",
        f"    for (i = 0; i < {ne}; i++) {{", "        state->xe[i] = p->xe0[i];", "    }",
        f"    {inits[0].name}(&p->control, &state->control_work);",
        f"    {inits[1].name}(&p->estimation, &state->estimation_work);",
        f"    {inits[2].name}(&p->actuation, &state->actuation_work);",
        "    return 0;"]
    step_body = [
        "    quadeso_params *p = (quadeso_params *)params;",
        "    quadeso_measurement *m = (quadeso_measurement *)measurement;",
        "    quadeso_reference *r = (quadeso_reference *)reference;",
        "    quadeso_signals *bus = &state->signals;",
        "    int64_t i;",
        f"    int64_t status = {step.name}(m->t, state->samples == 0, m->state, "
        f"m->attitude_trig, m->oracle, m->fresh, {ptr('quadeso_real', 'r->r')}, m->v_dist, "
        f"state->xc, state->xe, p->period, &p->actuation, &p->estimation, &p->control, "
        f"&state->actuation_work, &state->estimation_work, &state->control_work, bus);",
        "    for (i = 0; i < 4; i++) {",
        "        command->u[i] = bus->cmd[i];",
        "        command->v[i] = bus->v[i];",
        "        command->d_hat[i] = bus->d_hat[i];",
        "        command->u_lim[i] = bus->u_lim[i];",
        "    }",
        f"    for (i = 0; i < {kernel.NAUX}; i++) {{",
        "        command->aux[i] = bus->aux[i];",
        "    }",
        "    state->samples += 1;",
        "    return (int)status;"]
    source = "\n".join([
        f"/* {SOURCE}: generated by quadeso {__version__}; see {HEADER}. */",
        f'#include "{HEADER}"', "#include <math.h>", "",
        tr.definitions(), "",
        "int quadeso_init(const quadeso_params *params, quadeso_state *state)", "{",
        *init_body, "}", "",
        "int quadeso_step(const quadeso_params *params, quadeso_state *state,",
        "                 const quadeso_measurement *measurement, "
        "const quadeso_reference *reference,",
        "                 quadeso_command *command)", "{", *step_body, "}", "",
        "void quadeso_attitude_trig(const quadeso_real *state, quadeso_real *trig)", "{",
        f"    {trig.name}((quadeso_real *)state, trig);", "}", "",
        "int64_t quadeso_sizeof(int64_t which)", "{",
        "    switch (which) {",
        "    case 0: return (int64_t)sizeof(quadeso_params);",
        "    case 1: return (int64_t)sizeof(quadeso_state);",
        "    case 2: return (int64_t)sizeof(quadeso_measurement);",
        "    case 3: return (int64_t)sizeof(quadeso_reference);",
        "    case 4: return (int64_t)sizeof(quadeso_command);",
        "    default: return -1;", "    }", "}", ""])
    params_c = "\n".join([
        f"/* {PARAMS}: the parameters of {scenario.label} in the scenario quadeso exported "
        f"(quadeso {__version__}). */",
        f'#include "{HEADER}"', "#include <math.h>", "",
        "const quadeso_params quadeso_default_params = "
        + _initializer(values, tr) + ";", ""])
    return ControllerCode(label=scenario.label, precision=precision,
                          files={HEADER: header, SOURCE: source, PARAMS: params_c},
                          mirror=mirror, params=values, sizes=sizes)


def dtype_comments(module: Any, name: str) -> dict[str, str]:
    """Field -> the comment written beside it in the module's ``name = np.dtype([...])``.

    The blocks document their records' fields (units, meaning) in those comments; the
    export writes them beside the C struct's fields.
    """
    import inspect
    import re

    try:
        lines = inspect.getsource(module).splitlines()
    except (OSError, TypeError):
        return {}
    out: dict[str, str] = {}
    inside = False
    for line in lines:
        if re.match(rf"^{name}\s*=\s*np\.dtype\(", line):
            inside = True
        if not inside:
            continue
        found = re.search(r"\(\s*\"(\w+)\"\s*,.*#\s*(.+)$", line)
        if found:
            out[found.group(1)] = found.group(2).strip().replace("*/", "* /")
        if line.rstrip().endswith("])"):
            break
    return out


def copy_record(dst: Any, src: Any) -> None:
    """Copy a record into one of another precision, field by field (same names)."""
    for name in src.dtype.names:
        if src.dtype.fields[name][0].names is not None:
            copy_record(dst[name], src[name])
        else:
            dst[name] = src[name]


def _initializer(rec: Any, tr: Translator, indent: int = 0) -> str:
    """A C initializer of a record's values (nested braces), one field per line."""
    pad = "    " * (indent + 1)
    items = []
    for name in rec.dtype.names:
        value = rec[name]
        if value.dtype.names is not None:
            items.append(f"{pad}.{name} = {_initializer(value, tr, indent + 1)}")
        else:
            items.append(f"{pad}.{name} = {_values(np.asarray(value), tr)}")
    return "{\n" + ",\n".join(items) + "\n" + "    " * indent + "}"


def _values(a: np.ndarray, tr: Translator) -> str:
    if a.ndim == 0:
        v = a.item()
        if a.dtype.kind == "f":
            return tr.real_literal(float(v))
        return str(int(v))
    return "{" + ", ".join(_values(x, tr) for x in a) + "}"


__all__ = ["ControllerCode", "ExportError", "Precision", "check_exportable", "generate"]
