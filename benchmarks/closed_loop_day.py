"""Benchmark: the closed loop's real-time factor beside the truth-only figure, in one run.

Simulates the default scenario for ``--duration`` (default one day) four ways: truth only;
truth and sensors; the closed loop on perfect knowledge; the closed loop on the onboard
estimators (the default; what they cost is the difference from the line above).
Prints wall time, real-time factor and microseconds per 0.1 s attitude tick of each, and the
record size. For scale: a comparable Basilisk closed loop (C++) runs a day in about 3 s.

    python benchmarks/closed_loop_day.py [--duration 1d]
"""

from __future__ import annotations

import argparse
import time

from awareness.harness.runner import simulate
from sim.scenario import default_scenario, parse_duration_s


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--duration", default="1d")
    args = p.parse_args(argv)
    duration = parse_duration_s(args.duration)
    s = default_scenario()
    rows = []
    for label, kw in (
        ("truth only", {"with_sensors": False, "knowledge": None}),
        ("truth + sensors", {"knowledge": None}),
        ("closed, perfect", {"knowledge": "perfect"}),
        ("closed, estimated", {"knowledge": "estimated"}),
    ):
        t0 = time.perf_counter()
        r = simulate(s, duration_s=duration, **kw)
        wall = time.perf_counter() - t0
        ticks = round(duration / s.steps.attitude_s)
        rec_mb = sum(c.nbytes for c in r.table.values()) / 1e6
        rows.append(
            {
                "case": label,
                "wall_s": wall,
                "real_time_factor": duration / wall,
                "us_per_tick": 1e6 * wall / ticks,
                "record_mb": rec_mb,
            }
        )
        print(
            f"{label:18s} {duration / 3600:5.1f} h in {wall:7.1f} s: real-time factor "
            f"{duration / wall:7.0f}, {1e6 * wall / ticks:6.1f} us per tick, record "
            f"{rec_mb:.1f} MB",
            flush=True,
        )
    return rows


if __name__ == "__main__":
    main()
