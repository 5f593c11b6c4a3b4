"""Where the compiled kernels are cached, found by what goes into them.

Numba's own cache locators put a function's entries in a folder named after the absolute
path of its source folder and check only its own file: a second clone, another venv or a
container compiled everything again, and an edit to a file a kernel inlines went unseen.
`ContentLocator` replaces them for this package's functions. A kernel's entries live in
`<root>/<fingerprint>/`, where the fingerprint hashes what numba compiles into it: the
source files of every function it reaches from its globals (the controller's module,
the shared stages, the laws they inline), the values of the constants it freezes in, and
the versions of Python, numba, llvmlite and numpy (numba adds the CPU to every entry's
key). So the same code compiles once per machine, wherever it is installed; an edit to a
file that no kernel reaches compiles nothing; an edit to one controller recompiles that
controller's kernels only.

The root is `GAINTUNE_CACHE_DIR` (default ~/.cache/gaintune) plus `numba/`; a program's
entry point may choose another with `configure_kernel_cache`, which also removes the
fingerprint folders nobody has used for `STALE_CACHE_DAYS`. Importing the package only
installs the locator: nothing is written until a kernel is compiled.
"""

from __future__ import annotations

import builtins
import hashlib
import inspect
import os
import shutil
import sys
import time
import types
from collections.abc import Iterator
from contextlib import suppress
from functools import cache
from pathlib import Path
from typing import Any

import llvmlite
import numba
import numpy as np
from numba.core.caching import CacheImpl, _CacheLocator

STALE_CACHE_DAYS = 30
PACKAGE_DIR = Path(__file__).resolve().parent  # the simulator's sources
FINGERPRINT_LENGTH = 20  # hex digits of the folder name

_chosen: list[Path] = []  # the root configure_kernel_cache chose, if it was called


@cache
def source_hash() -> str:
    """Identifies the simulator's code as a whole (checkpoint fingerprints: a tuning run
    resumes only on the physics it started with)."""
    digest = hashlib.sha256()
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def default_cache_root() -> Path:
    base = os.environ.get("GAINTUNE_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "gaintune"
    )
    return Path(base) / "numba"


def kernel_cache_root() -> Path:
    """The folder whose fingerprint folders hold the kernels compiled from now on."""
    return _chosen[-1] if _chosen else default_cache_root()


def configure_kernel_cache(root: Path | None = None) -> Path:
    """Cache the kernels decorated from now on under `root` (default: `GAINTUNE_CACHE_DIR`
    or ~/.cache/gaintune, plus numba/), prune its stale folders; returns the root."""
    chosen = root or default_cache_root()
    _chosen.append(chosen)
    prune_stale_caches(chosen)
    return chosen


def prune_stale_caches(root: Path, max_age_days: float = STALE_CACHE_DAYS) -> list[Path]:
    """Remove the folders under `root` not used for max_age_days.

    A kernel's folder is touched whenever a program decorates that kernel, so only the
    entries of code nobody has run for that long go (and the path-keyed folders of
    earlier versions).
    """
    if not root.is_dir():
        return []
    cutoff = time.time() - max_age_days * 86400.0
    removed = []
    for folder in root.iterdir():
        try:
            stale = folder.is_dir() and folder.stat().st_mtime < cutoff
        except OSError:
            continue  # removed meanwhile by another process
        if stale:
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


# -- what goes into a kernel ----------------------------------------------------------------


def _inside_package(path: str | None) -> bool:
    return path is not None and Path(path).resolve().is_relative_to(PACKAGE_DIR)


def _codes(code: types.CodeType) -> Iterator[types.CodeType]:
    yield code
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            yield from _codes(const)


def _python_function(obj: Any) -> types.FunctionType | None:
    """The Python function behind a numba dispatcher or intrinsic, or obj itself."""
    for attribute in ("py_func", "_defn"):  # Dispatcher, numba.extending intrinsic
        inner = getattr(obj, attribute, None)
        if isinstance(inner, types.FunctionType):
            return inner
    return obj if isinstance(obj, types.FunctionType) else None


