"""The kernels' cache directory (sim.jit): named by the hash of every module that can hold a
kernel, so that a kernel calling another module's kernels never runs stale machine code."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from numba.core import config

from sim import jit

PROJECT = Path(__file__).resolve().parent.parent
KERNEL = re.compile(r"^\s*@(numba\.)?(njit|jit|vectorize|guvectorize|cfunc)\b", re.M)


def test_every_module_defining_a_kernel_is_hashed():
    hashed = set(jit.hashed_files())
    users = [
        p
        for d in ("sim", "awareness", "faults")
        for p in (PROJECT / d).rglob("*.py")
        if KERNEL.search(p.read_text())
    ]
    assert users, "no module defines a kernel?"
    missing = [str(p.relative_to(PROJECT)) for p in users if p not in hashed]
    assert not missing, f"modules with kernels outside sim.jit.HASHED: {missing}"


def test_the_project_s_kernels_cache_in_the_hashed_directory_and_no_one_else_s():
    import numba

    from sim.models import power
    from sim.models.world_step import world_step_kernel

    d = jit.cache_dir()
    assert d is not None and d.name.startswith(jit.PREFIX) and len(d.name) == len(jit.PREFIX) + 16
    for kernel in (world_step_kernel, power.bus_step_kernel):
        assert Path(kernel._cache._cache_path).is_relative_to(d)

    @numba.njit(cache=True)
    def someone_elses(x):  # a kernel outside the project: numba's own place for it
        return x + 1.0

    assert not Path(someone_elses._cache._cache_path).is_relative_to(d)
    assert config.CACHE_DIR == os.environ.get("NUMBA_CACHE_DIR", "")  # (untouched)


def test_a_change_to_any_hashed_module_changes_the_directory(tmp_path, monkeypatch):
    for rel in jit.HASHED:
        if rel.endswith(".py"):  # a single module
            (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(PROJECT / rel, tmp_path / rel)
        else:
            shutil.copytree(
                PROJECT / rel, tmp_path / rel, ignore=shutil.ignore_patterns("__pycache__")
            )
    monkeypatch.setattr(jit, "ROOT", tmp_path)
    before = jit.source_hash()
    assert len(before) == 16 and int(before, 16) >= 0
    for rel in ("sim/models/constants.py", "awareness/harness/quiet.py"):  # a directory's, a file
        f = tmp_path / rel
        f.write_text(f.read_text() + "\n# changed\n")
        assert jit.source_hash() != before
        before = jit.source_hash()


def test_unwritable_base_is_refused(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert not jit._writable(blocker / "sub")  # a path below a file cannot be made
