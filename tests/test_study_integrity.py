"""A study folder never loses or mixes data.

Nothing is written before a study is checked; every chunk carries the study's identity and is
verified on resume and on read; a changed study, a damaged chunk, a foreign chunk or a damaged
manifest is refused naming the file (or, when asked, set aside and run again); a study too
large is refused before anything is drawn; a Dask scheduler that does not answer is refused
within the connect timeout.
"""

import http.server
import json
import shutil
import socketserver
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import tomli_w
from hypothesis import given, settings
from hypothesis import strategies as hs

from quadeso.cli import main
from quadeso.errors import ConfigError, OutputError
from quadeso.experiments import experiment_config
from quadeso.scenario_file import scenario_to_dict
from quadeso.study import (
    MANIFEST,
    MAX_SCENARIOS,
    BadChunk,
    Study,
    chunk_path,
    identity,
    read_manifest,
    read_study,
    row_scenario,
    run_study,
    study_from_text,
)
from quadeso.summary import load_dataset

BASE = experiment_config("hover", "sf-eso", duration=0.2)


def text(grid=None, base=BASE, **study) -> str:
    data = {"study": {"chunk": 1, **study}, "base": scenario_to_dict(base)}
    data["grid"] = grid if grid is not None else {"estimator.omega_q": [20.0, 40.0, 70.0]}
    return tomli_w.dumps(data)


def rows(table) -> list[dict]:
    return table.replace_schema_metadata(None).to_pylist()


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """A complete dataset of the 3-chunk study, and its rows."""
    folder = tmp_path_factory.mktemp("whole") / "out"
    run_study(study_from_text(text()), folder)
    return folder, rows(read_study(folder))


def partial(tmp_path: Path, whole, keep=(0,)) -> Path:
    """A copy of the whole dataset with only the chunks ``keep``."""
    folder = tmp_path / "out"
    shutil.copytree(whole[0], folder)
    for k in range(3):
        if k not in keep:
            chunk_path(folder, k).unlink()
    return folder


