"""Benchmark: the onboard orbit filters (awareness.onboard.estimation.orbit), per step.

Prints microseconds per predict + update step (a range/range-rate or a camera measurement every
30 s, alternating, on the default scenario's approach; the truth and measurements of
tests/test_orbit_filters.py) of

* the EKF,
* the UKF, its 37 sigma points (18 states) propagated together through one compiled RK4 call,
* filterpy's stock UnscentedKalmanFilter on the same model and data, calling ``fx`` and ``hx``
  once per sigma point, ``fx`` being either the same compiled kernel on one state ("stock,
  kernel") or sim.models.orbit.rk4_step on sim.models' accelerations ("stock, sim.models"),

the ratios UKF / stock (goal <= 0.2), the same for the predict alone, and how far the stock
filter's final mean is from ours (the same filter in exact arithmetic). Each figure is the best
of ``--repeat`` runs (the machine may be shared). With
``--nees-runs N`` it also runs the test's NEES/NIS Monte Carlo at that size (the test runs 16) and
the 10 km-prior comparison of the plain, iterated EKF and the UKF (the test runs 4).
Run: ``python benchmarks/orbit_filters.py [--minutes 240] [--nees-runs 200]``
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
from scipy import stats

from awareness.onboard.estimation import orbit as O
from sim.models.orbit import rk4_step


def _test_module():
    path = Path(__file__).resolve().parents[1] / "tests" / "test_orbit_filters.py"
    spec = importlib.util.spec_from_file_location("test_orbit_filters", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def time_filter(f, ms) -> float:
    t0 = time.perf_counter()
    for m in ms:
        f.update(m)
    return 1e6 * (time.perf_counter() - t0) / len(ms)


def time_predict(f, ms) -> float:
    t0 = time.perf_counter()
    for m in ms:
        f.predict(m.t_s)
    return 1e6 * (time.perf_counter() - t0) / len(ms)


def _fx_sim_models(T, model):
    """One state over ``dt`` by sim.models.orbit.rk4_step on sim.models' accelerations (the
    test's truth right-hand side) for the 12 orbit states, sub-steps as the filters'; the error
    states as the filters' model has them without thrust or SRP (the thrust error held, the
    SRP's decaying)."""
    f = T._rhs(np.zeros(3))

    def fx(x, dt):
        h, n = model._steps(dt)
        y = x[: O.N_ORBIT]
        for _ in range(n):
            y = rk4_step(f, 0.0, y, h)
        e = x[O.N_ORBIT :].copy()
        e[3:] *= np.exp(-dt * model.tau_inv)
        return np.concatenate([y, e])

    return fx


def stock_ukf(T, x0, P0, fx_kind="kernel"):
    """filterpy's UnscentedKalmanFilter on the filters' model: the same sigma points, noise and
    measurement models and the same prior (the 12 orbit states and the error states the filters
    add), fx and hx called once per sigma point."""
    f0 = T.make(O.OrbitEKF, x0, P0)
    model = f0.model
    x0, P0 = f0.estimate.x.copy(), f0.estimate.P.copy()
    n = x0.size
    zero = np.zeros(3)
    pts = MerweScaledSigmaPoints(
        n, O.OrbitUKF.alpha, O.OrbitUKF.beta, O.OrbitUKF.kappa, sqrt_method=O._upper_cholesky
    )
    ukf = UnscentedKalmanFilter(n, 2, 60.0, None, lambda x, dt: x, pts)
    ukf.x, ukf.P = x0, P0
    state = {"t": T.T0}

    def fx_kernel(x, dt):
        return model.propagate(x[None, :], dt, zero)[0]

    fx = fx_kernel if fx_kind == "kernel" else _fx_sim_models(T, model)

    def step(m, predict_only=False):
        dt = m.t_s - state["t"]
        ukf.Q = model.process_noise(dt, None, ukf.x[O.SC_R])
        ukf.predict(dt, fx=fx)
        state["t"] = m.t_s
        if predict_only:
            return
        if m.sensor_id == "radiometric":
            meas = model.radiometric(ukf.x, m.t_s, zero, m.value, m.cov)
        else:
            meas = model.camera(ukf.x, T.Q_I_B, np.zeros((3, 3)), m.value, m.cov)
        ukf.update(meas.z, R=meas.R, hx=lambda x: meas.h_rows(x[None, :])[0])

    return ukf, step


def time_stock(T, x0, P0, ms, predict_only=False, fx_kind="kernel"):
    ukf, step = stock_ukf(T, x0, P0, fx_kind)
    t0 = time.perf_counter()
    for m in ms:
        step(m, predict_only)
    return 1e6 * (time.perf_counter() - t0) / len(ms), ukf


