"""Benchmark: where the onboard estimators' time goes in the closed loop, per simulated second.

Runs the default scenario on estimated knowledge (``simulate(..., knowledge="estimated")``)
for ``--duration`` (default 1 h) after a short warm-up (numba from its cache, imports), and
prints

1. the headline, best of ``--repeat``: the wall time per simulated day of the whole closed
   loop, and the estimators' share, microseconds per simulated second: the time spent in
   ``EstimatedKnowledge.update`` (one timer per control step: the knowledge source and every
   filter it drives);
2. the parts (one more run, a timer on each part below): microseconds per simulated second
   spent in each part itself (exclusive: a part's time excludes the timed parts it calls),
   and the calls per simulated second. The timers cost ~0.5 us a call, so the parts add up to
   a little more than the headline;
3. with ``--cprofile N``: cProfile's top ``N`` functions (by own time) of one more run,
   restricted to ``--cprofile-filter`` (default: the estimation package and what it calls
   from sim.models), for the details below the parts.

Parts (``knowledge.*``: awareness/onboard/estimation/knowledge.py; the filters: attitude.py,
orbit.py, battery.py of the same package):

* ``knowledge.update (self)``: the commands booked, the reports sorted;
  ``knowledge._route (self)``: the routing loop itself (groups, wheel and data readings);
* ``knowledge._gather``: reading the reports' columns (the gyro rows as columns), the star
  tracker / sun sensor decimation; ``knowledge._wanted``: the same, one Measurement a row, for
  what ``_gather`` does not take (0 calls on the default scenario but the first step);
  ``knowledge._flush_gyro``: handing the gyro samples to the filter (without the filter);
* ``attitude.propagate_gyro_block``, ``attitude.update`` (star trackers, sun sensors),
  ``attitude.set_sun_direction``, ``attitude.peek`` (the knowledge's attitude);
* ``orbit.update``, ``orbit.predict``, ``orbit.set_attitude`` and the knowledge source's
  ``knowledge._update_orbit`` / ``_commit_orbit`` around them;
* ``battery.update`` (currents and voltages);
* ``knowledge._knowledge``: the Knowledge snapshot (orbit extrapolation, innovation counts,
  health), ``filters.drain``: the innovation records handed over.

    python benchmarks/estimators_profile.py [--duration 1h] [--repeat 3] [--cprofile 30]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time

from awareness.harness.runner import simulate
from awareness.onboard.estimation.attitude import _AttitudeFilter
from awareness.onboard.estimation.battery import CoulombCountingSoC
from awareness.onboard.estimation.core import Estimator
from awareness.onboard.estimation.knowledge import EstimatedKnowledge
from awareness.onboard.estimation.orbit import _OrbitFilter
from sim.scenario import default_scenario, parse_duration_s

PARTS = (
    (EstimatedKnowledge, "update", "knowledge.update (self)"),
    (EstimatedKnowledge, "_gather", "knowledge._gather"),
    (EstimatedKnowledge, "_wanted", "knowledge._wanted"),
    (EstimatedKnowledge, "_route", "knowledge._route (self)"),
    (EstimatedKnowledge, "_flush_gyro", "knowledge._flush_gyro"),
    (EstimatedKnowledge, "_update_orbit", "knowledge._update_orbit"),
    (EstimatedKnowledge, "_commit_orbit", "knowledge._commit_orbit"),
    (EstimatedKnowledge, "_knowledge", "knowledge._knowledge"),
    (_AttitudeFilter, "propagate_gyro_block", "attitude.propagate_gyro_block"),
    (_AttitudeFilter, "update", "attitude.update"),
    (_AttitudeFilter, "set_sun_direction_i", "attitude.set_sun_direction"),
    (_AttitudeFilter, "peek", "attitude.peek"),
    (_OrbitFilter, "update", "orbit.update"),
    (_OrbitFilter, "predict", "orbit.predict"),
    (_OrbitFilter, "set_attitude", "orbit.set_attitude"),
    (CoulombCountingSoC, "update", "battery.update"),
    (Estimator, "drain", "filters.drain"),
)


class _Timers:
    """Exclusive timers: each timed call's time, less that of the timed calls it makes."""

    def __init__(self) -> None:
        self.own: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[float] = []  # the children's time of each open call

    def wrap(self, label: str, f):
        own, calls, stack = self.own, self.calls, self._stack
        clock = time.perf_counter

        def g(*a, **k):
            stack.append(0.0)
            t = clock()
            try:
                return f(*a, **k)
            finally:
                dt = clock() - t
                children = stack.pop()
                own[label] = own.get(label, 0.0) + dt - children
                calls[label] = calls.get(label, 0) + 1
                if stack:
                    stack[-1] += dt

        return g