def cli(argv, capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------------------------------
# Nothing is written before the study is checked


def test_a_refused_study_writes_nothing_and_the_fixed_study_then_runs(tmp_path, capsys):
    path = tmp_path / "study.toml"
    path.write_text(text(grid={"plant.mass": [0.6, -1.0]}))
    out = tmp_path / "out"
    code, _, err = cli(["study", path, "--out", out], capsys)
    assert code == 2 and "plant.mass" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
    out.mkdir()  # an existing empty folder stays empty
    assert cli(["study", path, "--out", out], capsys)[0] == 2
    assert list(out.iterdir()) == []
    path.write_text(text(grid={"plant.mass": [0.6, 0.65]}))
    code, stdout, _ = cli(["study", path, "--out", out], capsys)
    assert code == 0 and "2 of 2 scenarios" in stdout


@pytest.mark.parametrize("scheduler", ["garbage", "", "tcp://", "tcp://host:0",
                                       "tcp://host:99999", "http://127.0.0.1:8787"])
def test_a_refused_scheduler_writes_nothing_at_once(scheduler, tmp_path, capsys):
    path = tmp_path / "study.toml"
    path.write_text(text())
    start = time.monotonic()
    code, _, err = cli(["study", path, "--out", tmp_path / "out", "--scheduler", scheduler],
                       capsys)
    assert time.monotonic() - start < 2.0
    assert code == 2 and "scheduler must be the address of a Dask scheduler" in err
    assert not (tmp_path / "out").exists()


def test_rerun_bad_needs_resume(tmp_path, capsys):
    path = tmp_path / "study.toml"
    path.write_text(text())
    code, _, err = cli(["study", path, "--out", tmp_path / "out", "--rerun-bad"], capsys)
    assert code == 2 and "add --resume" in err and not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------------------
# Identity: a resume of a changed study is refused naming the first difference


def test_the_identity_tells_70_from_70_point_0():
    a = study_from_text(text(grid={"estimator.omega_q": [20.0, 70.0]}))
    b = study_from_text(text(grid={"estimator.omega_q": [20.0, 70]}))
    assert a.scenario(1) == b.scenario(1)  # the same runs ...
    assert identity(a) != identity(b)  # ... but not the same dataset (column types)
    assert identity(a) == identity(study_from_text(text(grid={"estimator.omega_q":
                                                              [20.0, 70.0]})))


@pytest.mark.parametrize("grid,words", [
    ({"estimator.omega_q": [20.0, 40.0, 70]},
     "grid estimator.omega_q[2]: 70.0 (a float) in the folder, 70 (a whole number) here"),
    ({"estimator.omega_q": [20.0, 40.0, 71.0]},
     "grid estimator.omega_q[2]: 70.0 (a float) in"),
    ({"estimator.omega_q": [20.0, 40.0]}, "grid estimator.omega_q: 3 values in the folder, 2 "
                                          "here"),
    ({"estimator.omega_psi": [20.0, 40.0, 70.0]}, "axes[0].keys[0]: 'estimator.omega_q'"),
])
def test_a_resume_of_a_changed_study_names_the_first_difference(grid, words, whole, tmp_path):
    folder = partial(tmp_path, whole)
    before = sorted(p.name for p in folder.iterdir())
    with pytest.raises(ConfigError, match="the study differs from the one in") as info:
        run_study(study_from_text(text(grid=grid)), folder, resume=True)
    assert words in str(info.value)
    assert sorted(p.name for p in folder.iterdir()) == before


def test_a_changed_base_names_the_base_field(whole, tmp_path):
    folder = partial(tmp_path, whole)
    other = experiment_config("hover", "sf-eso", duration=0.25)
    with pytest.raises(ConfigError, match=r"base\.duration: 0\.2 \(a float\) in the folder, "
                                          r"0\.25 \(a float\) here"):
        run_study(study_from_text(text(base=other)), folder, resume=True)


# ------------------------------------------------------------------------------------------
# Chunks: verified on resume and on read, refused naming the file or set aside and rerun


def _foreign(tmp_path: Path) -> Path:
    """Chunk 1 of another study with the same keys and chunk size."""
    other = tmp_path / "other"
    run_study(study_from_text(text(grid={"estimator.omega_q": [25.0, 45.0, 75.0]})), other)
    return chunk_path(other, 1)


def _damage(folder: Path, how: str, tmp_path: Path) -> Path:
    path = chunk_path(folder, 1)
    if how == "foreign":
        shutil.copy(_foreign(tmp_path), path)
    elif how == "renamed":  # chunk 0's file under chunk 1's name
        shutil.copy(chunk_path(folder, 0), path)
    elif how == "truncated":
        data = chunk_path(folder, 0).read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "garbage":
        path.write_bytes(b"PAR1 this is not parquet PAR1")
    elif how == "no metadata":
        table = pq.read_table(chunk_path(folder, 0)).replace_schema_metadata(None)
        pq.write_table(table, path)
    elif how == "beyond":  # a chunk number the study does not have
        path = chunk_path(folder, 7)
        shutil.copy(chunk_path(folder, 0), path)
    return path


BAD = {"foreign": "belongs to another study", "renamed": "holds chunk 0 (rows [0, 1]), not "
       "chunk 1", "truncated": "cannot be read as Parquet", "empty": "cannot be read as "
       "Parquet", "garbage": "cannot be read as Parquet", "no metadata": "holds no quadeso "
       "study metadata", "beyond": "is not a chunk of"}


@pytest.mark.parametrize("how", list(BAD))
def test_a_bad_chunk_is_refused_naming_the_file_then_set_aside_and_rerun(how, whole,
                                                                         tmp_path, capsys):
    folder = partial(tmp_path, whole)
    bad = _damage(folder, how, tmp_path)
    study = study_from_text(text())
    with pytest.raises(BadChunk, match="--rerun-bad") as info:
        run_study(study, folder, resume=True)
    assert info.value.path == bad and str(bad) in str(info.value)
    assert BAD[how] in str(info.value)
    # reading the dataset refuses it too, naming the file, in the API and the CLI
    with pytest.raises(BadChunk) as info:
        read_study(folder, complete=False)
    assert BAD[how] in str(info.value) and info.value.path == bad
    code, _, err = cli(["summarize", folder, "--partial"], capsys)
    assert code == 2 and str(bad) in err and len(err.strip().splitlines()) == 1
    # set aside and run again: the same dataset as an uninterrupted run
    run = run_study(study, folder, resume=True, bad_chunks="rerun")
    assert run.complete and run.kept == (0,)
    assert rows(read_study(folder)) == whole[1]
    assert [p.name for p in (folder / "_set_aside").iterdir()] == [bad.name]


def test_a_resume_verifies_the_chunks_it_keeps_and_counts_their_failures(whole, tmp_path):
    folder = partial(tmp_path, whole, keep=(0, 2))
    run = run_study(study_from_text(text()), folder, resume=True)
    assert run.kept == (0, 2) and run.written == (1,) and run.failures == 0
    assert rows(read_study(folder)) == whole[1]


# ------------------------------------------------------------------------------------------
# The manifest


@pytest.mark.parametrize("content,words", [
    ("garbage", "not a quadeso study manifest (not JSON)"),
    ("{}", "not a complete quadeso study manifest (no 'quadeso_version'"),
    ("[]", "not a quadeso study manifest (a JSON list, not an object)"),
    ('"x"', "a JSON str, not an object"),
    ("[" * 100000, "not JSON"),
])
def test_a_damaged_manifest_is_refused_by_resume_summarize_and_row_scenario(
        content, words, whole, tmp_path, capsys):
    folder = partial(tmp_path, whole)
    (folder / MANIFEST).write_text(content)
    study = study_from_text(text())
    for call in (lambda: run_study(study, folder, resume=True), lambda: read_study(folder),
                 lambda: row_scenario(folder, 0)):
        with pytest.raises(ConfigError, match=r"study manifest|not JSON") as info:
            call()
        assert words in str(info.value) and str(folder / MANIFEST) in str(info.value)
    code, _, err = cli(["summarize", folder], capsys)
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1


def test_an_edited_manifest_is_refused(whole, tmp_path):
    folder = partial(tmp_path, whole)
    data = json.loads((folder / MANIFEST).read_text())
    data["study"]["axes"][0]["values"][0][0] = 21.0
    (folder / MANIFEST).write_text(json.dumps(data))
    with pytest.raises(ConfigError, match="does not match its identity"):
        read_manifest(folder)
    data = json.loads((whole[0] / MANIFEST).read_text())
    data["chunk"] = True
    (folder / MANIFEST).write_text(json.dumps(data))
    with pytest.raises(ConfigError, match="'chunk' must be a JSON whole number"):
        load_dataset(folder)


def test_summarize_of_a_file_says_it_needs_the_folder(whole, capsys):
    code, _, err = cli(["summarize", chunk_path(whole[0], 0)], capsys)
    assert code == 2 and "is not a folder" in err and len(err.strip().splitlines()) == 1


def test_row_scenario_of_a_damaged_chunk_file_is_refused(tmp_path):
    path = tmp_path / "part-000000.parquet"
    path.write_bytes(b"nothing")
    with pytest.raises(ConfigError, match="cannot be read as Parquet"):
        row_scenario(path, 0)


# ------------------------------------------------------------------------------------------
# The schema is the study's


def test_the_schema_is_fixed_by_the_study_not_by_the_first_chunk(tmp_path):
    # chunk 0 holds only the whole number 70; the column is still the study's float
    st = study_from_text(text(grid={"estimator.omega_q": [70, 70.5]}))
    run_study(st, tmp_path / "out")
    manifest = read_manifest(tmp_path / "out")
    assert ["estimator.omega_q", "double"] in manifest["schema"]
    for k in range(2):
        schema = pq.read_schema(chunk_path(tmp_path / "out", k))
        assert [[f.name, str(f.type)] for f in schema] == manifest["schema"]
    assert [r["estimator.omega_q"] for r in rows(read_study(tmp_path / "out"))] == [70.0, 70.5]


# ------------------------------------------------------------------------------------------
# Sizes: counted before anything is drawn


@pytest.mark.parametrize("extra,words", [
    ({"study": {"seeds": 10**9}}, "1,000,000,000 (seeds)"),
    ({"random": {"draws": 10**9, "vary": {"plant.ixx": {
        "distribution": "uniform", "low": 0.005, "high": 0.0065}}}}, "(random draws)"),
    ({"grid": {"plant.mass": list(np.linspace(0.5, 0.7, 1000)),
               "estimator.omega_q": list(np.linspace(10.0, 100.0, 1000)),
               "sensors.position_noise": list(np.linspace(0.0, 1e-3, 1000))}},
     "1,000 (grid plant.mass) x 1,000 (grid estimator.omega_q) x 1,000"),
    ({"grid": {"plant.mass": list(np.linspace(0.5, 0.7, 1000))},
      "study": {"seeds": 10**5 + 1}}, "100,001,000 scenarios (1,000 (grid plant.mass) x "
     "100,001 (seeds)); a study holds at most 100,000,000: vary fewer values, or split it "
     "into 2 or more studies (for example seeds in 2 parts)"),
])
def test_a_study_too_large_is_refused_in_under_a_second(extra, words, tmp_path):
    data = {"study": {**extra.get("study", {})}, "base": scenario_to_dict(BASE)}
    data.update({k: v for k, v in extra.items() if k != "study"})
    start = time.monotonic()
    with pytest.raises(ConfigError, match=f"a study holds at most {MAX_SCENARIOS:,}") as info:
        study_from_text(tomli_w.dumps(data))
    assert time.monotonic() - start < 1.0
    assert words in str(info.value)


def test_a_number_of_seeds_is_kept_as_a_range_and_recorded_as_a_count():
    st = study_from_text(text(grid={"estimator.omega_q": [20.0]}, seeds=10**6))
    assert len(st) == 10**6 and st.point(999_999) == {"estimator.omega_q": 20.0,
                                                      "seed": 999_999}
    assert st.spec()["axes"][1] == {"kind": "seeds", "keys": ["seed"],
                                    "definition": {"count": 10**6}}


def test_point_refuses_indices_outside_the_study_and_accepts_numpy_integers(whole):
    st = study_from_text(text())
    with pytest.raises(ConfigError, match="no scenario 3; the study has scenarios 0 to 2"):
        st.point(len(st))
    with pytest.raises(ConfigError, match="scenario index must be >= 0"):
        st.point(-1)
    assert st.point(np.int64(2)) == st.point(2)
    assert Study(st.base, st.axes, chunk=np.int64(2)).chunk == 2
    assert row_scenario(whole[0], np.int64(1)) == st.scenario(1)


# ------------------------------------------------------------------------------------------
# Dask: bounded waits against real servers on loopback


@pytest.fixture
def http_port():
    """A plain HTTP server on a loopback port (what answers at a dashboard's address)."""
    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    server = socketserver.TCPServer(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server.server_address[1]
    server.shutdown()
    server.server_close()


def test_a_server_that_is_not_a_scheduler_is_refused_within_the_timeout(http_port, tmp_path):
    pytest.importorskip("distributed")
    path = tmp_path / "study.toml"
    path.write_text(text())
    for address in (f"tcp://127.0.0.1:{http_port}", "tcp://127.0.0.1:1"):
        start = time.monotonic()
        proc = subprocess.run([sys.executable, "-m", "quadeso", "study", str(path), "--out",
                               str(tmp_path / "out"), "--scheduler", address,
                               "--connect-timeout", "1.5"], capture_output=True, text=True,
                              timeout=60)
        assert time.monotonic() - start < 15.0  # 1.5 s of waiting and the process's start
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, proc.stderr
        assert f"cannot reach the Dask scheduler {address}" in lines[0]
        assert "--connect-timeout" in lines[0]
        assert not (tmp_path / "out").exists()


def test_a_study_runs_on_a_local_cluster_by_address(whole, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        run = run_study(study_from_text(text()), tmp_path / "out",
                        scheduler=cluster.scheduler_address, connect_timeout=10.0)
    assert run.complete and rows(read_study(tmp_path / "out")) == whole[1]


def test_bad_options_of_run_study_are_refused(tmp_path):
    st = study_from_text(text())
    with pytest.raises(ConfigError, match="connect_timeout must be > 0"):
        run_study(st, tmp_path / "out", connect_timeout=0)
    with pytest.raises(ConfigError, match="bad_chunks must be one of"):
        run_study(st, tmp_path / "out", bad_chunks="delete")
    with pytest.raises(ConfigError, match="scheduler must be a Dask scheduler's address"):
        run_study(st, tmp_path / "out", scheduler=42)
    assert not (tmp_path / "out").exists()


def test_an_unwritable_folder_is_refused_before_the_checks(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError):
        run_study(study_from_text(text()), tmp_path / "file" / "out")


# ------------------------------------------------------------------------------------------
# Property: any one change of a recorded study changes its identity and is named


LEAF = hs.one_of(hs.integers(-10, 10), hs.floats(-10, 10, allow_nan=False), hs.booleans(),
                 hs.text("abc", max_size=3))
SPEC = hs.recursive(LEAF, lambda inner: hs.lists(inner, max_size=3)
                    | hs.dictionaries(hs.text("xyz", min_size=1, max_size=2), inner,
                                      max_size=3), max_leaves=12)


def _paths(value, where=""):
    """Every leaf of a JSON-like value with its path as first_difference writes it."""
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, f"{where}.{k}" if where else k)
    elif isinstance(value, list):
        for j, v in enumerate(value):
            yield from _paths(v, f"{where}[{j}]")
    else:
        yield where, value


def _set(value, path_keys, new):
    if not path_keys:
        return new
    head, *rest = path_keys
    copy = dict(value) if isinstance(value, dict) else list(value)
    copy[head] = _set(value[head], rest, new)
    return copy


def _keys(value, where=()):
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _keys(v, (*where, k))
    elif isinstance(value, list):
        for j, v in enumerate(value):
            yield from _keys(v, (*where, j))
    else:
        yield where


@given(spec=hs.dictionaries(hs.text("xyz", min_size=1, max_size=2), SPEC, min_size=1,
                            max_size=3), data=hs.data())
@settings(max_examples=200, deadline=None)
def test_any_one_change_of_a_study_changes_its_identity_and_is_named(spec, data):
    from quadeso.study.dataset import _hash
    from quadeso.study.run import first_difference

    leaves = list(_keys(spec))
    if not leaves:
        return
    where = data.draw(hs.sampled_from(leaves))
    old = spec
    for k in where:
        old = old[k]
    new_leaf = data.draw(LEAF.filter(lambda v: type(v) is not type(old) or v != old))
    changed = _set(spec, list(where), new_leaf)
    assert _hash(changed) != _hash(spec)
    path = dict(_paths(spec))
    named = [p for p in path if p and first_difference(spec, changed).startswith(p + ":")]
    assert named, first_difference(spec, changed)
    assert _hash(json.loads(json.dumps(spec))) == _hash(spec)  # a JSON round trip keeps it


# ------------------------------------------------------------------------------------------
# Property: any study file is a Study or one ConfigError, never another exception


VALUE = hs.one_of(hs.integers(-2**70, 2**70), hs.floats(allow_nan=True), hs.booleans(),
                  hs.text(max_size=4), hs.lists(hs.floats(-10, 10), max_size=3))
KEYS = hs.sampled_from(["estimator.omega_q", "plant.mass", "seed", "controller", "bogus",
                        "plant.mass.x", "dt", "duration", "controller.kind", "",
                        "disturbance.tx.terms[0].phase", "sensors"])
SECTIONS = hs.fixed_dictionaries({}, optional={
    "grid": hs.dictionaries(KEYS, hs.one_of(hs.lists(VALUE, max_size=3), VALUE), max_size=3),
    "zip": hs.lists(hs.dictionaries(KEYS, hs.lists(VALUE, max_size=3), max_size=2),
                    max_size=2),
    "random": hs.fixed_dictionaries({}, optional={
        "draws": VALUE, "seed": VALUE, "vary": hs.dictionaries(KEYS, hs.fixed_dictionaries(
            {"distribution": hs.sampled_from(["uniform", "normal", "log-uniform", "beta"])},
            optional={"low": VALUE, "high": VALUE, "mean": VALUE, "std": VALUE}),
            max_size=2)}),
    "study": hs.fixed_dictionaries({}, optional={"chunk": VALUE, "seeds": hs.one_of(
        VALUE, hs.lists(hs.integers(-5, 2**64), max_size=3))})})


@given(sections=SECTIONS)
@settings(max_examples=150, deadline=None)
def test_any_study_file_is_a_study_or_one_config_error(sections):
    data = {"base": scenario_to_dict(BASE), **sections}
    try:
        text_ = tomli_w.dumps(data)
    except (TypeError, ValueError):  # not TOML (NaN keys, ...): nothing to read
        return
    try:
        study = study_from_text(text_, "prop.toml")
    except ConfigError as err:
        assert "\n" not in str(err) and str(err)
        return
    assert 1 <= len(study) <= MAX_SCENARIOS
    study.point(len(study) - 1)  # the last point exists