def monte_carlo(T, runs: int) -> dict:
    out = {}
    P0 = T.prior(100.0, 1e-3, 100.0, 1e-3)
    for cls in (O.OrbitEKF, O.OrbitUKF):
        t0 = time.perf_counter()
        nees, nis, dof = T._monte_carlo((cls, {}), runs, 3600.0, P0, 1e-5, 5)
        wall = time.perf_counter() - t0
        for key, total, n in (("ANEES", nees.sum(), 12 * runs), ("NIS", nis, dof)):
            lo, hi = stats.chi2.ppf([0.025, 0.975], n)
            ok = lo < total < hi
            k = runs if key == "ANEES" else dof
            out[(cls.__name__, key)] = (total / k, lo / k, hi / k, ok)
            print(
                f"{cls.__name__:9s} {key:5s} {total / k:7.3f} per {'run' if key == 'ANEES' else 'dof'}"
                f" (95 % band [{lo / k:.3f}, {hi / k:.3f}]) {'ok' if ok else 'OUTSIDE'}"
            )
        print(f"{cls.__name__}: {runs} runs of 1 h in {wall:.1f} s")
    P0 = T.prior(100.0, 1e-3, 10e3, 1e-2)
    n = max(4, runs // 10)
    for name, c in (
        ("EKF", (O.OrbitEKF, {})),
        ("IEKF(3)", (O.OrbitEKF, {"iterations": 3})),
        ("UKF", (O.OrbitUKF, {})),
    ):
        a = T._monte_carlo(c, n, 1200.0, P0, 0.0, 9)[0].mean()
        out[(name, "ANEES_10km")] = a
        print(f"10 km small-body prior, {n} runs of 20 min: {name:8s} ANEES {a:10.1f} (n = 12)")
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--minutes", type=float, default=240.0, help="arc to time (one step per 30 s)")
    p.add_argument("--repeat", type=int, default=3, help="timing runs (best of)")
    p.add_argument("--nees-runs", type=int, default=0, help="Monte Carlo runs (0: none)")
    args = p.parse_args(argv)
    T = _test_module()
    duration = 60.0 * args.minutes
    P0 = T.prior(100.0, 1e-3, 1e3, 1e-3)
    rng = np.random.default_rng(0)
    x0 = T.truth(duration)(T.T0) + np.linalg.cholesky(P0) @ rng.normal(size=12)
    ms = T.noisy(T.clean(duration), rng)
    for cls in (O.OrbitEKF, O.OrbitUKF):  # compile / load the kernels
        time_filter(T.make(cls, x0, P0), ms[:4])
    time_stock(T, x0, P0, ms[:4])
    runs = {
        "ekf": lambda: time_filter(T.make(O.OrbitEKF, x0, P0), ms),
        "ukf_batched": lambda: time_filter(T.make(O.OrbitUKF, x0, P0), ms),
        "ukf_stock_kernel": lambda: time_stock(T, x0, P0, ms)[0],
        "ukf_stock_sim_models": lambda: time_stock(T, x0, P0, ms, fx_kind="sim_models")[0],
        "predict_ukf_batched": lambda: time_predict(T.make(O.OrbitUKF, x0, P0), ms),
        "predict_ukf_stock_kernel": lambda: time_stock(T, x0, P0, ms, True)[0],
        "predict_ukf_stock_sim_models": lambda: time_stock(T, x0, P0, ms, True, "sim_models")[0],
    }
    best = dict.fromkeys(runs, np.inf)
    for _ in range(args.repeat):  # interleaved, best of: the machine may be shared
        for k, run in runs.items():
            best[k] = min(best[k], run())
    out = {
        f"us_per_step_{k}" if not k.startswith("predict") else f"us_per_{k}": v
        for k, v in best.items()
    }
    for kind in ("kernel", "sim_models"):
        out[f"ratio_step_{kind}"] = best["ukf_batched"] / best[f"ukf_stock_{kind}"]
        out[f"ratio_predict_{kind}"] = (
            best["predict_ukf_batched"] / best[f"predict_ukf_stock_{kind}"]
        )
    ukf = T.make(O.OrbitUKF, x0, P0)
    time_filter(ukf, ms)
    _, stock = time_stock(T, x0, P0, ms)
    e = ukf.estimate
    out["stock_minus_ours_over_sigma"] = float(np.max(np.abs(stock.x - e.x) / e.sigma))
    print(
        f"{len(ms)} steps over {args.minutes:.0f} min (one measurement per 30 s), best of "
        f"{args.repeat}, us per predict + update step (predict alone):"
    )
    for name, k in (
        ("EKF", "ekf"),
        ("UKF, sigma points batched", "ukf_batched"),
        ("filterpy UKF, stock, kernel", "ukf_stock_kernel"),
        ("filterpy UKF, stock, sim.models", "ukf_stock_sim_models"),
    ):
        pk = best.get(f"predict_{k}")
        print(f"  {name:32s} {best[k]:8.1f}" + ("" if pk is None else f"  ({pk:.1f})"))
    for kind in ("kernel", "sim_models"):
        print(
            f"  batched / stock ({kind}): {out[f'ratio_step_{kind}']:.3f} per step, "
            f"{out[f'ratio_predict_{kind}']:.3f} per predict (goal <= 0.2)"
        )
    print(f"  stock mean - ours at the end: {out['stock_minus_ours_over_sigma']:.1e} sigma")
    if args.nees_runs:
        out["monte_carlo"] = monte_carlo(T, args.nees_runs)
    return out


if __name__ == "__main__":
    main()
