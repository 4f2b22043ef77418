"""Output folders are checked before anything runs, and files appear complete or not at all."""

import errno
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from quadeso.errors import OutputError, QuadesoError
from quadeso.export import json_safe, write_json
from quadeso.output import atomic_write, atomic_write_text, prepare_output_dir

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs /proc")


def listing(folder: Path) -> set[str]:
    """Every name under ``folder``, hidden ones included."""
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def assert_one_line(err: OutputError, *needles: str) -> None:
    text = str(err)
    assert "\n" not in text
    for needle in needles:
        assert needle in text, text


def test_output_error_is_a_quadeso_error_and_an_os_error():
    assert issubclass(OutputError, QuadesoError)
    assert issubclass(OutputError, OSError)


def test_a_regular_file_is_refused(tmp_path):
    target = tmp_path / "results"
    target.write_text("keep me")
    with pytest.raises(OutputError) as info:
        prepare_output_dir(target, ["tables.json"])
    assert_one_line(info.value, "--out", str(target), "Not a directory")
    assert target.read_text() == "keep me"


@pytest.mark.skipif(not os.path.exists("/dev/null"), reason="needs /dev/null")
def test_dev_null_is_refused():
    with pytest.raises(OutputError) as info:
        prepare_output_dir(Path("/dev/null"), [], what="--out")
    assert_one_line(info.value, "/dev/null", "Not a directory")


def test_a_folder_under_a_file_is_refused_and_nothing_is_created(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OutputError) as info:
        prepare_output_dir(blocker / "sub" / "deeper", [])
    assert_one_line(info.value, str(blocker / "sub" / "deeper"), str(blocker),
                    "Not a directory")
    assert listing(tmp_path) == {"file"}


def test_a_name_longer_than_the_file_system_allows_is_refused(tmp_path):
    long = tmp_path / "new" / ("a" * 300)
    with pytest.raises(OutputError) as info:
        prepare_output_dir(long, [])
    assert_one_line(info.value, os.strerror(errno.ENAMETOOLONG))
    assert listing(tmp_path) == set()  # the "new" folder made on the way is removed again


def test_a_planned_file_that_is_a_folder_is_refused(tmp_path):
    (tmp_path / "fig2_hover.png").mkdir()
    with pytest.raises(OutputError) as info:
        prepare_output_dir(tmp_path, ["tables.json", "fig2_hover.png"])
    assert_one_line(info.value, str(tmp_path / "fig2_hover.png"), "Is a directory")


def test_the_option_name_appears_in_the_message(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputError, match=r"^cannot use --figures-dir "):
        prepare_output_dir(tmp_path / "f", [], what="--figures-dir")


@linux_only
@pytest.mark.parametrize("path", ["/proc/quadeso-out", "/proc/quadeso-out/sub"])
def test_a_folder_that_cannot_be_created_is_refused(path):
    with pytest.raises(OutputError) as info:
        prepare_output_dir(Path(path), [])
    assert_one_line(info.value, path)
    assert not Path(path).exists()


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="permissions do not bind root")
def test_a_read_only_folder_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(OutputError) as info:
            prepare_output_dir(locked, [])
        assert_one_line(info.value, str(locked), "Permission denied")
        with pytest.raises(OutputError):
            prepare_output_dir(locked / "sub", [])
    finally:
        locked.chmod(0o700)
    assert listing(locked) == set()


def test_prepare_creates_the_folders_and_discard_removes_only_those(tmp_path):
    (tmp_path / "existing").mkdir()
    out = prepare_output_dir(tmp_path / "existing" / "a" / "b", ["tables.json"])
    assert out.path == (tmp_path / "existing" / "a" / "b").resolve()
    assert out.path.is_dir()
    assert out.created == (tmp_path / "existing" / "a", tmp_path / "existing" / "a" / "b")
    assert listing(out.path) == set()  # the write probe is gone
    assert Path(out) == out.path and out / "x.csv" == out.path / "x.csv"
    out.discard_if_empty()
    assert listing(tmp_path) == {"existing"}


def test_discard_keeps_a_folder_that_received_files(tmp_path):
    out = prepare_output_dir(tmp_path / "a" / "b", [])
    (out.path / "tables.json").write_text("{}")
    assert out.discard_if_empty() == []
    assert (tmp_path / "a" / "b" / "tables.json").exists()


def test_an_existing_folder_is_accepted_and_never_discarded(tmp_path):
    out = prepare_output_dir(tmp_path, ["tables.json"])
    assert out.created == ()
    out.discard_if_empty()
    assert tmp_path.is_dir()


