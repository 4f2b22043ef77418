"""Study files: axes, refusals, batch equality, chunk-size and resume invariance, Parquet."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import tomli_w

import quadeso
from quadeso.cli import main
from quadeso.disturbances import no_disturbance
from quadeso.errors import ConfigError, Interrupted, OutputError
from quadeso.experiments import experiment_config
from quadeso.scenario_file import loads_scenario, scenario_to_dict
from quadeso.sensors import Sensors
from quadeso.simulate import simulate
from quadeso.states import AXES
from quadeso.study import (
    MANIFEST,
    METRICS,
    VEHICLE_METRICS,
    chunk_path,
    load_study,
    read_study,
    row_scenario,
    run_study,
    study_from_spec,
    study_from_text,
    study_metadata,
)
from quadeso.wind import Wind

HOVER = experiment_config("hover", "sf-eso", duration=2.0)


def study_text(base=HOVER, **sections) -> str:
    """A study file with ``base`` inline and the given sections."""
    data = {"study": sections.pop("study", {}), "base": scenario_to_dict(base)}
    data.update(sections)
    return tomli_w.dumps(data)


def write(tmp_path, text, name="study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def rows(table) -> list[dict]:
    return table.replace_schema_metadata(None).to_pylist()


# ------------------------------------------------------------------------------------------
# Axes and the order of scenarios

GRID_ZIP_RANDOM = {
    "study": {"chunk": 4, "seeds": 2},
    "grid": {"estimator.omega_q": [20.0, 70.0], "controller.reference_feedforward":
             [False, True]},
    "zip": [{"plant.mass": [0.55, 0.65], "initial.yaw": [0.0, 1.0]}],
    "random": {"draws": 2, "seed": 5, "vary": {
        "plant.ixx": {"distribution": "uniform", "low": 0.005, "high": 0.0065},
        "estimator.omega_psi": {"distribution": "log-uniform", "low": 5.0, "high": 50.0},
        "disturbance.tz.offset": {"distribution": "normal", "mean": 0.0, "std": 0.5}}},
}


def test_axes_combine_as_a_cartesian_product_with_the_first_axis_outermost():
    base = experiment_config("hover", "sf-eso", duration=2.0,
                             estimator=quadeso.EsoSettings(omega_psi=10.0))
    st = study_from_text(study_text(base, **GRID_ZIP_RANDOM))
    assert st.shape == (2, 2, 2, 2, 2) and len(st) == 32 and st.n_chunks == 8
    assert st.keys == ("estimator.omega_q", "controller.reference_feedforward", "plant.mass",
                       "initial.yaw", "plant.ixx", "estimator.omega_psi",
                       "disturbance.tz.offset", "seed")
    p0, p1, p31 = st.point(0), st.point(1), st.point(31)
    assert (p0["estimator.omega_q"], p0["seed"], p1["seed"]) == (20.0, 0, 1)
    assert p1["plant.ixx"] == p0["plant.ixx"]  # seeds vary fastest
    assert p31["estimator.omega_q"] == 70.0 and p31["plant.mass"] == 0.65
    assert p31["initial.yaw"] == 1.0  # zipped with the mass
    draws = [st.point(i)["plant.ixx"] for i in (0, 2)]
    assert draws[0] != draws[1] and all(0.005 <= d <= 0.0065 for d in draws)
    assert all(5.0 <= st.point(i)["estimator.omega_psi"] <= 50.0 for i in range(32))
    sc = st.scenario(31)
    assert sc.estimator.omega_q == 70.0 and sc.plant.mass == 0.65
    assert sc.controller.reference_feedforward is True and sc.seed == 1
    assert sc.disturbance.tz.offset == st.point(31)["disturbance.tz.offset"]
    # the same seed draws the same values, another seed others
    again = study_from_text(study_text(base, **GRID_ZIP_RANDOM))
    assert [again.point(i) for i in range(32)] == [st.point(i) for i in range(32)]
    other = dict(GRID_ZIP_RANDOM, random={**GRID_ZIP_RANDOM["random"], "seed": 6})
    assert study_from_text(study_text(base, **other)).point(0)["plant.ixx"] != draws[0]


def test_keys_may_be_quoted_or_dotted_or_nested_tables():
    base = tomli_w.dumps({"base": scenario_to_dict(HOVER)})
    for grid in ('"estimator.omega_q" = [20.0]', "estimator.omega_q = [20.0]",
                 "estimator = { omega_q = [20.0] }"):
        st = study_from_text(f"[grid]\n{grid}\n" + base)
        assert st.keys == ("estimator.omega_q",) and st.scenario(0).estimator.omega_q == 20.0


def test_a_base_file_is_read_relative_to_the_study_file(tmp_path):
    (tmp_path / "sub").mkdir()
    path = write(tmp_path / "sub", '[study]\nbase = "../../scenarios/x.toml"\n'
                 '[grid]\nseed = [1, 2]\n')
    with pytest.raises(ConfigError, match=r"study\.toml:2: study\.base: no such scenario"):
        load_study(path)
    root = Path(__file__).resolve().parents[1]
    path = write(tmp_path, f'[study]\nbase = "{root}/scenarios/hover_sf.toml"\n'
                 '[grid]\nseed = [1, 2]\n')
    st = load_study(path)
    assert st.base == experiment_config("hover", "sf") and len(st) == 2


@pytest.mark.parametrize("sections,where,words", [
    ({"grid": {"estimator.omega_qq": [1.0]}}, "grid.estimator.omega_qq",
     "no such key: estimator (EsoSettings) has omega_q"),
    ({"grid": {"rotors.speed_max": [900.0]}}, "grid.rotors.speed_max",
     "rotors is None in the base"),
    ({"grid": {"estimator.omega_q": 3.0}}, "grid.estimator.omega_q",
     "must be a list of values"),
    ({"grid": {"estimator.omega_q": []}}, "grid.estimator.omega_q", "at least one value"),
    ({"grid": {"estimator.omega_q": [1.0], "estimator": [{"omega_q": 2.0}]}}, "",
     "'estimator.omega_q' lies inside 'estimator', which varies too"),
    ({"grid": {"plant.mass": [0.5]}, "zip": [{"plant.mass": [0.6]}]}, "",
     "'plant.mass' varies on two axes"),
    ({"zip": [{"plant.mass": [0.5, 0.6], "plant.ixx": [0.005]}]}, "zip[0]",
     "as many values each"),
    ({"random": {"draws": 3, "vary": {"plant.mass": {"distribution": "beta"}}}},
     "random.vary.plant.mass.distribution", "must be one of ['uniform'"),
    ({"random": {"draws": 3, "vary": {"plant.mass": {"distribution": "uniform", "low": 1.0,
                                                     "high": 0.5}}}},
     "random.vary.plant.mass.high", "must be > low"),
    ({"random": {"vary": {"plant.mass": {"distribution": "normal", "mean": 1.0,
                                         "std": 0.1}}}}, "random", "needs draws"),
    ({"random": {"draws": 2, "vary": {"plant.mass": {"distribution": "normal",
                                                     "mean": 1.0, "sd": 0.1}}}},
     "random.vary.plant.mass.sd", "unknown key; normal has mean, std"),
    ({"study": {"chunk": 0}, "grid": {"seed": [1]}}, "study.chunk", "whole number >= 1"),
    ({"study": {"seeds": -2}}, "study.seeds", "must be >= 1"),
    ({"study": {"chunks": 3}}, "study.chunks", "unknown key; [study] has base, chunk, seeds"),
    ({"sweep": {}}, "sweep", "unknown key; a study file has study, base"),
    ({}, "", "varies nothing"),
])
def test_bad_study_files_are_refused_naming_line_and_key(sections, where, words):
    text = study_text(**sections)
    with pytest.raises(ConfigError) as info:
        study_from_text(text, "s.toml")
    message = str(info.value)
    assert words in message, message
    if where:
        from quadeso.scenario_file import key_lines

        assert message.startswith(f"s.toml:{key_lines(text)[where]}: {where}: "), message


def test_a_value_a_record_refuses_names_the_study_line_and_the_scenario(tmp_path):
    text = study_text(grid={"estimator.omega_q": [20.0, -5.0]})
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        run_study(load_study(path), tmp_path / "out")
    from quadeso.scenario_file import key_lines

    line = key_lines(text)["grid.estimator.omega_q"]
    message = str(info.value)
    assert message.startswith(f"{path}:{line}: estimator.omega_q: scenario 1 of the study"), \
        message
    assert "must be" in message
    assert not list((tmp_path / "out").glob("part-*"))  # refused before anything ran
    # a value refused when its scenario is built (a key a batch does not vary)
    st = study_from_text(study_text(grid={"estimator.order_q": [5, 99]}), "s.toml")
    with pytest.raises(ConfigError, match=r"^s\.toml:\d+: estimator\.order_q: scenario 1 of "
                                          r"the study: ESO order_q must be between 5 "):
        run_study(st, tmp_path / "out2")


# ------------------------------------------------------------------------------------------
# Results: equal to single runs, whatever the chunk size


MIXED = study_text(
    study={"chunk": 5},
    grid={"controller": [{"kind": "dfl", "compensate": False}, {"kind": "dfl"}],
          "estimator.init": ["zero", "true"],  # 'true' cannot be batched: one by one
          "estimator.order_q": [5, 6],  # not a batch field: groups
          "plant.mass": [0.55, 0.6, 0.7]})


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mixed")
    st = study_from_text(MIXED, "mixed.toml")
    run = run_study(st, folder / "c5")
    return st, folder, run, read_study(folder / "c5")


def test_every_row_equals_its_single_run(mixed):
    st, _, run, table = mixed
    assert run.complete and run.scenarios == len(st) == 24 and table.num_rows == 24
    data = rows(table)
    assert [r["index"] for r in data] == list(range(24))
    for i in (0, 5, 13, 22, 23):
        single = simulate(st.scenario(i))
        row = data[i]
        assert row["label"] == single.label and row["status"] == single.status.value
        assert row["message"] == single.message and row["t_stop"] == single.t_stop
        assert row["t_fail"] is None
        for m in METRICS:
            for a in AXES:
                assert row[f"{m}_{a}"] == pytest.approx(getattr(single.metrics, m)[a],
                                                        rel=1e-9, abs=1e-15), (i, m, a)
        assert row["max_tilt"] == pytest.approx(single.metrics.max_tilt, rel=1e-12)
        assert row["thrust_rms"] == pytest.approx(single.metrics.thrust_rms, rel=1e-9)
        assert row["saturated_s"] is None  # no rotors: an empty cell, not a number
    assert {r["label"] for r in data} == {"SF", "SF-ESO"}
    assert json.loads(data[0]["controller"]) == {"kind": "dfl", "compensate": False}


@pytest.mark.parametrize("chunk", [1, 7, 24, 1000])
def test_the_dataset_is_the_same_for_any_chunk_size(mixed, chunk, tmp_path):
    st, _, _, table = mixed
    import dataclasses

    run = run_study(dataclasses.replace(st, chunk=chunk), tmp_path / "out")
    assert run.n_chunks == -(-24 // chunk)
    assert rows(read_study(tmp_path / "out")) == rows(table)


def test_the_parquet_files_carry_schema_version_base_and_study(mixed):
    st, folder, _, table = mixed
    names = table.schema.names
    assert names[:6] == ["index", "controller", "estimator.init", "estimator.order_q",
                         "plant.mass", "label"]
    assert names[6:10] == ["status", "message", "t_stop", "t_fail"]
    assert names[10:] == [f"{m}_{a}" for m in METRICS for a in AXES] + list(VEHICLE_METRICS)
    types = dict(zip(names, table.schema.types, strict=True))
    assert types["index"] == pa.int64() and types["estimator.order_q"] == pa.int64()
    assert types["plant.mass"] == pa.float64() and types["estimator.init"] == pa.string()
    assert types["controller"] == pa.string() and types["t_fail"] == pa.float64()
    meta = study_metadata(chunk_path(folder / "c5", 1))
    assert meta["quadeso_version"] == quadeso.__version__
    assert meta["rows"] == [5, 10] and meta["chunk"] == 1
    assert loads_scenario(meta["base_scenario"]) == st.base
    assert meta["study"]["n_scenarios"] == 24
    manifest = json.loads((folder / "c5" / MANIFEST).read_text())
    assert manifest["n_chunks"] == 5 and manifest["study"] == meta["study"]
    # the whole folder is one dataset for pyarrow (the manifest's name starts with _)
    assert pq.read_table(folder / "c5").num_rows == 24


def test_failed_scenarios_have_their_status_message_and_time(tmp_path):
    st = study_from_text(study_text(grid={"initial.thrust": [6.0, 0.0]}))
    run_study(st, tmp_path / "out")
    data = rows(read_study(tmp_path / "out"))
    assert [r["status"] for r in data] == ["ok", "singular-thrust"]
    assert data[1]["t_fail"] == 0.0 and "singular" in data[1]["message"]
    assert data[0]["t_fail"] is None


NOISY = experiment_config("hover", "sf-eso", feedback="estimated", disturbance=no_disturbance(),
                          execution="sampled", control_rate=500.0, duration=1.0, wind=Wind(),
                          sensors=Sensors(position_noise=1e-3), seed=0)


def test_same_seed_same_noise_for_any_chunk_size_and_number_of_threads(tmp_path,
                                                                        monkeypatch):
    text = study_text(NOISY, study={"seeds": [3, 4, 3]},
                      grid={"sensors.position_noise": [1e-3, 2e-3]})
    st = study_from_text(text)
    run_study(st, tmp_path / "a")
    import dataclasses

    import quadeso.batch

    monkeypatch.setattr(quadeso.batch, "BATCH_THREADS", 1)
    run_study(dataclasses.replace(st, chunk=2), tmp_path / "b")
    a, b = rows(read_study(tmp_path / "a")), rows(read_study(tmp_path / "b"))
    assert a == b
    assert a[0]["iae_x"] == a[2]["iae_x"] != a[1]["iae_x"]  # seed 3, 3 and 4
    single = simulate(st.scenario(4))
    assert a[4]["iae_x"] == pytest.approx(single.metrics.iae["x"], rel=1e-12)


# ------------------------------------------------------------------------------------------
# Nothing lost: interrupted, resumed, the same dataset


def test_an_interrupted_study_keeps_its_chunks_and_resumes_to_the_same_dataset(mixed,
                                                                              tmp_path):
    st, _, _, table = mixed
    out = tmp_path / "out"

    def stop_after_two(k, written):
        if written == 2:
            raise KeyboardInterrupt

    with pytest.raises(Interrupted) as info:
        run_study(st, out, on_chunk=stop_after_two)
    partial = info.value.partial
    assert partial.written == (0, 1) and not partial.complete
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "part-000000.parquet",
                                                     "part-000001.parquet"]
    with pytest.raises(ConfigError, match="3 of 5 chunks missing"):
        read_study(out)
    assert read_study(out, complete=False).num_rows == 10
    with pytest.raises(OutputError, match="already holds a study dataset"):
        run_study(st, out)
    ran = []
    run = run_study(st, out, resume=True, on_chunk=lambda k, w: ran.append(k))
    assert ran == [2, 3, 4] and run.kept == (0, 1) and run.complete
    assert rows(read_study(out)) == rows(table)
    # a resume refuses another study
    other = study_from_text(MIXED.replace("0.55", "0.56"))
    with pytest.raises(ConfigError, match="differs from the one in"):
        run_study(other, out, resume=True)


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGKILL, -9)])
def test_a_killed_study_command_resumes_to_the_same_dataset(sig, code, tmp_path, capsys):
    # 120 chunks of one 2 s scenario: still running when the first chunk appears
    text = study_text(study={"chunk": 1}, grid={"estimator.omega_q": [20.0, 30.0, 40.0],
                                                "plant.mass": list(np.linspace(0.5, 0.7, 40))})
    path = write(tmp_path, text)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "quadeso", "study", str(path), "--out",
                             str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        while not chunk_path(out, 0).exists() and proc.poll() is None:
            time.sleep(0.01)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    if sig == signal.SIGINT:
        assert "interrupted" in err and "--resume" in err
    kept = sorted(out.glob("part-*.parquet"))
    assert 1 <= len(kept) < 120
    assert main(["study", str(path), "--out", str(out), "--resume"]) == 0
    assert f"({120 - len(kept)} run in" in capsys.readouterr().out
    assert main(["study", str(path), "--out", str(tmp_path / "whole")]) == 0
    assert rows(read_study(out)) == rows(read_study(tmp_path / "whole"))


def test_the_shipped_study_file_loads():
    root = Path(__file__).resolve().parents[1]
    st = load_study(root / "studies" / "omega_q_vs_noise.toml")
    assert st.shape == (12, 6, 4) and len(st) == 288
    assert st.keys == ("estimator.omega_q", "sensors.position_noise", "seed")
    assert st.base == quadeso.load_scenario(root / "scenarios" / "hover_sf-eso_realistic.toml")
    omega = [st.point(i)["estimator.omega_q"] for i in range(0, 288, 24)]
    assert omega[0] == 5.0 and omega[-1] == 200.0 and omega == sorted(omega)


def test_a_study_on_a_dask_cluster_equals_the_local_run(mixed, tmp_path):
    distributed = pytest.importorskip("distributed")
    st, _, _, table = mixed
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        def stop_after_one(k, written):
            if written == 1:
                raise KeyboardInterrupt

        with pytest.raises(Interrupted):
            run_study(st, tmp_path / "out", scheduler=cluster.scheduler_address,
                      on_chunk=stop_after_one)
        assert len(list((tmp_path / "out").glob("part-*.parquet"))) == 1
        with distributed.Client(cluster.scheduler_address) as client:
            run = run_study(st, tmp_path / "out", scheduler=client, resume=True)
            assert len(run.written) == 4 and run.complete
            assert client.status == "running"  # a client given is left open
    assert rows(read_study(tmp_path / "out")) == rows(table)


def test_a_row_is_regenerated_from_its_own_parquet_file(tmp_path):
    text = study_text(study={"chunk": 3}, **{k: v for k, v in GRID_ZIP_RANDOM.items()
                                             if k in ("zip", "random")})
    text = text.replace('"estimator.omega_psi" = ', '"estimator.omega_q" = ')
    st = study_from_text(text)
    assert len(st) == 4
    run_study(st, tmp_path / "out")
    assert study_from_spec(st.spec()).spec() == st.spec()
    data = rows(read_study(tmp_path / "out"))
    for i in (0, 3):
        sc = row_scenario(chunk_path(tmp_path / "out", i // 3), i)
        assert sc == st.scenario(i) == row_scenario(tmp_path / "out", i)
        assert simulate(sc).metrics.iae["x"] == pytest.approx(data[i]["iae_x"], rel=1e-9)
    with pytest.raises(ConfigError, match="no row 4; the study has rows 0 to 3"):
        row_scenario(tmp_path / "out", 4)