def _constant_bytes(value: Any) -> bytes | None:
    """The bytes of a global that numba freezes into the code as a constant."""
    if isinstance(value, np.ndarray):
        return value.dtype.str.encode() + repr(value.shape).encode() + value.tobytes()
    if isinstance(value, tuple):  # named tuples too; only if every item is a constant,
        # since the repr of anything else may hold an address that differs per process
        items = [_constant_bytes(item) for item in value]
        return repr(value).encode() if all(b is not None for b in items) else None
    if isinstance(value, int | float | complex | bool | str | bytes | np.generic):
        return repr(value).encode()
    return None


class Reach:
    """The source files and constants a function reaches through its globals."""

    def __init__(self) -> None:
        self.files: set[Path] = set()
        self.constants: dict[str, bytes] = {}
        self._seen: set[int] = set()

    def function(self, function: types.FunctionType) -> None:
        if id(function) in self._seen:
            return
        self._seen.add(id(function))
        path = inspect.getsourcefile(function)
        if not _inside_package(path):
            return  # numpy's, numba's, llvmlite's: covered by their versions
        self.files.add(Path(str(path)).resolve())
        names = {name for code in _codes(function.__code__) for name in code.co_names}
        cells = [cell.cell_contents for cell in function.__closure__ or ()]
        for name in sorted(names):
            if name in function.__globals__:
                self.value(f"{function.__qualname__}.{name}", function.__globals__[name], names)
            # else a builtin, or a name defined after a module-level decoration: in the
            # same file, which is already counted
        for i, value in enumerate(cells):
            self.value(f"{function.__qualname__}.<cell {i}>", value, names)

    def value(self, label: str, value: Any, names: set[str]) -> None:
        if value is builtins or isinstance(value, type(builtins.abs)):
            return
        function = _python_function(value)
        if function is not None:
            self.function(function)
        elif isinstance(value, types.ModuleType):
            if _inside_package(getattr(value, "__file__", None)):
                self.files.add(Path(str(value.__file__)).resolve())
                for name in names & set(vars(value)):
                    self.value(f"{label}.{name}", getattr(value, name), names)
        elif isinstance(value, type):
            path = getattr(sys.modules.get(value.__module__), "__file__", None)
            if _inside_package(path):
                self.files.add(Path(str(path)).resolve())
        else:
            constant = _constant_bytes(value)
            if constant is not None:
                self.constants[label] = constant


@cache
def _file_digest(path: Path, mtime_ns: int, size: int) -> bytes:
    return hashlib.sha256(path.read_bytes()).digest()


def kernel_fingerprint(function: types.FunctionType) -> str:
    """The hash of what numba compiles into `function` (module docstring)."""
    reach = Reach()
    reach.function(function)
    digest = hashlib.sha256()
    for part in (sys.version, numba.__version__, llvmlite.__version__, np.__version__):
        digest.update(part.encode() + b"\0")
    for path in sorted(reach.files):
        stat = path.stat()
        digest.update(path.relative_to(PACKAGE_DIR).as_posix().encode() + b"\0")
        digest.update(_file_digest(path, stat.st_mtime_ns, stat.st_size))
    for label in sorted(reach.constants):
        digest.update(label.encode() + b"\0" + reach.constants[label] + b"\0")
    return digest.hexdigest()[:FINGERPRINT_LENGTH]


class ContentLocator(_CacheLocator):
    """Numba's cache locator for this package's functions: entries in the folder of the
    function's fingerprint under `kernel_cache_root()`, fresh while it is unchanged."""

    def __init__(self, py_func: types.FunctionType, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._fingerprint = kernel_fingerprint(py_func)
        self._cache_path = str(kernel_cache_root() / self._fingerprint)

    def ensure_cache_path(self) -> None:
        super().ensure_cache_path()
        os.utime(self._cache_path)  # in use: not stale

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self) -> str:
        return self._fingerprint

    def get_disambiguator(self) -> str:
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func: types.FunctionType, py_file: str) -> ContentLocator | None:
        if not _inside_package(py_file):
            return None  # someone else's function: numba's own locators
        locator = cls(py_func, py_file)
        with suppress(OSError):  # mark it used; create nothing (importing writes nothing)
            os.utime(locator._cache_path)
        return locator


def install_locator() -> None:
    """Make `ContentLocator` numba's first choice (idempotent)."""
    locators: list[Any] = CacheImpl._locator_classes
    if ContentLocator not in locators:
        locators.insert(0, ContentLocator)