def _patch(parts, timers: _Timers) -> list:
    """Wrap each (class, method) in a timer; returns what :func:`_unpatch` needs."""
    saved = []
    for cls, name, label in parts:
        saved.append((cls, name, cls.__dict__.get(name)))
        setattr(cls, name, timers.wrap(label, getattr(cls, name)))
    return saved


def _unpatch(saved: list) -> None:
    for cls, name, orig in reversed(saved):
        if orig is None:
            delattr(cls, name)
        else:
            setattr(cls, name, orig)


def headline(scenario, duration: float, repeat: int) -> tuple[float, float]:
    """Best of ``repeat``: (wall seconds per simulated day, estimators' us per simulated
    second)."""
    walls, ests = [], []
    for _ in range(repeat):
        timers = _Timers()
        saved = _patch([(EstimatedKnowledge, "update", "estimators")], timers)
        try:
            t0 = time.perf_counter()
            simulate(scenario, duration_s=duration, knowledge="estimated")
            walls.append(time.perf_counter() - t0)
        finally:
            _unpatch(saved)
        ests.append(timers.own["estimators"])
    return min(walls) * 86400.0 / duration, 1e6 * min(ests) / duration


def parts(scenario, duration: float) -> _Timers:
    timers = _Timers()
    saved = _patch(PARTS, timers)
    try:
        simulate(scenario, duration_s=duration, knowledge="estimated")
    finally:
        _unpatch(saved)
    return timers


def profile(scenario, duration: float, top: int, where: str) -> str:
    pr = cProfile.Profile()
    pr.enable()
    simulate(scenario, duration_s=duration, knowledge="estimated")
    pr.disable()
    out = io.StringIO()
    st = pstats.Stats(pr, stream=out).sort_stats("tottime")
    st.print_stats(where, top) if where else st.print_stats(top)
    return out.getvalue()


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--duration", default="1h")
    p.add_argument("--warmup", default="120s")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--cprofile", type=int, default=0, metavar="N")
    p.add_argument("--cprofile-filter", default="estimation|sim/models")
    args = p.parse_args(argv)
    duration = parse_duration_s(args.duration)
    s = default_scenario()
    simulate(s, duration_s=parse_duration_s(args.warmup), knowledge="estimated")

    wall_day, est_us = headline(s, duration, args.repeat)
    print(
        f"estimated closed loop, {duration / 3600:g} h, best of {args.repeat}: "
        f"{wall_day:.1f} s per simulated day; estimators {est_us:.1f} us per simulated second "
        f"({est_us * 0.0864:.1f} s per simulated day)"
    )
    timers = parts(s, duration)
    total = sum(timers.own.values())
    print(f"parts (timed run; exclusive times, sum {1e6 * total / duration:.1f} us/s):")
    for label, v in sorted(timers.own.items(), key=lambda kv: -kv[1]):
        print(
            f"   {label:30s} {1e6 * v / duration:7.1f} us/s  "
            f"{timers.calls[label] / duration:6.2f} calls/s"
        )
    if args.cprofile:
        print(profile(s, duration, args.cprofile, args.cprofile_filter))
    return {
        "wall_s_per_day": wall_day,
        "estimators_us_per_s": est_us,
        "parts_us_per_s": {k: 1e6 * v / duration for k, v in timers.own.items()},
    }


if __name__ == "__main__":
    main()
