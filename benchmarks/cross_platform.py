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

import numpy as np

from awareness.harness.platform import forced_variants, run_in_child
from sim.scenario import parse_duration_s

CASES = {
    "truth": {"knowledge": None, "with_sensors": False},
    "perfect": {"knowledge": "perfect"},
    "estimated": {"knowledge": "estimated"},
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


def run(case: str, duration_s: float, env: dict[str, str]) -> dict[str, np.ndarray]:
    try:
        table, _ = run_in_child(env, duration_s=duration_s, **CASES[case])
    except RuntimeError as exc:
        raise SystemExit(f"{case}: {exc}") from None
    return table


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
    print(f"{a.duration} of the default scenario (undispersed), each variant in a child")
    variants = forced_variants()
    if not variants:
        raise SystemExit("no other OpenBLAS kernels or numpy dispatch level to force here")
    for case in cases:
        own = run(case, duration_s, {})
        for name, env in variants.items():
            other = run(case, duration_s, env)
            n, worst = compare(own, other)
            shown = ", ".join(
                f"{k.rstrip('_')} {v:.2g} {SHOWN[k]}".rstrip() for k, v in worst.items()
            )
            print(f"  {case:9s} {name:34s} {n:3d}/{len(own)} columns differ; max |diff|: {shown}")


if __name__ == "__main__":
    main()
