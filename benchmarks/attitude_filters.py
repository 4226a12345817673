"""Benchmark: the onboard attitude filters (MEKF and USQUE), per call.

Prints microseconds per gyro propagation sample (one ``update`` per sample, and
``propagate_gyro_block`` over blocks of ``--block`` samples, the samples between two control
steps), per star-tracker update and per sun-sensor update, for both filters (compiled kernels
warmed up first). With ``--nees-runs N`` it also runs the seeded NEES/NIS Monte Carlo of
tests/test_attitude_filters.py at that size (the test runs 30) and prints the averages against
their two-sided 95 % chi-square bands. Run:
``python benchmarks/attitude_filters.py [--samples 100000] [--block 10] [--nees-runs 300]``
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
import time
from pathlib import Path

import numpy as np

from awareness.onboard.estimation.attitude import GYRO_ID, AttitudeMEKF, AttitudeUKF
from sim.models import quaternion as Q
from sim.models.interfaces import Measurement

DT = 0.1
SIGMA_V, SIGMA_U = 9.7e-5 * math.sqrt(DT), math.sqrt(10.0) * 1e-10  # GyroConfig's defaults
Q_B_ST = (math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))  # StarTrackerConfig's default mount
ST_COV = np.diag([(10 / 206265) ** 2] * 2 + [(20 / 206265) ** 2])
U_SUN_I = np.array([0.6, -0.5, 0.62]) / np.linalg.norm([0.6, -0.5, 0.62])
NORMALS = {
    "sun_sensor_px": (1.0, 0.0, 0.0),
    "sun_sensor_mx": (-1.0, 0.0, 0.0),
    "sun_sensor_py": (0.0, 1.0, 0.0),
    "sun_sensor_my": (0.0, -1.0, 0.0),
    "sun_sensor_pz": (0.0, 0.0, 1.0),
    "sun_sensor_mz": (0.0, 0.0, -1.0),
}


def make(cls):
    f = cls(
        0.0,
        Q.IDENTITY,
        np.zeros(3),
        np.diag([1e-6] * 3 + [1e-10] * 3),
        SIGMA_V,
        SIGMA_U,
        DT,
        {"star_tracker_1": Q_B_ST},
        NORMALS,
    )
    f.set_sun_direction_i(U_SUN_I)
    return f


def gyro_data(n: int, rng: np.random.Generator):
    t = DT * np.arange(1, n + 1)
    w = np.array([0.01, -0.005, 0.008]) + rng.standard_normal((n, 3)) * 9.7e-5
    return t, w


def time_gyro(cls, n: int, block: int, rng) -> tuple[float, float]:
    t, w = gyro_data(n, rng)
    f = make(cls)
    ms = [
        Measurement.trusted(ti, GYRO_ID, wi, np.eye(3), ti, True)
        for ti, wi in zip(t, w, strict=True)
    ]
    t0 = time.perf_counter()
    for m in ms:
        f.update(m)
    single = (time.perf_counter() - t0) / n
    f.drain()
    g = make(cls)
    t0 = time.perf_counter()
    for k in range(0, n, block):
        g.propagate_gyro_block(t[k : k + block], w[k : k + block])
    blocked = (time.perf_counter() - t0) / n
    return 1e6 * single, 1e6 * blocked


def time_updates(cls, n: int, rng) -> tuple[float, float]:
    """us per tracker update and per sun-sensor update, each timed alone, on a filter that
    follows a constant-rate truth (a 1 s gyro block between updates)."""
    f = make(cls)
    q = Q.IDENTITY
    w = np.array([0.01, -0.005, 0.008])
    st = sun = 0.0
    n_sun = 0
    for k in range(1, n + 1):
        t_end = float(k)
        times = t_end - DT * np.arange(9, -1, -1)
        f.propagate_gyro_block(times, np.tile(w, (10, 1)))
        q = Q.propagate(q, w, 1.0)
        phi = np.sqrt(np.diag(ST_COV)) * rng.standard_normal(3)
        z = Q.multiply(Q.multiply(q, Q_B_ST), Q.from_rotvec(phi))
        m = Measurement.trusted(t_end, "star_tracker_1", z, ST_COV, t_end, True)
        t0 = time.perf_counter()
        f.update(m)
        st += time.perf_counter() - t0
        s_b = Q.rotate_inverse(q, U_SUN_I)
        for sid, nb in NORMALS.items():
            c = float(np.dot(nb, s_b))
            if c < 0.55:
                continue
            y = np.array([min(0.999, c + 8.7e-3 * rng.standard_normal())])
            m = Measurement.trusted(t_end, sid, y, np.array([[8.7e-3**2]]), t_end, True)
            t0 = time.perf_counter()
            f.update(m)
            sun += time.perf_counter() - t0
            n_sun += 1
        f.drain()
    return 1e6 * st / n, 1e6 * sun / max(1, n_sun)


def monte_carlo(runs: int) -> dict:
    from scipy import stats

    path = Path(__file__).resolve().parents[1] / "tests" / "test_attitude_filters.py"
    spec = importlib.util.spec_from_file_location("test_attitude_filters", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # (dataclasses look their module up there)
    spec.loader.exec_module(mod)
    out = {}
    for cls in (AttitudeMEKF, AttitudeUKF):
        t0 = time.perf_counter()
        mc = mod.monte_carlo(cls, runs)
        wall = time.perf_counter() - t0
        for key, dof in (("nees_mid", 6), ("nees_end", 6), ("nis_st", 3), ("nis_sun", 1)):
            v = mc[key]
            n = dof * v.size
            lo, hi = stats.chi2.ppf([0.025, 0.975], n) / v.size
            mean = float(v.mean())
            ok = lo < mean < hi
            out[(cls.__name__, key)] = (mean, lo, hi, ok)
            print(
                f"{cls.__name__:13s} {key:9s} mean {mean:6.3f} over {v.size:6d} "
                f"(95 % band [{lo:.3f}, {hi:.3f}], dof {dof}) {'ok' if ok else 'OUTSIDE'}"
            )
        print(f"{cls.__name__}: {runs} runs in {wall:.1f} s")
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--samples", type=int, default=100_000, help="gyro samples to time")
    p.add_argument("--block", type=int, default=10, help="gyro samples per block")
    p.add_argument("--updates", type=int, default=2000, help="tracker updates to time")
    p.add_argument("--nees-runs", type=int, default=0, help="Monte Carlo runs (0: none)")
    args = p.parse_args(argv)
    rng = np.random.default_rng(0)
    out = {}
    for cls in (AttitudeMEKF, AttitudeUKF):
        time_gyro(cls, 100, args.block, rng)  # compile / load the kernels
        time_updates(cls, 5, rng)
        single, blocked = time_gyro(cls, args.samples, args.block, rng)
        st, sun = time_updates(cls, args.updates, rng)
        out[cls.__name__] = {
            "us_per_gyro_sample_single": single,
            "us_per_gyro_sample_block": blocked,
            "us_per_star_tracker_update": st,
            "us_per_sun_sensor_update": sun,
        }
        print(
            f"{cls.__name__:13s} gyro: {single:6.2f} us/sample one by one, {blocked:6.2f} us/sample "
            f"in blocks of {args.block}; star tracker {st:6.1f} us/update; "
            f"sun sensor {sun:6.1f} us/update"
        )
    if args.nees_runs:
        out["monte_carlo"] = monte_carlo(args.nees_runs)
    return out


if __name__ == "__main__":
    main()
