"""The platform a run was computed on, and which of its features decide the bits of a record.

What is guaranteed (README, "Reproducibility"):

- **bit for bit on one platform**: the same inputs give the same record in any process, any
  worker, any order of runs (tests/test_simulate.py);
- **the truth, the sensors and the flight software are independent of numpy's CPU dispatch
  and of OpenBLAS's kernels**: their arithmetic is sim.models.portable's (no BLAS, no
  CPU-dispatched numpy functions), and tests/test_portable.py runs them with OpenBLAS's kernels
  and numpy's dispatch forced down and finds every bit the same. Truth-only runs and runs on
  perfect knowledge therefore agree bit for bit across x86-64 CPUs with FMA (2013 on) that run
  the same libm (glibc version) and the same numpy, numba and llvmlite;
- **within stated figures across platforms** otherwise: the onboard estimators still use numpy's
  BLAS and LAPACK (the EKF/UKF covariance algebra, filterpy's UKF), so a run on estimates
  differs by rounding from one BLAS kernel to another (measured, README).

:func:`platform_info` gives what decides this, for the record and ``summary.json``;
``bits_key`` is a hash of the entries that may change a record's bits: two records may be
compared bit for bit when their keys are equal.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import hashlib
import json
import os
import platform as _platform
import sys
from importlib import metadata
from typing import Any

import numpy as np

#: Environment variables that change the arithmetic of numpy, OpenBLAS or numba.
OVERRIDES = ("NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES", "OPENBLAS_CORETYPE",
             "NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "NUMBA_DISABLE_INTEL_SVML")  # fmt: skip


def _version(dist: str) -> str | None:
    """The installed version of a distribution (read from its metadata: nothing imported)."""
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith(("model name", "Model", "cpu model")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return _platform.processor() or _platform.machine()


def numpy_cpu_level() -> str:
    """The highest of numpy's dispatch targets this CPU runs (``X86_V3``, ``X86_V4``, ... or
    ``baseline``), after ``NPY_DISABLE_CPU_FEATURES``."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    found = [t for t in __cpu_dispatch__ if __cpu_features__.get(t)]
    return found[-1] if found else "baseline"


def openblas_core() -> str | None:
    """The kernel set numpy's OpenBLAS chose for this CPU (``Haswell``, ``SkylakeX``, ...), or
    None where numpy's BLAS is not a scipy-openblas build that says."""
    libdir = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs")
    for path in sorted(glob.glob(os.path.join(libdir, "*openblas*"))):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_get_corename64_", "openblas_get_corename64_",
                     "openblas_get_corename"):  # fmt: skip
            f = getattr(lib, name, None)
            if f is not None:
                f.restype = ctypes.c_char_p
                return f().decode()
    return None


def _numba() -> dict[str, Any]:
    try:
        import llvmlite.binding as ll
        import numba
    except ImportError:
        return {}
    return {
        "numba_cpu": numba.config.CPU_NAME or ll.get_host_cpu_name(),
        "numba_cpu_features": numba.config.CPU_FEATURES or "host",
        "numba_svml": bool(numba.config.USING_SVML),
    }


#: The entries of :func:`platform_info` that may change a record's bits (``bits_key``).
BITS = ("machine", "libc", "python", "numpy", "scipy", "numba", "llvmlite", "filterpy",
        "numpy_cpu_level", "openblas_core", "numba_cpu", "numba_cpu_features", "numba_svml",
        "overrides")  # fmt: skip


@functools.cache
def platform_info() -> dict[str, Any]:
    """What this process computes on: CPU, the libraries' versions, numpy's dispatch level,
    OpenBLAS's kernels, numba's target, the environment overrides, and ``bits_key``."""
    libc = _platform.libc_ver()
    info: dict[str, Any] = {
        "machine": _platform.machine(),
        "cpu": _cpu_model(),
        "libc": " ".join(x for x in libc if x) or None,
        "python": ".".join(map(str, sys.version_info[:3])),
        "numpy": np.__version__,
        "scipy": _version("scipy"),
        "numba": _version("numba"),
        "llvmlite": _version("llvmlite"),
        "filterpy": _version("filterpy"),
        "gtsam": _version("gtsam"),
        "numpy_cpu_level": numpy_cpu_level(),
        "openblas_core": openblas_core(),
        **_numba(),
        "overrides": {k: os.environ[k] for k in OVERRIDES if k in os.environ},
    }
    key = json.dumps({k: info.get(k) for k in BITS}, sort_keys=True)
    info["bits_key"] = hashlib.sha256(key.encode()).hexdigest()[:16]
    return info


__all__ = [
    "BITS",
    "OVERRIDES",
    "forced_variants",
    "numpy_cpu_level",
    "openblas_core",
    "platform_info",
    "run_in_child",
]


# --- other CPUs' code paths on this machine -------------------------------------------------


def forced_variants() -> dict[str, dict[str, str]]:
    """Environments that send numpy's BLAS and its ufuncs down other code paths than this
    machine's own: on x86-64 OpenBLAS's Prescott kernels (SSE3, no FMA) with numpy's dispatch
    at its baseline (every dispatch target this CPU has disabled), and its Sandybridge kernels
    (AVX, no FMA); elsewhere numpy's baseline only. What a machine with other kernels (AVX-512's,
    say) changes, these change too, wherever the code reaches BLAS or a dispatched function."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    numpy_down = {}
    if numpy_cpu_level() != "baseline":
        found = " ".join(t for t in __cpu_dispatch__ if __cpu_features__.get(t))
        numpy_down = {"NPY_DISABLE_CPU_FEATURES": found}
    if _platform.machine() not in ("x86_64", "AMD64"):
        return {"numpy-baseline": numpy_down} if numpy_down else {}
    return {
        "openblas-prescott+numpy-baseline": {"OPENBLAS_CORETYPE": "Prescott", **numpy_down},
        "openblas-sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
    }


_CHILD = """
import json, sys
import numpy as np
from awareness.harness.platform import platform_info
from awareness.harness.runner import simulate
from sim.scenario import default_scenario, undispersed
kw = json.loads(sys.argv[1])
rec = simulate(undispersed(default_scenario()), **kw)
np.savez(sys.argv[2], **rec.table)
print(json.dumps(platform_info()))
"""


def run_in_child(
    env: dict[str, str], timeout_s: float | None = None, **simulate_kw: Any
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """``simulate(undispersed(default_scenario()), **simulate_kw)`` in a child process whose
    environment is this one's (without ``OPENBLAS_CORETYPE``) updated by ``env``: the record's
    table and the child's :func:`platform_info`. ``simulate_kw`` must be JSON (``duration_s``,
    ``knowledge`` as a name, ``with_sensors``, ``seed``). RuntimeError with the child's error
    output if it fails."""
    import subprocess
    import tempfile

    full = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"} | dict(env)
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "table.npz")
        proc = subprocess.run(
            [sys.executable, "-c", _CHILD, json.dumps(simulate_kw), out],
            env=full,
            cwd=root,
            capture_output=True,
            text=True,
            timeout=timeout_s,
        )
        if proc.returncode != 0:
            raise RuntimeError(f"the child run under {env} failed:\n{proc.stderr[-3000:]}")
        data = np.load(out)
        table = {k: data[k] for k in data.files}
    return table, json.loads(proc.stdout.strip().splitlines()[-1])
