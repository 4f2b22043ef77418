"""Flight code: the exported C step against the compiled loop, and its builds and refusals.

Bounds stated here (measured in brackets, on this suite's runs):

* float64: the plant states of the run with the C step equal the compiled loop's within
  1e-9 [0: bit for bit; the C performs the blocks' operations in their order, without
  fused multiply-adds];
* float32: every IAE within 1 % [3e-6 at most], positions within 1e-3 m [1e-5] and every
  state within 1e-2 [6e-3, a rate of the paper's circle];
* the float64 step replayed on armhf under qemu: commands and states within 1e-12 of the
  host's [6e-17].
"""

import json
import math
import re
import shutil
import sys
import textwrap
import types

import numpy as np
import pytest

from quadeso.blocks import control
from quadeso.cli import main
from quadeso.disturbances import no_disturbance
from quadeso.embedded.export import ExportError, Precision, generate
from quadeso.embedded.sil import (
    STRICT_FLAGS,
    CController,
    compile_library,
    load_export,
    simulate_with_code,
    write_manifest,
)
from quadeso.embedded.targets import check_export, cross_build, replay_on
from quadeso.embedded.translate import Array, Scalar, TranslationError, Translator
from quadeso.experiments import experiment_config
from quadeso.simulate import simulate

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler on this machine")

DURATION = 3.0


def paper(experiment: str, duration: float = DURATION, **kw):
    """The paper's experiment, sampled at 200 Hz, the SF on the ESO's estimates (no oracle)."""
    return experiment_config(experiment, "sf-eso", duration=duration, execution="sampled",
                             control_rate=200.0, feedback="estimated", **kw)


def realistic(controller: str, experiment: str = "hover", duration: float = DURATION, **kw):
    """The realistic preset (500 Hz, rotors, motion capture, wind)."""
    return experiment_config(experiment, controller, duration=duration,
                             conditions="realistic", **kw)


def built(scenario, tmp_path, precision="float64"):
    code = generate(scenario, precision)
    code.write(tmp_path)
    return code, CController(compile_library(tmp_path), code)


