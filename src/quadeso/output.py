"""Safe output: check an output folder before computing, and write files atomically.

A command that writes files calls :func:`prepare_output_dir` before it computes anything, so a
folder that cannot be used is reported at once, in one line, and not after minutes of
simulation.  Every file is then written with :func:`atomic_write`: the content goes to a hidden
temporary file next to the final one and is renamed onto the final name only once complete, so
an interrupted or failed write never leaves a truncated file under the final name.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from quadeso.errors import OutputError

__all__ = ["OutputDir", "OutputError", "atomic_write", "atomic_write_text", "ensure_folder",
           "prepare_output_dir"]

_TEMP_SUFFIX = ".part"
_TEMP_NAME_KEEP = 200
"""Characters of the final name kept in a temporary name (file names are at most 255)."""


def _reason(err: OSError) -> str:
    """The operating system's reason of ``err`` ("Permission denied", ...)."""
    return err.strerror or str(err)


@dataclass(frozen=True)
class OutputDir:
    """An output folder checked by :func:`prepare_output_dir`.

    Usable wherever a path is expected (``os.fspath``, ``Path(out)``, ``out / "name"``).

    Attributes
    ----------
    path : Path
        The resolved folder.
    created : tuple of Path
        Folders :func:`prepare_output_dir` created, outermost first.
    """

    path: Path
    created: tuple[Path, ...] = ()

    def __fspath__(self) -> str:
        return os.fspath(self.path)

    def __str__(self) -> str:
        return str(self.path)

    def __truediv__(self, name: str | os.PathLike) -> Path:
        return self.path / name

    def discard_if_empty(self) -> list[Path]:
        """Remove the folders that were created for this output and are still empty.

        Call it when a command fails before writing anything, so that it leaves nothing
        behind.  Folders that existed before, or that now hold files, are kept.

        Returns
        -------
        list of Path
            The folders removed, innermost first.
        """
        removed = []
        for folder in reversed(self.created):
            try:
                folder.rmdir()
            except FileNotFoundError:
                continue
            except OSError:
                break  # not empty: its parents are not empty either
            removed.append(folder)
        return removed


def _refuse(what: str, shown: Path, reason: str, culprit: Path | None = None,
            target: Path | None = None) -> OutputError:
    """The OutputError of an unusable output folder ``shown`` (``culprit`` is what failed)."""
    where = "" if culprit is None or culprit in (shown, target) else f"{culprit}: "
    return OutputError(f"cannot use {what} {shown}: {where}{reason}")


def prepare_output_dir(path: str | os.PathLike, names: Iterable[str] = (),
                       what: str = "--out") -> OutputDir:
    """Check that ``path`` can receive the files ``names``, creating the folder if needed.

    Call it before any computation.  Missing folders are created (and remembered, see
    :meth:`OutputDir.discard_if_empty`), then a temporary file is created and deleted inside
    to prove the folder is writable.

    Parameters
    ----------
    path : path-like
        The output folder.
    names : iterable of str
        File names that will be written into it; none of them may be an existing folder.
    what : str
        How the user named the folder (an option such as ``--out``), for the message.

    Returns
    -------
    OutputDir
        The resolved folder and the folders created for it.

    Raises
    ------
    OutputError
        With a one-line message naming the path and the operating system's reason, when the
        path exists and is not a folder, lies under a file, cannot be created (missing
        permission, read-only or virtual file system, name too long) or is not writable, or
        when one of ``names`` exists there as a folder.
    """
    path = Path(path).expanduser()
    if isinstance(names, str):
        names = [names]
    try:
        target = path.resolve()
    except OSError as err:
        raise _refuse(what, path, _reason(err)) from err
    except RuntimeError as err:  # a symbolic link loop
        raise _refuse(what, path, str(err)) from err
    created: list[Path] = []
    try:
        _make_folders(target, path, what, created)
        _check_names(target, path, names, what)
        _probe(target, path, what)
    except BaseException:
        OutputDir(target, tuple(created)).discard_if_empty()
        raise
    return OutputDir(target, tuple(created))


def _make_folders(target: Path, shown: Path, what: str, created: list[Path]) -> None:
    """Create ``target`` and its missing parents, appending each created folder."""
    missing = []
    folder = target
    while True:
        try:
            is_dir = folder.is_dir()
            exists = is_dir or folder.exists()
        except OSError as err:
            raise _refuse(what, shown, _reason(err), folder, target) from err
        if exists:
            if not is_dir:
                raise _refuse(what, shown, os.strerror(errno.ENOTDIR), folder, target)
            break
        missing.append(folder)
        if folder.parent == folder:
            break
        folder = folder.parent
    for folder in reversed(missing):
        try:
            folder.mkdir()
        except FileExistsError:
            if not folder.is_dir():
                raise _refuse(what, shown, os.strerror(errno.ENOTDIR), folder, target) from None
        except OSError as err:
            raise _refuse(what, shown, _reason(err), folder, target) from err
        else:
            created.append(folder)


def _check_names(target: Path, shown: Path, names: Iterable[str], what: str) -> None:
    """Refuse a planned file name that is an existing folder (or not a valid name)."""
    for name in names:
        file = target / name
        try:
            is_dir = file.is_dir()
        except OSError as err:
            raise _refuse(what, shown, _reason(err), file, target) from err
        if is_dir:
            raise _refuse(what, shown, os.strerror(errno.EISDIR), file, target)


def _probe(target: Path, shown: Path, what: str) -> None:
    """Create and delete a temporary file in ``target``."""
    try:
        probe = _new_temp(target, ".quadeso-write-test")
        probe.unlink()
    except OSError as err:
        raise _refuse(what, shown, _reason(err)) from err


def _new_temp(folder: Path, stem: str) -> Path:
    """Create a new empty file ``folder/{stem}.<random>.part`` (mode 0666 less the umask)."""
    for _ in range(100):
        tmp = folder / f"{stem}.{secrets.token_hex(4)}{_TEMP_SUFFIX}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), os.fspath(folder))


def ensure_folder(folder: str | os.PathLike) -> Path:
    """Create ``folder`` and its parents if missing; OutputError naming it if that fails."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"cannot create folder {folder}: {_reason(err)}") from err
    return folder


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Write a file so that it appears complete under its name, or not at all.

    ``write(tmp)`` writes the content to ``tmp``, a hidden temporary file
    (``.{name}.<random>.part``) in the same folder, which then replaces ``path`` in one
    rename.  If ``write`` raises anything (including KeyboardInterrupt) the temporary file is
    removed, an existing file at ``path`` is left untouched and the exception propagates.

    Parameters
    ----------
    path : path-like
        Final file name; its folder must exist.
    write : callable
        Called once with the temporary path.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputError
        For an OSError while creating, writing or renaming, with a message naming ``path``.
    """
    path = Path(path)
    try:
        tmp = _new_temp(path.parent, "." + path.name[:_TEMP_NAME_KEEP])
    except OSError as err:
        raise OutputError(f"cannot write {path}: {_reason(err)}") from err
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        if isinstance(err, OSError) and not isinstance(err, OutputError):
            raise OutputError(f"cannot write {path}: {_reason(err)}") from err
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` with :func:`atomic_write`."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding=encoding))
