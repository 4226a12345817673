"""Benchmark: a campaign worker's memory from run to run (it must stay flat: no leak).

Runs the default scenario ``--runs`` times in one process (different seeds, as a campaign
worker would), and prints the resident set size after each run and the growth per run after
the first (which pays for imports and caches).

    python benchmarks/worker_memory.py [--runs 8] [--duration 30min] [--closed-loop]
        [--knowledge estimated|perfect]
"""

from __future__ import annotations

import argparse
import gc
import resource
import sys

from awareness.harness.runner import simulate
from sim.scenario import default_scenario, parse_duration_s


def rss_mb() -> float:
    """Current resident set size [MB] (Linux /proc; falls back to the peak)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * resource.getpagesize() / 1e6
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3


def main(argv: list[str] | None = None) -> list[float]:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--runs", type=int, default=8)
    p.add_argument("--duration", default="30min")
    p.add_argument("--closed-loop", action="store_true")
    p.add_argument(
        "--knowledge",
        choices=("estimated", "perfect"),
        default="estimated",
        help="what the closed loop flies on (with --closed-loop)",
    )
    args = p.parse_args(argv)
    duration = parse_duration_s(args.duration)
    base = default_scenario()
    knowledge = args.knowledge if args.closed_loop else None
    sizes = []
    for k in range(args.runs):
        result = simulate(base, seed=1000 + k, duration_s=duration, knowledge=knowledge)
        del result
        gc.collect()
        sizes.append(rss_mb())
        print(f"run {k + 1}: RSS {sizes[-1]:.1f} MB", flush=True)
    if len(sizes) > 2:
        growth = (sizes[-1] - sizes[1]) / (len(sizes) - 2)
        print(f"growth per run after the first two: {growth:+.2f} MB")
    return sizes


if __name__ == "__main__":
    main(sys.argv[1:])
