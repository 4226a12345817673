"""What numba's on-disk cache holds of the manifest's kernels, and the marker that spares the
next check the looking.

The check is the one numba makes: each entry's key (argument types, target machine, bytecode
hash) in its dispatcher's index file, of this numba and of the current source. It needs the
kernel modules imported (some 0.3 s beyond what a truth-only run imports) and then takes a few
ms; once it found everything cached, it leaves a marker in numba's cache directory with the
mtime and size of every file it read (the manifest, the kernels' sources, their index files),
and while none of them changed the next check is those few stat calls (well under 1 ms).
"""

from __future__ import annotations

import json
import os
import pickle
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from awareness.harness.warmup.manifest import MANIFEST


def _cached_keys(dispatcher) -> set | None:
    """The keys of the fresh index of ``dispatcher``'s on-disk cache, as (argument types,
    target machine, code hashes): empty when there is no index, or it is of another numba or an
    older source (numba ignores it then too); None when the dispatcher is not cached on disk."""
    from numba.core import sigutils

    cache = getattr(dispatcher, "_cache", None)
    cache_file = getattr(cache, "_cache_file", None)
    if cache_file is None:  # NullCache: cache=False
        return None
    try:
        with open(cache_file._index_path, "rb") as f:
            version = pickle.load(f)
            data = f.read()
        if version != cache_file._version:
            return set()
        stamp, overloads = pickle.loads(data)
        if stamp != cache_file._source_stamp:
            return set()
        # A kernel compiled at its definition (explicit signature) is keyed on that Signature.
        return {(tuple(sigutils.normalize_signature(k[0])[0]), *k[1:]) for k in overloads}
    except Exception:  # none, or unreadable (being replaced, truncated): missing
        return set()


def missing(bound: list[tuple[dict, Any, tuple]]) -> list[tuple[dict, Any, tuple]]:
    """The bound entries whose compiled code is not in the on-disk cache (the key numba looks
    up: argument types, target machine and bytecode hash, in an index of this numba and
    source)."""
    out, keys = [], {}
    for e, d, sig in bound:
        if id(d) not in keys:
            keys[id(d)] = _cached_keys(d)
        have = keys[id(d)]
        if have is None:
            continue  # not cacheable: nothing a warm-up can do
        key = d._cache._index_key(sig, d.targetctx.codegen())
        if (tuple(sig), *key[1:]) not in have:
            out.append((e, d, sig))
    return out


# --- the marker: the last full check's inputs, to skip it while none of them changed ---------


def _marker_path(manifest_path: str | None = None) -> Path | None:
    """Where the marker of this host, Python and manifest lives: in the kernels' cache
    directory (sim.jit; None when numba caches beside the sources: no one directory to keep it
    in)."""
    import hashlib
    import platform

    from sim import jit

    cache = jit.cache_dir()
    if cache is None:
        return None
    host = "".join(c if c.isalnum() or c in "-_." else "_" for c in platform.node() or "host")
    v = sys.version_info
    which = hashlib.sha256(str(manifest_path or MANIFEST.resolve()).encode()).hexdigest()[:8]
    return cache / f"awareness-warmup-{host}-py{v[0]}{v[1]}-{which}.json"


def stat_stamp(path: str) -> list[int] | None:
    """[mtime in ns, size] of ``path``, None if it cannot be read."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return [st.st_mtime_ns, st.st_size]


def module_files(modules: Iterable[str]) -> list[str]:
    """The source files of ``modules`` (found without importing them where they are not)."""
    import importlib.util

    out = []
    for name in modules:
        try:
            mod = sys.modules.get(name)
            spec = mod.__spec__ if mod is not None else importlib.util.find_spec(name)
            if spec is not None and spec.origin:
                out.append(spec.origin)
        except (ImportError, ValueError, AttributeError):
            pass
    return out


def note_indexes(stats: dict, bound: list[tuple[dict, Any, tuple]]) -> None:
    """Add the (mtime, size) of the index files of ``bound``'s dispatchers to ``stats``, taken
    before they are read (so that a change while checking shows next time)."""
    for _, d, _ in bound:
        cache_file = getattr(d._cache, "_cache_file", None)
        if cache_file is not None and cache_file._index_path not in stats:
            stats[cache_file._index_path] = stat_stamp(cache_file._index_path)


def marker_says_warm(manifest_path: str) -> int | None:
    """The number of entries if the marker says the last full check found everything cached
    and none of the files it read has changed since (same mtime and size); else None."""
    import numba

    path = _marker_path(manifest_path)
    if path is None:
        return None
    try:
        marker = json.loads(path.read_text(encoding="utf-8"))
        files = marker["files"]
        if marker["numba"] != numba.__version__ or str(manifest_path) not in files:
            return None
        if any(v is None or stat_stamp(f) != v for f, v in files.items()):
            return None
        return int(marker["entries"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def write_marker(manifest_path: str, stats: dict, entries: int) -> None:
    """Record what the full check that found everything cached read, with the (mtime, size)
    of each file taken before it was read."""
    import numba

    path = _marker_path(manifest_path)
    if path is None or any(v is None for v in stats.values()):
        return
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    marker = {"numba": numba.__version__, "entries": entries, "files": stats}
    try:
        tmp.write_text(json.dumps(marker), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        try:
            tmp.unlink()
        except OSError:
            pass
