"""Properties of quadeso's input contract, on generated scenarios and command lines.

Whatever a user passes, quadeso either runs (and a run that completes has finite metrics) or
refuses with a ConfigError of one line; the command line ends with 0, 2 or 3, prints one
"error:" line when it refuses, never a traceback, and its JSON is strict.  Simulations stay
at most 0.2 s long, so that the compiled loops load from their cache and the file stays fast.
"""

import contextlib
import io
import json
import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import quadeso as q
from quadeso.cli import main
from quadeso.disturbances import DISTURBANCE_PRESETS
from quadeso.errors import ConfigError
from quadeso.export import json_safe
from quadeso.reproduce import output_names
from quadeso.status import Status


def fast(examples: int) -> settings:
    """Hypothesis settings: ``examples`` cases, no per-case deadline (a first load is slow)."""
    return settings(max_examples=examples, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def one_line(message: str) -> bool:
    return bool(message.strip()) and "\n" not in message


# --------------------------------------------------------------------------------------------
# Scenarios built from generated keyword sets
# --------------------------------------------------------------------------------------------

def mostly(common, rare):
    """A draw of ``common`` three times in four, else of ``rare``."""
    return st.tuples(st.booleans(), st.booleans()).flatmap(
        lambda coins: rare if all(coins) else common)


def values(valid, invalid):
    """A value that quadeso should accept (three times in four), or one it should refuse."""
    return mostly(st.sampled_from(valid), st.sampled_from(invalid))


SCENARIO_KEYWORDS = {
    "dt": values([0.005, 0.0025, 0.01, np.float64(0.005)],
                 [0.0, -0.005, math.nan, math.inf, "0.005", None, [0.005], 0.003, 1e300, True]),
    "duration": values([0.05, 0.1, 0.2, 0.02, np.float64(0.1)],
                       [0.0, -1.0, math.nan, math.inf, "0.1", None, 1e300, 1e-300, 0.0123]),
    "record_every": values([1, 2, 7, 10**6, np.int64(3)],
                           [0, -1, 1.5, "2", True, None, 2**64]),
    "thrust": values([None, 0.0, 3.0, 5.886, 20.0, np.float32(6.0)],
                     [-1.0, math.nan, "5", [5.0], math.inf]),
    "position": values([(0.0, 0.0, 0.0), (1.0, -1.0, 2.0), np.array([0.5, 0.0, 1.0])],
                       [(0.0, 0.0), "abc", (0.0, 0.0, math.nan), None, 5.0]),
    "yaw": values([math.pi / 2, 0.0, -3.0, np.float32(1.0)], ["0", math.inf, None]),
    "omega_q": values([70.0, 40.0, 10.0, np.float64(100.0)],
                      [0.0, -70.0, math.nan, 1e300, "70", 600.0, None]),
    "disturbance": st.sampled_from(["paper", "none", "gusts"]),
}


def build(experiment: str, controller, keywords: dict) -> q.Scenario:
    keywords = dict(keywords)
    options = {}
    initial = {k: keywords.pop(k) for k in ("position", "yaw", "thrust") if k in keywords}
    if initial:
        options["initial"] = q.InitialCondition(**initial)
    if "omega_q" in keywords:
        options["eso"] = q.EsoSettings(omega_q=keywords.pop("omega_q"))
    if "disturbance" in keywords:
        name = keywords.pop("disturbance")
        options["disturbance"] = DISTURBANCE_PRESETS[name]() if name in DISTURBANCE_PRESETS \
            else name
    return q.experiment_config(experiment, controller, **options, **keywords)


@fast(300)
@given(experiment=st.sampled_from(["hover", "circle"]),
       controller=values(["sf", "sf-eso", "pid"], ["mpc", None, "SF"]),
       keywords=st.fixed_dictionaries({}, optional=SCENARIO_KEYWORDS))
def test_a_scenario_either_runs_or_is_refused_in_one_line(experiment, controller, keywords):
    try:
        sc = build(experiment, controller, keywords)
        res = q.simulate(sc)
    except ConfigError as err:
        event("refused")
        assert one_line(str(err)), str(err)
        return
    event(f"ran: {res.status}")
    assert isinstance(res.status, Status)
    assert 0.0 <= res.t_stop <= sc.duration * (1 + 1e-12)
    assert one_line(res.message)
    if res.ok:
        assert math.isclose(res.t_stop, sc.duration, rel_tol=1e-9)
        m = res.metrics
        for table in (m.iae, m.ise, m.itae, m.rms, m.max_abs, m.effort):
            assert all(math.isfinite(v) for v in table.values()), table


# --------------------------------------------------------------------------------------------
# Generated command lines of `quadeso simulate`
# --------------------------------------------------------------------------------------------

GARBAGE = st.text(alphabet=st.characters(blacklist_categories=("Nd", "Cs")), max_size=8)
"""Text with no digit of any script, so that it never parses as a long duration."""


def choice(valid, invalid=()):
    """An option's value: valid (three times in four), else invalid or garbage text."""
    return mostly(st.sampled_from(valid), st.sampled_from([*invalid, ""]) | GARBAGE)


SIMULATE_OPTIONS = {
    "--experiment": choice(["hover", "circle"], ["moon"]),
    "--controller": choice(["sf", "sf-eso", "pid"], ["mpc", "SF"]),
    "--disturbance": choice(["paper", "none"], ["wind"]),
    "--reading": choice(["paper", "estimated", "nominal", "linearized-input"], ["literal"]),
    "--feedback": choice(["true", "nominal", "estimated"], ["oracle"]),
    "--entry": choice(["force", "linearized-input"], ["torque"]),
    "--eso-init": choice(["zero", "true"], ["random"]),
    "--dt": choice(["0.005", "0.0025", "0.01"], ["0", "-1", "nan", "1e308", "0.003"]),
    "--duration": choice(["0.05", "0.1", "0.2"],
                         ["0", "-1", "nan", "inf", "1e-300", "1e300", "1e308", "0.0123"]),
    "--omega-q": choice(["70", "40", "10"], ["0", "-5", "1e300", "600", "inf"]),
    "--initial-thrust": choice(["5.886", "3", "0", "1e3", "1e100"], ["-1", "nan"]),
    "--engine": choice(["compiled", "compiled", "reference", "solve_ivp"], ["euler"]),
    "--execution": choice(["continuous", "sampled"], ["discrete"]),
    "--control-rate": choice(["500", "200", "300"], ["0", "-1", "nan", "10", "1e308"]),
    "--measurement-delay": choice(["0", "1", "2"], ["-1", "1.5", "1000000000"]),
    "--eso-discretization": choice(["zoh", "euler"], ["tustin"]),
    "--record-every": choice(["1", "3", "1000"], ["0", "-1", "99999999999999999999999"]),
    "--memory-budget": choice(["2", "0.001"], ["1e-300", "0", "-1", "nan"]),
    "--json": st.none(),
    "--metrics-only": st.none(),
}


@st.composite
def simulate_argv(draw) -> list[str]:
    argv = ["simulate", "--duration", "0.05"]
    for option in draw(st.lists(st.sampled_from(sorted(SIMULATE_OPTIONS)), max_size=6)):
        value = draw(SIMULATE_OPTIONS[option])
        argv += [option] if value is None else [option, value]
    if draw(st.booleans()):
        argv.append("--json")
    return argv


def refuse_constant(name: str):
    raise ValueError(f"not strict JSON: {name}")


def run_cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as stop:  # argparse
            code = stop.code
    return code, out.getvalue(), err.getvalue()


@fast(300)
@given(argv=simulate_argv())
def test_simulate_command_lines_end_with_0_2_or_3(argv):
    code, out, err = run_cli(argv)
    event(f"exit {code}")
    assert code in (0, 2, 3), (code, err)
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if "error:" in line]
    if code == 2:
        assert len(errors) == 1, err
        assert out == ""
        return
    assert errors == [], err
    if "--json" in argv:
        data = json.loads(out.splitlines()[-1], parse_constant=refuse_constant)
        assert data["status"] in {s.value for s in Status}
        assert (data["status"] == "ok") == (code == 0)
        assert set(data["iae"]) == {"x", "y", "z", "psi"}


