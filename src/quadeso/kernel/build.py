"""Generate, cache and load the compiled loop of one composition of blocks."""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.util
import os
import re
import sys
import tempfile
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import quadeso
from quadeso.blocks.slots import NO_SENSOR_ERROR, NO_SOURCE
from quadeso.kernel.template import BEGIN, END, HEADER

CACHE_ENV = "QUADESO_CACHE_DIR"
"""Environment variable naming the folder of generated loops (and numba's cache of them)."""


@dataclass(frozen=True, slots=True)
class Composition:
    """Which block modules form the loop, and how it executes.

    Attributes
    ----------
    plant, actuation, sensing, disturbance, reference, estimation, control, metrics : str
        Import paths of the block modules.
    sampled : bool
        False: continuous execution; True: controller and estimator at their own rate.
    source0, source1, error0, error1 : str
        Import paths of the blocks in the disturbance-source and sensor-error slots (the null
        blocks of :mod:`quadeso.blocks.slots` when empty).
    """

    plant: str
    actuation: str
    sensing: str
    disturbance: str
    reference: str
    estimation: str
    control: str
    metrics: str
    sampled: bool
    source0: str = NO_SOURCE
    source1: str = NO_SOURCE
    error0: str = NO_SENSOR_ERROR
    error1: str = NO_SENSOR_ERROR

    def modules(self) -> tuple[str, ...]:
        """Import paths of the block modules, the slots' last."""
        return (self.plant, self.actuation, self.sensing, self.disturbance, self.reference,
                self.estimation, self.control, self.metrics, self.source0, self.source1,
                self.error0, self.error1)

    @property
    def description(self) -> str:
        """One line naming the blocks and the execution."""
        names = [m.rsplit(".", 1)[-1] for m in self.modules()
                 if m not in (NO_SOURCE, NO_SENSOR_ERROR)]
        return f"{', '.join(names)}; {'sampled' if self.sampled else 'continuous'} execution"

    def source(self) -> str:
        """Python source of the loop: :mod:`quadeso.kernel.loop` with this composition's header."""
        loop = _loop_text()
        start, stop = loop.index(BEGIN), loop.index(END) + len(END)
        return loop[:start] + self.header() + loop[stop:]

    def header(self) -> str:
        """The composition lines of the loop's source."""
        return HEADER.format(description=self.description, plant=self.plant,
                             actuation=self.actuation, sensing=self.sensing,
                             disturbance=self.disturbance, reference=self.reference,
                             estimation=self.estimation, control=self.control,
                             metrics=self.metrics, sampled=self.sampled,
                             source0=self.source0, source1=self.source1, error0=self.error0,
                             error1=self.error1)


@functools.cache
def _loop_text() -> str:
    return (Path(__file__).parent / "loop.py").read_text(encoding="utf-8")


def cache_dir() -> Path:
    """Folder of generated loops: $QUADESO_CACHE_DIR, else the user's cache folder."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "quadeso" / "kernels"


COMPILED_SOURCES = ("_jit.py", "dynamics.py", "params.py", "rng.py", "signals.py",
                    "states.py", "status.py", "kernel/loop.py", "kernel/template.py", "blocks")
"""Files and folders of the package whose code the compiled loop contains."""


def _code_fingerprint() -> str:
    """Hash of the compiled code's sources: any edit to them gives new kernel names."""
    import numba

    root = Path(quadeso.__file__).parent
    digest = hashlib.sha256(f"{quadeso.__version__} {numba.__version__}".encode())
    paths = []
    for entry in COMPILED_SOURCES:
        target = root / entry
        paths += sorted(target.rglob("*.py")) if target.is_dir() else [target]
    for path in paths:
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


_PACKAGE_ROOT = str(Path(quadeso.__file__).parent)
_FINGERPRINT: list[str] = []
_LOADED: dict[Composition, ModuleType] = {}
_LOCK = threading.Lock()


def _write_source(folder: Path, name: str, source: str) -> Path:
    """``folder/name.py`` holding ``source``: written if missing, rewritten if it differs.

    The file is the loop quadeso generated for this name; one that holds anything else (cut
    short by a full disk, damaged, edited) would fail to import, with a SyntaxError on every
    run, or worse import and run other code.  Its content is compared with ``source`` (a read
    of some tens of kB) and replaced when it differs; numba then recompiles the loop once,
    since its cache is keyed on the file's time stamp.
    """
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.py"
    if not _holds(path, source):
        # Written under a temporary name and renamed, so a reader never sees half a file.
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
                fh.write(source)
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
    return path


def _holds(path: Path, source: str) -> bool:
    """Whether the file at ``path`` exists and holds exactly ``source``."""
    try:
        return path.read_bytes() == source.encode("utf-8")
    except FileNotFoundError:
        return False


def kernel_name(comp: Composition, source: str | None = None) -> str:
    """File stem of the loop of ``comp``: it hashes the loop's source and the compiled code's.

    A block module outside the package (a user's controller) is not in the package's
    fingerprint, so its own source goes into the hash too.
    """
    if not _FINGERPRINT:
        _FINGERPRINT.append(_code_fingerprint())
    source = comp.source() if source is None else source
    digest = hashlib.sha256((_FINGERPRINT[0] + source).encode())
    for module in comp.modules():
        spec = importlib.util.find_spec(module)
        if spec is not None and spec.origin and not spec.origin.startswith(_PACKAGE_ROOT):
            digest.update(Path(spec.origin).read_bytes())
    names = [m.rsplit(".", 1)[-1] for m in comp.modules()
             if m not in (NO_SOURCE, NO_SENSOR_ERROR)]
    names.append("sampled" if comp.sampled else "continuous")
    stem = re.sub(r"[^A-Za-z0-9]+", "_", "_".join(names))
    return f"quadeso_loop_{stem}_{digest.hexdigest()[:20]}"


def kernel_for(comp: Composition) -> ModuleType:
    """The loaded module of the loop of ``comp`` (generated on first use)."""
    with _LOCK:
        if comp in _LOADED:
            return _LOADED[comp]
        source = comp.source()
        name = kernel_name(comp, source)
        try:
            path = _write_source(cache_dir(), name, source)
        except OSError:
            # An unwritable cache folder costs the cache, not the run.
            path = _write_source(Path(tempfile.gettempdir()) / f"quadeso-kernels-{os.getuid()}",
                                 name, source)
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        _LOADED[comp] = module
        return module


@contextlib.contextmanager
def compile_lock(kernel: ModuleType) -> Iterator[None]:
    """Hold the loop's lock file while this process compiles (or loads) it.

    Another process that wants the same loop at the same time (a second test worker, a
    second command) waits, then loads it from numba's cache instead of compiling it again.
    Where no lock file can be made (a read-only cache, no ``fcntl``), nothing is held.
    """
    try:
        import fcntl
    except ImportError:  # not on a POSIX system
        yield
        return
    try:
        fh = open(Path(kernel.__file__).with_suffix(".lock"), "a")
    except OSError:
        yield
        return
    with fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
