"""Benchmark: where a closed-loop run's time goes, part by part, per simulated second.

Runs the default scenario for ``--duration`` (default 2 h) on each knowledge source asked for,
with a timer around each part of the loop, and prints the wall time per simulated day and,
per part, microseconds per simulated second and seconds per simulated day:

* ``world.advance``: the truth between two looks at it (the power and disturbance updates
  every second, the compiled attitude ticks, the orbit and link every 10 s);
* ``sensors.history``: the fast sensors (gyro, star trackers) sampled in blocks from the
  World's attitude history; ``sensors.due``: the sensors sampled at a stretch's end (the 1 Hz
  scalar groups, the slow ones); ``sensors.hold``: the same on perfect knowledge, where the
  groups keep each second's truth, and ``sensors.flush``: the groups' held seconds sampled in
  one pass; ``sensors.sample``: whole-suite samples (fault ticks);
* ``onboard.step``: the flight software's control step, its knowledge source included
  (on estimates: the filters); ``onboard.controls``: a control-only step on perfect
  knowledge (FlightSoftware.step_controls, tried first there);
* ``quiet``: runs of quiet seconds on perfect knowledge in one compiled call (World second,
  groups' holds and control step: awareness.harness.quiet), the World's part in them not in
  ``world.advance``;
* ``world.apply``, ``world.apply_controls``, ``recorder``: commands into the World, rows into
  the record;
* ``rest``: the runner's own loop (counting, queueing, availability).

The timers cost ~0.3 us a call, so the parts add up to a little more than an untimed run;
``--untimed`` also prints the untimed wall time (best of ``--repeat``).

    python benchmarks/closed_loop_parts.py [--knowledge perfect,estimated] [--duration 2h]
"""

from __future__ import annotations

import argparse
import time

from awareness.harness.closed_loop import ClosedLoopOnboard
from awareness.harness.recorder import Recorder
from awareness.harness.runner import Run, simulate
from sim.scenario import default_scenario, parse_duration_s
from sim.sensors.suite import SensorSuite
from sim.world import World

PARTS = (
    (World, "advance", "world.advance"),
    (SensorSuite, "history_items", "sensors.history"),
    (SensorSuite, "sample_due", "sensors.due"),
    (SensorSuite, "hold_due", "sensors.hold"),
    (SensorSuite, "flush_groups", "sensors.flush"),
    (SensorSuite, "sample_items", "sensors.sample"),
    (ClosedLoopOnboard, "step", "onboard.step"),
    (ClosedLoopOnboard, "step_controls", "onboard.controls"),
    (Run, "_run_quiet", "quiet"),
    (World, "apply", "world.apply"),
    (World, "apply_controls", "world.apply_controls"),
    (Recorder, "append", "recorder"),
)


def _timed(acc: dict, label: str, f):
    def g(*a, **k):
        t = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[label] = acc.get(label, 0.0) + time.perf_counter() - t

    return g


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--knowledge", default="perfect,estimated")
    p.add_argument("--duration", default="2h")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--untimed", action="store_true")
    args = p.parse_args(argv)
    duration = parse_duration_s(args.duration)
    day = 86400.0 / duration
    s = default_scenario()
    out: dict = {}
    for know in args.knowledge.split(","):
        simulate(s, duration_s=120.0, knowledge=know)  # numba from its cache, imports
        if args.untimed:
            walls = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                simulate(s, duration_s=duration, knowledge=know)
                walls.append(time.perf_counter() - t0)
            print(f"{know}: untimed, best of {args.repeat}: {min(walls) * day:.1f} s per day")
        acc: dict = {}
        saved = [(cls, name, getattr(cls, name)) for cls, name, _ in PARTS]
        try:
            for cls, name, label in PARTS:
                setattr(cls, name, _timed(acc, label, getattr(cls, name)))
            t0 = time.perf_counter()
            simulate(s, duration_s=duration, knowledge=know)
            wall = time.perf_counter() - t0
        finally:
            for cls, name, f in saved:
                setattr(cls, name, f)
        acc["rest"] = wall - sum(acc.values())
        print(f"{know}: {wall * day:.1f} s per simulated day (timed run)")
        for label, v in sorted(acc.items(), key=lambda kv: -kv[1]):
            print(f"   {label:16s} {1e6 * v / duration:7.1f} us/s  {v * day:6.2f} s/day")
        out[know] = {
            "wall_s_per_day": wall * day,
            "parts_s_per_day": {k: v * day for k, v in acc.items()},
        }
    return out


if __name__ == "__main__":
    main()
