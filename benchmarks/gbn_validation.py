"""Benchmark: the Go-Back-N closed form with the round-trip light time against the packet-level
simulation, over a sweep of FER (1e-5 to 0.5) and four round-trip/window settings, with large
simulation sizes; then the time per call of cn0_distribution (linear, unscented, Monte Carlo)
and the 99 % downlink rate each method plans under a large pointing uncertainty.

Run:  python benchmarks/gbn_validation.py [--slots 20000000] [--samples 10000] [--seed 1]
"""

from __future__ import annotations

import argparse
import math
import time
import timeit

import numpy as np

from awareness.onboard.estimation import link as L
from sim.models import comms as C

FRAME = C.CCSDS_FRAME_BITS
FERS = (1e-5, 1e-4, 1e-3, 1e-2, 0.1, 0.3, 0.5)
#: (label, rate_bps, rtt_s, window)
CONFIGS = (
    ("short RTT, W >= pipe", 8920.0, 2.5, 7),
    ("long RTT, W < pipe", 8920.0, 100.0, 7),
    ("long RTT, W >= pipe", 8920.0, 100.0, 127),
    ("1 au RTT, 10 kbps, W = 7", 1e4, L.round_trip_light_time_s(149_597_870_700.0), 7),
)


def sweep(n_slots: int, seed: int, confidence: float = 0.99) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows = []
    print(f"Go-Back-N: closed form vs packet simulation ({n_slots:.0e} frame times, "
          f"{confidence:.0%} batch-means interval)")  # fmt: skip
    head = f"{'config':27s} {'pipe':>6s} {'FER':>7s} {'closed bps':>12s} {'sim bps':>12s}"
    print(f"{head} {'interval':>27s} {'in':>3s} {'z':>6s} {'go-backs':>9s} {'eq:arq N=W':>11s}")
    for label, rate, rtt, window in CONFIGS:
        for fer in FERS:
            closed = L.go_back_n_throughput_bps(rate, fer, FRAME, rtt, window)
            sim = L.simulate_go_back_n(rng, fer, rate, FRAME, rtt, window, n_frames=n_slots)
            lo, hi = sim.interval_bps(confidence)
            cn0 = C.eb_n0_for_fer_db(fer, C.TURBO_R12_K8920) + 10 * math.log10(rate)
            paper = C.go_back_n_rate_bps(rate, cn0, window, 0.0, C.TURBO_R12_K8920)
            ok = lo <= closed <= hi
            se = sim.efficiency_stderr * rate
            z = (sim.delivered_bps - closed) / se if se > 0.0 else 0.0
            rows.append({"config": label, "fer": fer, "closed_bps": closed,
                         "sim_bps": sim.delivered_bps, "lo_bps": lo, "hi_bps": hi, "inside": ok,
                         "pipe": sim.pipe, "paper_n_window_bps": paper})  # fmt: skip
            print(f"{label:27s} {sim.pipe:6d} {fer:7.0e} {closed:12.3f} {sim.delivered_bps:12.3f} "
                  f"[{lo:12.3f}, {hi:12.3f}] {'yes' if ok else 'NO':>3s} {z:6.2f} {sim.go_backs:9d} "
                  f"{paper:11.1f}")  # fmt: skip
    print(f"inside: {sum(r['inside'] for r in rows)}/{len(rows)}")
    return rows


def timings(n_samples: int, seed: int) -> dict:
    link = C.LinkParams()
    bore = np.array([0.0, 0.0, 1.0])
    target = np.array([math.sin(math.radians(0.5)), 0.0, math.cos(math.radians(0.5))])
    rng = np.random.default_rng(seed)
    out = {}
    print(f"\ncn0_distribution per call (sigma 0.05 deg, mispointed 0.5 deg, MC n = {n_samples}):")
    for m in L.METHODS:

        def call(m=m):
            return L.cn0_distribution(link, 1.496e11, math.radians(0.05), bore, target,
                                      method=m, n_samples=n_samples, rng=rng)  # fmt: skip

        number = 5 if m == "monte_carlo" else 200
        t = min(timeit.repeat(call, number=number, repeat=3)) / number
        d = call()
        out[m] = t
        print(
            f"  {m:12s} {t * 1e3:8.3f} ms   mean {d.mean_dbhz:.4f} dB-Hz, std {d.std_dbhz:.4f} dB"
        )
    print("\n99 % downlink rate planned by each method (on target, sigma 1.5 deg per axis):")
    for m in L.METHODS:
        d = L.cn0_distribution(link, 1.496e11, math.radians(1.5), bore, method=m,
                               n_samples=n_samples, rng=rng)  # fmt: skip
        t0 = time.perf_counter()
        plan = L.plan_downlink_rate(d, link, frame_bits=FRAME, rtt_s=0.0, window=1)
        dt = time.perf_counter() - t0
        print(f"  {m:12s} {plan.rate_bps:10.0f} bps  (1 % quantile {d.quantile(0.01):.2f} dB-Hz, "
              f"planned in {dt * 1e3:.2f} ms)")  # fmt: skip
    d = L.cn0_distribution(link, 1.496e11, math.radians(0.05), bore, method="monte_carlo",
                           n_samples=n_samples, rng=rng)  # fmt: skip
    t0 = time.perf_counter()
    L.plan_downlink_rate(d, link, frame_bits=FRAME, rtt_s=2.5, window=7, objective="throughput")
    out["plan_throughput_mc_s"] = time.perf_counter() - t0
    print(f"plan_downlink_rate(objective='throughput') on {n_samples} MC samples: "
          f"{out['plan_throughput_mc_s'] * 1e3:.0f} ms")  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--slots", type=int, default=20_000_000, help="frame times per simulation")
    p.add_argument("--samples", type=int, default=10_000, help="Monte Carlo C/N0 samples")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    rows = sweep(args.slots, args.seed)
    print(f"sweep: {time.perf_counter() - t0:.1f} s")
    return {"sweep": rows, "timings_s": timings(args.samples, args.seed)}


if __name__ == "__main__":
    main()
