"""Benchmark: where a second of the default closed loop goes, layer by layer, with awareness on.

Runs the default scenario (``simulate()``, knowledge "estimated": the estimators wrapped by
the awareness: graph, detectors, isolation, response) for ``--duration`` (default 1 h) after a
short warm-up (numba from its cache, imports), and prints

1. the headline, best of ``--repeat``: wall seconds per simulated day of the whole run, and
   the same with ``[awareness] enabled = false`` (the estimators alone);
2. the per-second profile (one more run with a timer on each part): microseconds per
   simulated second spent in each part itself (exclusive: a part's time excludes the timed
   parts it calls; the rest of the run is "harness (rest)"), and its calls per simulated
   second. The timers cost ~0.5 us a call, so the parts add up to a little more than the
   headline.

Parts: the truth (``World.advance``: dynamics, power, comms kernels between control steps),
the sensors (``SensorSuite`` sampling), the flight software's own step (guidance, control,
allocation, executive), the estimators (``EstimatedKnowledge.update``: the attitude, orbit,
SoC and link filters and the measurement routing; awareness.onboard.estimation), the fusion
graph (``FusionGraph``: its add_* calls and ``step``, which closes a keyframe and updates the
gtsam smoother), the detectors (``Monitor``: CUSUM and window tests), the wheel checks, the
isolation (``Isolator``), the awareness's own routing and change tests
(``AwareKnowledge.update`` itself), and the recorder.

    python benchmarks/closed_loop_profile.py [--duration 1h] [--repeat 1] [--json-out F]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from estimators_profile import _patch, _Timers, _unpatch

from awareness.harness.recorder import Recorder
from awareness.harness.runner import simulate
from awareness.onboard.aware.isolation import Isolator
from awareness.onboard.aware.monitor import Monitor
from awareness.onboard.aware.source import AwareKnowledge
from awareness.onboard.aware.wheels import WheelCheck
from awareness.onboard.estimation.knowledge import EstimatedKnowledge
from awareness.onboard.flight_software import FlightSoftware
from awareness.onboard.fusion.graph import FusionGraph
from sim.scenario import default_scenario, parse_duration_s, with_overrides
from sim.sensors.suite import SensorSuite
from sim.world import World

PARTS = (
    (World, "advance", "truth (World.advance)"),
    (SensorSuite, "sample", "sensors"),
    (SensorSuite, "sample_items", "sensors"),
    (SensorSuite, "sample_due", "sensors"),
    (SensorSuite, "history_items", "sensors"),
    (FlightSoftware, "step", "flight software (self)"),
    (EstimatedKnowledge, "update", "estimators"),
    (AwareKnowledge, "update", "awareness: routing, change tests (self)"),
    (FusionGraph, "step", "fusion graph: keyframes, smoother"),
    (FusionGraph, "add_gyro", "fusion graph: add samples"),
    (FusionGraph, "add_star_tracker", "fusion graph: add samples"),
    (FusionGraph, "add_sun_sensor", "fusion graph: add samples"),
    (FusionGraph, "add_array_current", "fusion graph: add samples"),
    (Monitor, "innovation", "detectors"),
    (Monitor, "residual", "detectors"),
    (Monitor, "parameter", "detectors"),
    (Monitor, "close_period", "detectors"),
    (WheelCheck, "sample", "wheel checks"),
    (WheelCheck, "command", "wheel checks"),
    (Isolator, "add", "isolation"),
    (Isolator, "rank", "isolation"),
    (Recorder, "append", "recorder"),
)


def _present(parts):
    """The parts whose method exists (a part renamed since this was written is dropped with a
    note, not an AttributeError halfway through a long run)."""
    out = []
    for cls, name, label in parts:
        if hasattr(cls, name):
            out.append((cls, name, label))
        else:
            print(f"  (no {cls.__name__}.{name}: not timed)", file=sys.stderr)
    return out


def wall_per_day(scenario, duration: float, repeat: int) -> float:
    walls = []
    for _ in range(max(repeat, 1)):
        t0 = time.perf_counter()
        simulate(scenario, duration_s=duration)
        walls.append(time.perf_counter() - t0)
    return min(walls) * 86400.0 / duration


def profile_table(scenario, duration: float) -> tuple[float, dict[str, float], dict[str, float]]:
    """(wall us per simulated second of the timed run, part -> exclusive us/s, part -> calls/s)."""
    timers = _Timers()
    saved = _patch(_present(PARTS), timers)
    try:
        t0 = time.perf_counter()
        simulate(scenario, duration_s=duration)
        wall = time.perf_counter() - t0
    finally:
        _unpatch(saved)
    us = {k: 1e6 * v / duration for k, v in timers.own.items()}
    calls = {k: n / duration for k, n in timers.calls.items()}
    us["harness (rest)"] = 1e6 * wall / duration - sum(us.values())
    calls["harness (rest)"] = 1.0
    return 1e6 * wall / duration, us, calls


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--duration", default="1h", help="simulated time of each run (default 1h)")
    p.add_argument("--warmup", default="120s")
    p.add_argument("--repeat", type=int, default=1, help="headline runs of each (best)")
    p.add_argument("--json-out", help="append the result as one JSON line to this file")
    args = p.parse_args(argv)
    duration = parse_duration_s(args.duration, "--duration")
    aware = default_scenario()
    alone = with_overrides(aware, awareness={"enabled": False})
    for s in (aware, alone):
        simulate(s, duration_s=parse_duration_s(args.warmup, "--warmup"))

    day_aware = wall_per_day(aware, duration, args.repeat)
    day_alone = wall_per_day(alone, duration, args.repeat)
    print(
        f"default closed loop, {duration / 3600:g} h simulated, best of {max(args.repeat, 1)}: "
        f"{day_aware:.1f} s per simulated day with awareness, {day_alone:.1f} s with the "
        f"estimators alone (awareness +{100 * (day_aware / day_alone - 1):.0f} %)"
    )
    wall_us, us, calls = profile_table(aware, duration)
    print(f"per simulated second (timed run: {wall_us:.0f} us/s; exclusive times):")
    for label, v in sorted(us.items(), key=lambda kv: -kv[1]):
        print(
            f"   {label:42s} {v:7.1f} us/s  {100 * v / wall_us:5.1f} %  {calls[label]:6.2f} calls/s"
        )
    result = {
        "benchmark": "closed_loop_profile",
        "simulated_s": duration,
        "wall_s_per_day": {"awareness": day_aware, "estimators_alone": day_alone},
        "timed_run_us_per_s": wall_us,
        "parts_us_per_s": us,
        "calls_per_s": calls,
    }
    if args.json_out:
        with open(args.json_out, "a", encoding="utf-8") as f:
            f.write(json.dumps(result) + "\n")
    return result


if __name__ == "__main__":
    main()