def test_atomic_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "data.txt"
    path.write_text("old")
    seen = []

    def write(tmp: Path) -> None:
        seen.append(tmp)
        assert tmp.parent == tmp_path and tmp.name.startswith(".data.txt.")
        assert tmp.name.endswith(".part")
        assert path.read_text() == "old"  # the final file changes only at the rename
        tmp.write_text("new")

    assert atomic_write(path, write) == path
    assert path.read_text() == "new"
    assert listing(tmp_path) == {"data.txt"}
    assert not seen[0].exists()


@pytest.mark.parametrize("exc", [ValueError("bad data"), KeyboardInterrupt()])
def test_a_failing_writer_leaves_neither_final_nor_temporary_file(tmp_path, exc):
    def write(tmp: Path) -> None:
        tmp.write_text("half of it")
        raise exc

    with pytest.raises(type(exc)):
        atomic_write(tmp_path / "out.csv", write)
    assert listing(tmp_path) == set()


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt()])
def test_a_failing_writer_leaves_an_existing_file_untouched(tmp_path, exc):
    path = tmp_path / "tables.json"
    path.write_text('{"previous": 1}')

    def write(tmp: Path) -> None:
        tmp.write_text('{"trunc')
        raise exc

    with pytest.raises(type(exc)):
        atomic_write(path, write)
    assert path.read_text() == '{"previous": 1}'
    assert listing(tmp_path) == {"tables.json"}


def test_an_os_error_while_writing_becomes_an_output_error_naming_the_file(tmp_path):
    def write(tmp: Path) -> None:
        raise OSError(28, "No space left on device")

    with pytest.raises(OutputError) as info:
        atomic_write(tmp_path / "big.csv", write)
    assert_one_line(info.value, str(tmp_path / "big.csv"), "No space left on device")
    assert listing(tmp_path) == set()


def test_writing_onto_a_folder_fails_cleanly(tmp_path):
    (tmp_path / "fig.png").mkdir()
    with pytest.raises(OutputError, match=r"fig\.png"):
        atomic_write_text(tmp_path / "fig.png", "x")
    assert listing(tmp_path) == {"fig.png"}


def test_writing_into_a_missing_folder_is_an_output_error(tmp_path):
    with pytest.raises(OutputError, match="missing"):
        atomic_write_text(tmp_path / "missing" / "a.txt", "x")


def test_plots_save_closes_the_figure_even_when_saving_fails(tmp_path):
    import matplotlib.pyplot as plt

    from quadeso.plots import save

    fig = plt.figure()
    (tmp_path / "fig.png").mkdir()
    with pytest.raises(OutputError):
        save(fig, tmp_path / "fig.png")
    assert not plt.fignum_exists(fig.number)
    assert listing(tmp_path) == {"fig.png"}
    fig = plt.figure()
    assert save(fig, tmp_path / "ok.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not plt.fignum_exists(fig.number)
    assert listing(tmp_path) == {"fig.png", "ok.png"}


def test_json_safe_turns_non_finite_values_into_none():
    from quadeso.status import Status

    data = {"nan": float("nan"), "inf": math.inf, "list": [1.0, -math.inf, np.float64(np.nan)],
            "tuple": (np.float32(2.5), np.int64(3), np.bool_(True)),
            "array": np.array([[1.0, np.nan], [np.inf, 4.0]]), "status": Status.DIVERGED,
            np.int64(7): "numpy key", "nested": {"deep": [{"x": np.nan}]}}
    safe = json_safe(data)
    assert safe == {"nan": None, "inf": None, "list": [1.0, None, None],
                    "tuple": [2.5, 3, True], "array": [[1.0, None], [None, 4.0]],
                    "status": "diverged", 7: "numpy key", "nested": {"deep": [{"x": None}]}}
    assert type(safe["tuple"][1]) is int and type(safe["status"]) is str
    json.dumps(safe, allow_nan=False)


def _strict(name: str):
    raise ValueError(f"non-standard JSON constant {name}")


def test_write_json_gives_strict_json(tmp_path):
    path = write_json({"iae": {"x": np.nan, "y": 1.5}, "v": np.array([np.inf, 2.0])},
                      tmp_path / "sub" / "tables.json")
    data = json.loads(path.read_text(), parse_constant=_strict)
    assert data == {"iae": {"x": None, "y": 1.5}, "v": [None, 2.0]}
    assert listing(tmp_path) == {"sub", "sub/tables.json"}