# --------------------------------------------------------------------------------------------
# json_safe
# --------------------------------------------------------------------------------------------

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
LEAVES = (ANY_FLOAT | st.integers() | st.booleans() | st.none() | st.text(max_size=5)
          | ANY_FLOAT.map(np.float64) | st.floats(width=32).map(np.float32)
          | st.lists(ANY_FLOAT, max_size=4).map(np.array))
KEYS = st.text(max_size=5) | ANY_FLOAT | st.integers() | st.booleans() | st.none()


def nested(leaves, keys):
    return st.recursive(leaves, lambda inner: st.lists(inner, max_size=4)
                        | st.tuples(inner, inner) | st.dictionaries(keys, inner, max_size=4),
                        max_leaves=20)


def expected(x):
    """What strict JSON of ``x`` must hold: non-finite floats as None, sequences as lists."""
    if isinstance(x, np.ndarray):
        return expected(x.tolist())
    if isinstance(x, np.generic):
        return expected(x.item())
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, list | tuple):
        return [expected(v) for v in x]
    if isinstance(x, dict):
        return {k: expected(v) for k, v in x.items()}
    return x


@fast(300)
@given(data=nested(LEAVES, KEYS))
def test_json_safe_gives_strict_json_for_any_nested_floats(data):
    text = json.dumps(json_safe(data), allow_nan=False)
    json.loads(text, parse_constant=refuse_constant)


