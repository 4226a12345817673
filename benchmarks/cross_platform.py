"""How far a record moves when numpy's BLAS and its ufuncs take another CPU's code paths.

Runs the default scenario (undispersed) truth-only, on perfect knowledge and on the onboard
estimators, once in this machine's own configuration and once under each forced variant
(child processes with ``OPENBLAS_CORETYPE`` and ``NPY_DISABLE_CPU_FEATURES`` set, as
tests/test_portable.py does), and prints per case and variant how many record columns differ
and by how much at most in the columns that matter. What it stands in for: another machine
(AVX-512's OpenBLAS kernels and numpy's AVX-512 functions, which a machine without AVX-512
cannot run).

    python benchmarks/cross_platform.py [--duration 2h] [--cases truth,perfect,estimated]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from sim.scenario import parse_duration_s

ROOT = Path(__file__).resolve().parent.parent
CASES = {
    "truth": {"knowledge": None, "with_sensors": False},
    "perfect": {"knowledge": "perfect"},
    "estimated": {"knowledge": "estimated"},
}
VARIANTS = {
    "own": {},
    "openblas-sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
    "openblas-prescott+numpy-baseline": {
        "OPENBLAS_CORETYPE": "Prescott",
        "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
    },
}
#: Column prefixes reported (the largest absolute difference among the columns of each).
SHOWN = {
    "r_sc_sb_i_": "m",
    "range_earth_m": "m",
    "q_i_b_": "",
    "wheel_speed_": "rad/s",
    "battery_soc_": "",
    "solar_power_w": "W",
    "v_sc_sun_est_i_": "m/s",
    "q_i_b_est_": "",
}

_CHILD = """
import json, sys
import numpy as np
from awareness.harness.runner import simulate
from sim.scenario import default_scenario, undispersed
kw = json.loads(sys.argv[1])
rec = simulate(undispersed(default_scenario()), duration_s=kw.pop("duration_s"), **kw)
np.savez(sys.argv[2], **rec.table)
"""


def run(case: str, duration_s: float, env: dict[str, str], out: Path) -> dict[str, np.ndarray]:
    args = json.dumps({"duration_s": duration_s, **CASES[case]})
    full = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE",)} | env
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, args, str(out)],
        env=full,
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise SystemExit(f"{case} under {env}: the run failed:\n{proc.stderr[-2000:]}")
    data = np.load(out)
    return {k: data[k] for k in data.files}


def compare(a: dict, b: dict) -> tuple[int, dict[str, float]]:
    differ = sum(not np.array_equal(a[k], b[k], equal_nan=True) for k in a)
    worst = {}
    for prefix in SHOWN:
        keys = [k for k in a if k.startswith(prefix)]
        if keys:
            worst[prefix] = max(float(np.nanmax(np.abs(a[k] - b[k]))) for k in keys)
    return differ, worst


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", default="2h", help="simulated time per run (default 2h)")
    p.add_argument("--cases", default="truth,perfect,estimated")
    a = p.parse_args(argv)
    duration_s = parse_duration_s(a.duration)
    cases = [c.strip() for c in a.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad:
        raise SystemExit(f"--cases: unknown {bad}; choose among {sorted(CASES)}")
    print(f"{duration_s / 3600:g} h of the default scenario (undispersed), each variant in a child")
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            own = run(case, duration_s, VARIANTS["own"], Path(tmp) / f"{case}_own.npz")
            for name, env in VARIANTS.items():
                if name == "own":
                    continue
                other = run(case, duration_s, env, Path(tmp) / f"{case}_{name}.npz")
                n, worst = compare(own, other)
                shown = ", ".join(
                    f"{k.rstrip('_')} {v:.2g} {SHOWN[k]}".rstrip() for k, v in worst.items()
                )
                print(
                    f"  {case:9s} {name:34s} {n:3d}/{len(own)} columns differ; max |diff|: {shown}"
                )


if __name__ == "__main__":
    main()
