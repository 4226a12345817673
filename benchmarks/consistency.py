"""Filter consistency of the closed loop on estimates: NEES, ANEES and NIS over seeded runs.

Runs ``--runs`` seeded closed loops of the default scenario on estimated knowledge (each with
its own uplinked initial error, small-body ephemeris dispersion and sensor noise), samples every
``--every`` each filter's error against the truth with its covariance, and prints per state
block (awareness.harness.consistency.BLOCKS: attitude [dtheta_b, gyro bias], 6; orbit, the
spacecraft's and the small body's heliocentric [r, v], 12, of the filter's 18 (its thrust and
SRP error states are not sampled); their parts; mean SoC, 1):

* the ANEES averaged over all samples, against the two-sided 95 % chi-square band of that many
  samples (pooled: samples at different times of one run are correlated, so this band is too
  narrow; the per-time band below is the strict test);
* the fraction of sample times whose ANEES (over the runs) is inside the 95 % band of
  ``runs`` values (Bar-Shalom, Li & Kirubarajan 2001, sec. 5.4.2: about 95 % for a consistent
  filter);
* the mean NIS of each sensor kind against its band.

It draws the ANEES against time with the bands (``--figure``).

    python benchmarks/consistency.py [--runs 50] [--hours 2] [--every 60] [--skip 600]
        [--seed 1000] [--jobs 2] [--attitude-filter mekf|ukf] [--orbit-filter ekf|ukf]
        [--small-body-scale 1]

The state blocks are awareness.harness.consistency.BLOCKS (each filter whole, and the
attitude, gyro bias, spacecraft, small body, relative orbit and SoC on their own). ``--jobs``
splits the seeds among worker processes (the samples are the same as in one process).
"""

from __future__ import annotations

import argparse
import multiprocessing
import time

import numpy as np

from awareness.harness.consistency import ConsistencySamples, consistency_report, probe_runs
from sim.scenario import default_scenario, with_overrides


def _probe(args: tuple) -> ConsistencySamples:
    scenario, seeds, duration_s, every_s, skip_s = args
    return probe_runs(scenario, seeds, duration_s, every_s=every_s, skip_s=skip_s)


def probe_in_parallel(scenario, seeds, duration_s, every_s, skip_s, jobs) -> ConsistencySamples:
    """probe_runs over ``seeds`` split among ``jobs`` processes, the samples in seed order."""
    seeds = list(seeds)
    if jobs <= 1 or len(seeds) < 2:
        return probe_runs(scenario, seeds, duration_s, every_s=every_s, skip_s=skip_s)
    chunks = [seeds[i::jobs] for i in range(jobs)]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(jobs) as pool:
        parts = pool.map(_probe, [(scenario, c, duration_s, every_s, skip_s) for c in chunks])
    order = np.argsort([s for c in chunks for s in c], kind="stable")
    errors = {n: np.concatenate([p.errors[n] for p in parts])[order] for n in parts[0].errors}
    covs = {n: np.concatenate([p.covs[n] for p in parts])[order] for n in parts[0].covs}
    logs = [log for p in parts for log in p.innovations]
    return ConsistencySamples(
        elapsed_s=parts[0].elapsed_s,
        errors=errors,
        covs=covs,
        innovations=[logs[i] for i in order],
    )


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--hours", type=float, default=2.0)
    p.add_argument("--every", type=float, default=60.0, help="sample period [s]")
    p.add_argument("--skip", type=float, default=600.0, help="start sampling after [s]")
    p.add_argument("--seed", type=int, default=1000, help="first seed")
    p.add_argument("--jobs", type=int, default=1, help="worker processes")
    p.add_argument("--figure", default="consistency.png")
    p.add_argument("--attitude-filter", choices=("mekf", "ukf"), default="mekf")
    p.add_argument("--orbit-filter", choices=("ekf", "ukf"), default="ekf")
    p.add_argument(
        "--small-body-scale",
        type=float,
        default=1.0,
        help="the small body's ephemeris sigmas (truth's dispersion and onboard prior) times this",
    )
    args = p.parse_args(argv)
    base = default_scenario()
    sb = base.small_body
    k = args.small_body_scale
    scenario = with_overrides(
        base,
        estimation={"attitude_filter": args.attitude_filter, "orbit_filter": args.orbit_filter},
        small_body={
            "ephemeris_sigma_m": k * sb.ephemeris_sigma_m,
            "ephemeris_sigma_m_s": k * sb.ephemeris_sigma_m_s,
        },
    )
    t0 = time.perf_counter()
    if args.runs < 2 or args.jobs < 1:
        raise SystemExit("--runs must be >= 2 and --jobs >= 1")
    samples = probe_in_parallel(
        scenario,
        range(args.seed, args.seed + args.runs),
        3600.0 * args.hours,
        args.every,
        args.skip,
        args.jobs,
    )
    wall = time.perf_counter() - t0
    rep = consistency_report(samples)
    print(
        f"{args.runs} runs of {args.hours:g} h on estimated knowledge "
        f"({args.attitude_filter}, {args.orbit_filter}; small-body prior "
        f"{scenario.small_body.ephemeris_sigma_m:g} m, {scenario.small_body.ephemeris_sigma_m_s:g} "
        f"m/s) in {wall:.0f} s; samples every {args.every:g} s after {args.skip:g} s"
    )
    for name, f in rep["filters"].items():
        b, pb = f["band"], f["pooled_band"]
        print(
            f"  {name:13s} dim {f['dim']:2d}: ANEES {f['anees']:.3f} (pooled 95 % band "
            f"[{pb.lo:.3f}, {pb.hi:.3f}]); per-time ANEES inside [{b.lo:.3f}, {b.hi:.3f}] at "
            f"{100 * f['inside_fraction']:.0f} % of {f['anees_t'].size} times"
        )
    for kind, n in rep["nis"].items():
        b = n["band"]
        inside = "inside" if b.contains(n["mean"]) else "OUTSIDE"
        print(
            f"  NIS {kind:16s} dof {n['dof']}: mean {n['mean']:.3f} over {n['count']} "
            f"({inside} [{b.lo:.3f}, {b.hi:.3f}])"
        )
    if args.figure:
        _figure(samples.elapsed_s, rep, args.figure)
        print(f"figure: {args.figure}")
    return rep


def _figure(t_s: np.ndarray, rep: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    filters = rep["filters"]
    fig, axes = plt.subplots(len(filters), 1, figsize=(10, 2.6 * len(filters)), sharex=True)
    for ax, (name, f) in zip(np.atleast_1d(axes), filters.items(), strict=True):
        b = f["band"]
        ax.plot(t_s / 3600.0, f["anees_t"], lw=1.0, label=f"ANEES over {f['runs']} runs")
        ax.axhline(f["dim"], color="k", lw=0.8, ls=":", label=f"expected ({f['dim']})")
        ax.axhspan(b.lo, b.hi, color="tab:green", alpha=0.15, label="95 % chi-square band")
        ax.set_ylabel(f"{name}\nANEES [-]")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[-1].set_xlabel("time since the start of the run [h]")
    fig.suptitle(
        "Filter consistency in closed loop: average NEES over seeded runs\nagainst the 95 % "
        "chi-square band (Bar-Shalom et al. 2001, sec. 5.4.2)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