CASES = {
    "paper hover SF-ESO": lambda: paper("hover"),
    "paper circle SF-ESO": lambda: paper("circle"),
    "paper hover SF-ESO, ESO from the true state": lambda: paper("hover", eso_init="true"),
    "realistic hover PID": lambda: realistic("pid"),
    "realistic circle ADRC": lambda: realistic("adrc", "circle"),
    "realistic hover SF-ESO 20 rad/s": lambda: realistic(
        "sf-eso", estimator_changes={"omega_q": 20.0}),
    "realistic hover LQR": lambda: realistic("lqr"),
    "realistic circle SE(3)": lambda: realistic("se3", "circle"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_float64_step_is_the_compiled_loop_sample_for_sample(case, tmp_path):
    scenario = CASES[case]()
    _, c = built(scenario, tmp_path)
    sil, loop = simulate_with_code(scenario, c), simulate(scenario)
    assert sil.status == loop.status and sil.engine == "sil"
    assert sil.states.shape == loop.states.shape
    assert np.abs(sil.states - loop.states).max() <= 1e-9
    assert np.abs(sil.signals.data - loop.signals.data).max() <= 1e-9
    assert sil.metrics.iae == pytest.approx(loop.metrics.iae, rel=1e-12)


@pytest.mark.parametrize("case", ["paper circle SF-ESO", "realistic hover PID",
                                  "realistic circle ADRC"])
def test_float32_stays_within_one_percent_of_iae(case, tmp_path):
    scenario = CASES[case]()
    code, c = built(scenario, tmp_path, "float32")
    assert code.mirror["state"]["xe"].base == np.float32
    sil, loop = simulate_with_code(scenario, c), simulate(scenario)
    assert sil.status == loop.status
    position = [sil.signals.names.index(f"plant.{a}") for a in "xyz"]
    assert np.abs(sil.signals.data[:, position] - loop.signals.data[:, position]).max() < 1e-3
    assert np.abs(sil.states - loop.states).max() < 1e-2
    for axis, iae in loop.metrics.iae.items():
        assert sil.metrics.iae[axis] == pytest.approx(iae, rel=0.01)


def test_a_singularity_stops_the_c_step_as_it_stops_the_loop(tmp_path):
    # zeta(0) = 0: Delta is singular at the first sample, in C as in the compiled loop
    from quadeso.scenario import InitialCondition

    scenario = paper("hover").with_(initial=InitialCondition(thrust=0.0))
    _, c = built(scenario, tmp_path)
    sil, loop = simulate_with_code(scenario, c), simulate(scenario)
    assert not loop.ok and sil.status == loop.status and sil.t_stop == loop.t_stop


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_strict_c99_build_and_the_header_says_the_conventions(precision, tmp_path):
    code = generate(realistic("pid"), precision)
    code.write(tmp_path)
    assert "-Werror" in STRICT_FLAGS and "-pedantic" in STRICT_FLAGS
    compile_library(tmp_path)  # raises on any warning
    header = code.files["quadeso_controller.h"]
    for needle in ("ZYX Euler angles", "z up", "FLU", "mixer", "QUADESO_PERIOD",
                   f'"{precision}"', "int quadeso_step("):
        assert needle in header
    source = code.files["quadeso_controller.c"]
    assert "#include <math.h>" in source and "malloc" not in source
    assert "static " in source and "stdio" not in source
    # no global holds state: the only file-scope objects are constants
    for line in source.splitlines():
        if line.startswith("static ") and "(" not in line:
            assert line.startswith("static const "), line


def test_default_params_hold_the_scenarios_values(tmp_path):
    scenario = realistic("pid")
    _, c = built(scenario, tmp_path)
    from quadeso.compose import pack

    packed = pack(scenario)
    for block in ("control", "estimation", "actuation"):
        assert c.params[block].tobytes() == packed.params[block].tobytes()
    assert float(c.params["period"]) == scenario.sample_period


def test_refusals_say_why():
    with pytest.raises(ExportError, match="must run sampled"):
        generate(experiment_config("hover", "sf-eso", duration=1.0))
    with pytest.raises(ExportError, match="oracle"):
        generate(paper("hover").with_(controller=paper("hover").controller.__class__()))
    with pytest.raises(ExportError, match="LDO"):
        generate(experiment_config("hover", "sf-ldo", duration=1.0, execution="sampled",
                                   control_rate=200.0, feedback="nominal"))
    with pytest.raises(ExportError, match="precision must be one of"):
        generate(paper("hover"), "float16")


USER_MODULE = '''
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from quadeso import status as st
from quadeso._jit import jit_inline
from quadeso.blocks.control.base import ControllerParams
from quadeso.signal_names import SignalInfo

STATE = (SignalInfo("int_z", "m s", "integral of the height error"),)
N_STATE = 1
AUX = (SignalInfo("thrust", "N"),)
N_AUX = 1
V_UNITS = ("m/s^2", "m/s^2", "m/s^2", "rad/s^2")
PARAMS_DTYPE = np.dtype([("mass", "f8"), ("g", "f8"), ("k", "f8", (3,))])
WORK_DTYPE = np.dtype([("e", "f8")])


@dataclass(frozen=True, slots=True)
class Height(ControllerParams):
    MODULE: ClassVar[str] = __name__

    @property
    def label(self):
        return "HEIGHT"

    def pack(self, plant, estimator_axes):
        rec = np.zeros((), dtype=PARAMS_DTYPE)
        rec["mass"], rec["g"] = plant.mass, plant.gravity
        rec["k"] = (4.0, 3.0, 0.5)
        return rec

    def initial_state(self, context):
        return np.zeros(1)


@jit_inline
def init_work(p, w):
    w["e"] = 0.0


@jit_inline
def output(t, xc, xm, att, oracle, w_hat, d_hat, has, ref, v_dist, p, work, cmd, v, aux):
    e = ref[2, 0] - xm[4]
    work["e"] = e
    k = p["k"]
    acc = k[0] * e - k[1] * xm[5] + k[2] * xc[0]
    cmd[0] = p["mass"] * (p["g"] + acc) / max(math.cos(xm[6]) * math.cos(xm[8]), 0.5)
    for i in range(1, 4):
        cmd[i] = 0.0
    for i in range(4):
        v[i] = 0.0
    v[2] = acc
    aux[0] = cmd[0]
    return st.OK


@jit_inline
def derivative(xc, p, work, dxc):
    dxc[0] = work["e"]


@jit_inline
def applied(xc, cmd, u_lim, v, p, work, v_app):
    for i in range(4):
        v_app[i] = v[i]


@jit_inline
def advance(xc, p, work, h):
    xc[0] += h * work["e"]
'''


def test_a_user_added_controller_exports_and_matches(tmp_path, monkeypatch):
    module = tmp_path / "mods"
    module.mkdir()
    (module / "height_controller.py").write_text(textwrap.dedent(USER_MODULE))
    monkeypatch.syspath_prepend(str(module))
    import height_controller

    monkeypatch.setitem(control.CONTROLLERS, "height", control.ControllerPreset(
        "height", "height only", lambda **kw: (height_controller.Height(), None), ()))
    scenario = experiment_config("hover", "height", duration=2.0, execution="sampled",
                                 control_rate=250.0, disturbance=no_disturbance())
    code, c = built(scenario, tmp_path / "out")
    assert "qd_height_controller_output" in code.files["quadeso_controller.c"]
    sil, loop = simulate_with_code(scenario, c), simulate(scenario)
    assert np.abs(sil.states - loop.states).max() == 0.0
    # A construct the translation does not take is refused with its file and line.
    (module / "height_controller.py").write_text(textwrap.dedent(USER_MODULE).replace(
        "    for i in range(1, 4):\n        cmd[i] = 0.0",
        "    for i in [1, 2, 3]:\n        cmd[i] = 0.0"))
    sys.modules.pop("height_controller", None)
    import height_controller as edited

    monkeypatch.setitem(control.CONTROLLERS, "height", control.ControllerPreset(
        "height", "height only", lambda **kw: (edited.Height(), None), ()))
    bad = experiment_config("hover", "height", duration=2.0, execution="sampled",
                            control_rate=250.0)
    with pytest.raises(ExportError, match=r"height_controller.py:\d+: output: only"):
        generate(bad)
    sys.modules.pop("height_controller", None)


def test_translator_keeps_python_semantics_of_division_and_min_max():
    def f(a, b, n):
        return (n // 2) + (n % 3) + a / b + max(a, b) - min(a, -b) + abs(-n) + a ** 2

    tr = Translator()
    fn = tr.function(_jitted(f), [Scalar("f"), Scalar("f"), Scalar("i")])
    text = tr.definitions()
    assert "qd_floordiv(" in text and "qd_mod(" in text and "qd_powi(" in text
    assert fn.returns == Scalar("f")
    with pytest.raises(TranslationError, match="name sum is not defined"):
        tr.function(_jitted(lambda_like), [Array("f", (3,))])


def lambda_like(x):
    return sum([v for v in x])


def _jitted(fn):
    """What the translator reads of a numba dispatcher: its ``py_func``."""
    return types.SimpleNamespace(py_func=fn)


def test_records_are_structs_with_the_numpy_layout(tmp_path):
    dt = np.dtype([("a", "f8"), ("n", "i8"), ("m", "f8", (2, 3))])
    tr = Translator()
    name = tr.structs.name(dt, "rec")
    text = tr.structs.definitions()
    assert f"typedef struct {name}" in text and "double m[2][3];" in text
    assert tr.structs.mirror(dt).itemsize == dt.itemsize
    f32 = Translator("float").structs
    assert f32.mirror(dt).itemsize == 8 + 8 + 24  # float fields, int64 aligned to 8


def test_manifest_round_trip_and_cli(tmp_path, capsys):
    out = tmp_path / "pid"
    assert main(["export", "--controller", "pid", "--conditions", "realistic", "--duration",
                 "2", "--out", str(out)]) == 0
    for name in ("quadeso_controller.h", "quadeso_controller.c", "quadeso_params.c",
                 "quadeso_export.json", "crazyflie/controller_quadeso.c", "crazyflie/Kbuild"):
        assert (out / name).is_file(), name
    scenario, c = load_export(out)
    assert scenario.duration == 2.0 and c.code.label == "PID"
    assert main(["export", "--controller", "sf-eso", "--out", str(tmp_path / "x")]) == 2
    assert "must run sampled" in capsys.readouterr().err
    assert main(["export", "--out", str(tmp_path / "y")]) == 2
    assert "give --controller NAME or --scenario FILE" in capsys.readouterr().err


def test_cli_check_reports_and_passes(tmp_path, capsys):
    out = tmp_path / "adrc"
    assert main(["export", "--controller", "adrc", "--conditions", "realistic", "--duration",
                 "1", "--out", str(out), "--check", "--json"]) == 0
    text = capsys.readouterr().out
    assert "largest |state difference| against the compiled loop: 0" in text
    assert "ns per step" in text and "passed" in text
    assert json.loads(text.strip().splitlines()[-1])["max_state_difference"] == 0.0


def test_cortex_m4f_build_or_its_reason(tmp_path):
    code = generate(realistic("pid"), "float32")
    code.write(tmp_path)
    build = cross_build(tmp_path, "cortex-m4f")
    if not build.built:
        assert "not installed" in build.reason
        pytest.skip(build.reason)
    assert build.text > 1000 and build.bss == 0  # no state in globals


def test_armhf_replay_matches_the_host(tmp_path):
    scenario = realistic("pid", duration=1.0)
    code, c = built(scenario, tmp_path)
    inputs, outputs = [], []
    simulate_with_code(scenario, c, recorder=(inputs, outputs))
    replayed, reason = replay_on(tmp_path, code, inputs)
    if replayed is None:
        pytest.skip(reason)
    assert replayed.shape == np.array(outputs).shape
    assert np.abs(replayed - np.array(outputs)).max() <= 1e-12


def test_check_export_report(tmp_path):
    scenario = paper("hover", duration=1.0)
    code, _ = built(scenario, tmp_path)
    write_manifest(tmp_path, scenario, code)
    report = check_export(tmp_path, scenario, code, cross=False)
    assert report.passed and report.max_state_difference == 0.0
    assert report.samples == 200 and report.host_ns > 0 and math.isfinite(report.host_ns)
    assert report.precision == Precision.FLOAT64.value


def test_simulate_runs_an_export_folder(tmp_path, capsys):
    out = tmp_path / "pid"
    assert main(["export", "--controller", "pid", "--conditions", "realistic", "--duration",
                 "1", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["simulate", "--controller-code", str(out), "--duration", "0.5"]) == 0
    text = capsys.readouterr().out
    assert "C step (float64): completed at t = 0.5 s" in text
    assert re.search(r"largest \|state difference\| 0\n", text)
    assert main(["simulate", "--controller-code", str(out), "--controller", "adrc"]) == 2
    assert "--controller would change it" in capsys.readouterr().err
