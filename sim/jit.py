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
:data:`PRUNE_AFTER_DAYS` days (older sources) are removed. Where no such directory can be
written, numba's own default (beside the sources) is left in place, with the old caveat.

:func:`configure` runs once, from ``sim/__init__.py`` and ``awareness/__init__.py``, before any
module defining a kernel is imported (numba reads the cache directory when a kernel is
decorated). tests/test_jit.py checks that every module using numba is hashed.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
from pathlib import Path

#: The package directories whose modules are hashed (every .py file below them): every module
#: with a kernel is in one of them, and so is every constant a kernel reads.
ROOT = Path(__file__).resolve().parent.parent
HASHED = ("sim", "awareness/onboard")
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
    return sorted(p for d in HASHED for p in (ROOT / d).rglob("*.py"))


def _base() -> Path:
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "awareness" / "numba"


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


def configure() -> Path | None:
    """Point numba's cache at this sources' directory (once per process); returns it, or None
    where no cache directory could be written (numba's default is then left in place)."""
    global _configured
    if _configured is not None:
        return _configured
    from numba.core import config

    base = _base()
    path = base / (PREFIX + source_hash())
    if not _writable(path):
        return None
    try:
        os.utime(path)  # last used now (see _prune)
    except OSError:
        pass
    _prune(base, path)
    # Set in the config module, not the environment: numba keeps a value set here as long as
    # the NUMBA_* environment does not change (numba.core.config._EnvReloader).
    config.CACHE_DIR = str(path)
    _configured = path
    return path


def cache_dir() -> Path | None:
    """The directory the kernels are cached in (after :func:`configure`)."""
    return _configured


__all__ = ["HASHED", "cache_dir", "configure", "hashed_files", "source_hash"]
