"""Benchmark: a campaign's throughput on the local pool of reused worker processes.

Runs ``--runs`` runs of ``--duration`` of the default scenario (the held-in fault kinds of
examples/campaigns/held_in.toml sampled over its dispersions, a fifth fault-free) through
awareness.campaign.engine's LocalPool of ``--workers`` processes, exactly as a campaign does
(each task is engine.execute_group of one sampled run), and prints:

* runs per minute and simulated seconds per wall second, once the pool has started (its
  start-up, the workers' interpreters and imports, is printed apart);
* each worker's resident set size after its first run and after its last (a worker that
  grows from run to run leaks);
* the per-run wall time (median, 10th and 90th percentiles, largest; the first run of each
  worker apart: it loads the kernels).

    python benchmarks/campaign_throughput.py [--runs 20] [--duration 30min] [--workers 2]
        [--knowledge estimated|perfect]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def measured_group(tasks, fork):
    """(In a worker.) engine.execute_group, with the worker's pid and RSS [MB] after it."""
    import psutil

    from awareness.campaign.engine import execute_group

    out = execute_group(tasks, fork)
    return out, os.getpid(), psutil.Process().memory_info().rss / 1e6


def _tasks(runs: int, duration: str, knowledge: str):
    from awareness.campaign.engine import RunTask
    from awareness.campaign.sampling import plan_run
    from awareness.campaign.spec import load_campaign, resolve_scenario

    spec = load_campaign(ROOT / "examples" / "campaigns" / "held_in.toml", duration=duration)
    spec = spec.with_changes(runs=runs, knowledge=knowledge)
    base = resolve_scenario(spec)
    return spec, [
        [RunTask(plan_run(spec, base, i), base, knowledge, spec.duration_s)] for i in range(runs)
    ]


def main(argv: list[str] | None = None) -> dict:
    from awareness.campaign.engine import LocalPool, warm_up_kernels

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=20)
    p.add_argument(
        "--duration", default="30min", help="each run's length (onsets 20-30 min: at least 31min)"
    )
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--knowledge", choices=("estimated", "perfect"), default="estimated")
    a = p.parse_args(argv)
    spec, tasks = _tasks(a.runs, a.duration, a.knowledge)
    warm_up_kernels()
    t0 = time.perf_counter()
    pool = LocalPool(a.workers)
    # The pool's start-up (each worker's interpreter and imports, for its initializer) is
    # measured apart from the runs by a tiny first task per worker.
    startup = [pool.call(os.getpid) for _ in range(a.workers)]
    for f in startup:
        f.result()
    t_ready = time.perf_counter()
    futures = [pool.call(measured_group, t, True) for t in tasks]
    by_worker: dict[int, list[float]] = {}
    walls, firsts = [], []
    for f in futures:  # in submission order: each worker's runs in the order it took them
        entries, pid, rss = f.result()
        first = pid not in by_worker
        by_worker.setdefault(pid, []).append(rss)
        for e, _ in entries:
            (firsts if first else walls).append(e["wall_s"])
            assert e["status"] == "ok", e.get("error")
    t_end = time.perf_counter()
    pool.close()
    wall = t_end - t_ready
    simulated = a.runs * spec.duration_s
    print(
        f"{a.runs} runs of {spec.duration_s / 60:.0f} min ({a.knowledge}, awareness "
        f"{'on' if a.knowledge == 'estimated' else 'off'}) on {a.workers} workers: "
        f"pool start-up {t_ready - t0:.1f} s, then {wall:.1f} s"
    )
    print(
        f"throughput: {a.runs / wall * 60:.1f} runs/min, {simulated / wall:.0f} simulated s per wall s"
    )
    for pid, rss in by_worker.items():
        print(
            f"worker {pid}: {len(rss)} runs, RSS {rss[0]:.0f} MB after its first, {rss[-1]:.0f} MB after its last ({rss[-1] - rss[0]:+.1f} MB)"
        )
    w = np.array(walls or firsts)
    print(
        f"per-run wall time: median {np.median(w):.2f} s, p10 {np.quantile(w, 0.1):.2f}, "
        f"p90 {np.quantile(w, 0.9):.2f}, max {w.max():.2f} (each worker's first run: "
        + ", ".join(f"{x:.2f}" for x in firsts)
        + " s)"
    )
    return {
        "runs_per_min": a.runs / wall * 60,
        "sim_s_per_wall_s": simulated / wall,
        "rss_mb": by_worker,
    }


if __name__ == "__main__":
    main()
