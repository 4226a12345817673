"""Where the compiled kernels are cached on disk, and why there.

numba's on-disk cache (``@numba.njit(cache=True)``) keys a kernel on its own source file only:
a kernel that calls a kernel of another module, or reads a module-level constant of another
module (numba freezes globals at compile time), keeps running the old machine code after that
other module changed (numba's documentation, "Notes on caching": "changes in other files ... are
not detected"). So that kernels may call one another across modules, this project's kernels are
cached in a directory of their own, named by a hash of the source of every module that can hold
a kernel or a constant one reads (:data:`HASHED`): a change to any of them starts a new cache,
which the next run fills (``awareness warmup`` does it in parallel, once).

The directory is ``<base>/kernels-<hash>``, ``<base>`` being ``NUMBA_CACHE_DIR`` when set, else
``$XDG_CACHE_HOME/awareness/numba`` (``~/.cache/awareness/numba``). Caches unused for
:data:`PRUNE_AFTER_DAYS` days (older sources) are removed. Only this project's kernels go
there: a numba cache locator of its own answers for the hashed modules (numba's process-wide
``NUMBA_CACHE_DIR`` setting is not touched, so other code's kernels stay where numba puts them).
Where no such directory can be written, numba's own default (beside the sources) is left in
place, with the old caveat, and a warning.

:func:`configure` runs once, from ``sim/__init__.py`` and ``awareness/__init__.py``, before any
module defining a kernel is imported (numba picks a kernel's locator when it is decorated).
tests/test_jit.py checks that every module defining a kernel is hashed and caches there.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
import warnings
from pathlib import Path

#: The package directories whose modules are hashed (every .py file below them), and single
#: modules: every module with a kernel is among them, and so is every constant a kernel reads.
ROOT = Path(__file__).resolve().parent.parent
HASHED = ("sim", "awareness/onboard", "awareness/harness/quiet.py")
PREFIX = "kernels-"
PRUNE_AFTER_DAYS = 14.0

_configured: Path | None = None


def source_hash() -> str:
    """A hash of the source of every module below :data:`HASHED` (16 hex digits)."""
    h = hashlib.sha256()
    for path in hashed_files():
        h.update(path.relative_to(ROOT).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def hashed_files() -> list[Path]:
    """The hashed source files, in a fixed order."""
    files = []
    for d in HASHED:
        path = ROOT / d
        files += [path] if path.suffix == ".py" else list(path.rglob("*.py"))
    return sorted(p for p in files if p.is_file())


def _base() -> Path:
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return Path(env).absolute()
    xdg = os.environ.get("XDG_CACHE_HOME")
    home = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"  # (XDG: absolute)
    return home / "awareness" / "numba"


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def _prune(base: Path, keep: Path) -> None:
    """Remove the caches of older sources that nobody used for PRUNE_AFTER_DAYS days."""
    old = time.time() - PRUNE_AFTER_DAYS * 86400.0
    try:
        for d in base.glob(PREFIX + "*"):
            if d != keep and d.is_dir() and d.stat().st_mtime < old:
                shutil.rmtree(d, ignore_errors=True)
    except OSError:
        pass


def _ours(py_file: str) -> bool:
    """Whether ``py_file`` is one of the hashed modules."""
    try:
        p = Path(py_file).resolve()
    except OSError:
        return False
    return any(p.is_relative_to(ROOT / d) for d in HASHED)


def _locator_class():
    """A numba cache locator for this project's kernels alone: numba asks its locator classes
    in turn for each cached kernel; this one answers for the hashed modules and puts their
    cache in :func:`cache_dir` (numba.core.caching's own classes answer for everyone else, so
    other code's kernels keep numba's default place)."""
    from numba.core import caching

    class ProjectCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
        def __init__(self, py_func, py_file) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(
                str(_configured), self.get_suitable_cache_subpath(py_file)
            )

        def get_cache_path(self) -> str:
            return self._cache_path

        @classmethod
        def from_function(cls, py_func, py_file):
            if _configured is None or not _ours(py_file):
                return None
            return super().from_function(py_func, py_file)

    return ProjectCacheLocator


def configure() -> Path | None:
    """Cache this project's kernels in the directory of these sources (once per process);
    returns it, or None (with a warning) where none could be written, numba's default place
    (beside the sources) then being used, with the caveat of the module doc."""
    global _configured
    if _configured is not None:
        return _configured
    files = hashed_files()
    if not files:  # (a zipped or frozen install: numba caches nothing there anyway)
        return None
    base = _base()
    path = base / (PREFIX + source_hash())
    if not _writable(path):
        warnings.warn(
            f"sim.jit: no writable cache directory at {path}: the compiled kernels are cached "
            "beside the sources, where a kernel calling another module's kernel may keep stale "
            "code after an edit (set NUMBA_CACHE_DIR to a writable directory)",
            RuntimeWarning,
            stacklevel=2,
        )
        return None
    try:
        os.utime(path)  # last used now (see _prune)
    except OSError:
        pass
    _prune(base, path)
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    if impl is None:  # numba's internals moved: tests/test_jit.py says so
        return None
    _configured = path
    impl._locator_classes.insert(0, _locator_class())
    return path


def cache_dir() -> Path | None:
    """The directory this project's kernels are cached in (after :func:`configure`)."""
    return _configured


__all__ = ["HASHED", "cache_dir", "configure", "hashed_files", "source_hash"]