@fast(200)
@given(data=nested(LEAVES, st.text(max_size=5)))
def test_json_safe_keeps_every_finite_value(data):
    text = json.dumps(json_safe(data), allow_nan=False)
    assert json.loads(text) == expected(data)


# --------------------------------------------------------------------------------------------
# Failed --out runs leave nothing behind
# --------------------------------------------------------------------------------------------

def snapshot(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@st.composite
def blocked_out_run(draw):
    """A command whose planned output file already exists as a folder, and that folder."""
    command = draw(st.sampled_from(["simulate", "reproduce", "interpretations"]))
    if command == "simulate":
        experiment = draw(st.sampled_from(["hover", "circle"]))
        controller = draw(st.sampled_from(["sf", "sf-eso", "pid"]))
        stem = f"{experiment}_{controller}"
        planned = [f"{stem}.csv", f"{stem}_time.png", f"{stem}_eso.png"]
        argv = ["simulate", "--experiment", experiment, "--controller", controller,
                "--duration", "0.05"]
    elif command == "reproduce":
        figures, csv = draw(st.booleans()), draw(st.booleans())
        planned = output_names(figures=figures, csv=csv)
        argv = ["reproduce", "--duration", "0.05"]
        argv += [] if figures else ["--no-figures"]
        argv += [] if csv else ["--no-csv"]
    else:
        planned = ["interpretations.md", "interpretations.json"]
        argv = ["interpretations"]
    blocked = draw(st.lists(st.sampled_from(planned), min_size=1, max_size=3, unique=True))
    nested_out = draw(st.booleans())
    return argv, blocked, nested_out


@fast(40)
@given(run=blocked_out_run(), existing=st.lists(st.sampled_from(["notes.txt", "old.csv"]),
                                                unique=True))
def test_a_refused_out_run_leaves_no_new_file(run, existing):
    argv, blocked, nested_out = run
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "results" / ("run" if nested_out else "")
        for name in blocked:
            (out / name).mkdir(parents=True)
        for name in existing:
            (out / name).write_text("kept\n")
        before = snapshot(Path(tmp))
        code, stdout, err = run_cli([*argv, "--out", str(out)])
        assert code == 2, err
        assert "Is a directory" in err and any(name in err for name in blocked), err
        assert snapshot(Path(tmp)) == before
        assert all((out / name).read_text() == "kept\n" for name in existing)
        assert stdout == ""


@fast(30)
@given(bad=st.sampled_from([["--omega-q", "0"], ["--dt", "0.003"], ["--reading", "literal"],
                            ["--execution", "sampled"], ["--record-every", "0"],
                            ["--controller", "pid", "--feedback", "true"]]),
       depth=st.integers(min_value=1, max_value=3))
def test_a_refused_run_creates_no_out_folder(bad, depth):
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp).joinpath(*(f"level{i}" for i in range(depth)))
        code, stdout, err = run_cli(["simulate", "--duration", "0.05", "--out", str(out), *bad])
        assert code == 2, err
        assert stdout == ""
        assert list(Path(tmp).iterdir()) == []
