"""Benchmark: microseconds per flight-software step (the 1 Hz control step) on perfect knowledge.

Runs the default scenario in closed loop on perfect knowledge for ``--duration`` (default 4 h:
the first hour is SCIENCE with the initial eigen-axis slew, then a TCM with its slew and hold,
then SCIENCE again: slew, then hold from about +3 h) and times the flight software's every
step alone: ``FlightSoftware.step_controls`` where only control runs (the control step on the
source's control view), else ``FlightSoftware.step`` (knowledge read, executive every 10th
step, mode actions, guidance, control, allocation), the world's propagation not counted. Steps are grouped by mode and by
whether an eigen-axis slew was under way at that step; the headline figures are SCIENCE hold
and SCIENCE slew (mean over the steps, the executive's every 10th step included; median and 90th
percentile beside it). A short run first loads (or compiles) the compiled kernels; its time is
printed apart.

    python benchmarks/fsw_step.py [--duration 4h] [--sensors]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from awareness.harness.runner import build
from sim.scenario import default_scenario, parse_duration_s


def _timed_run(duration_s: float, with_sensors: bool) -> tuple[dict, float]:
    """Per-step wall times [s] of the flight software (step_controls, or step where that
    gives way) keyed by (mode name, slewing), and the run's total wall time [s]."""
    run = build(default_scenario(), with_sensors=with_sensors, knowledge="perfect")
    fsw = run.onboard.fsw
    inner, inner_controls = fsw.step, fsw.step_controls
    times: dict[tuple[str, bool], list[float]] = {}
    clock = time.perf_counter
    declined = [0.0]  # a control-only step that gave way: counted with the full step after it

    def keep(t_s, dt):
        slewing = fsw.slew is not None and not fsw.slew.done(t_s)
        times.setdefault((fsw.mode.name, slewing), []).append(dt)

    def step(t_s, measurements):
        t0 = clock()
        cmds = inner(t_s, measurements)
        keep(t_s, clock() - t0 + declined[0])
        declined[0] = 0.0
        return cmds

    def step_controls(t_s, measurements):
        t0 = clock()
        out = inner_controls(t_s, measurements)
        if out is None:
            declined[0] = clock() - t0
        else:
            keep(t_s, clock() - t0)
        return out

    # Instance attributes: the runner calls onboard.fsw's step_controls, then step if needed.
    fsw.step, fsw.step_controls = step, step_controls
    t0 = clock()
    run.start(duration_s)
    run.advance_to(round(duration_s / run.world.clock.dt_s))
    return times, clock() - t0


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--duration", default="4h")
    p.add_argument("--sensors", action="store_true", help="run the sensors too (unused onboard)")
    args = p.parse_args(argv)
    duration = parse_duration_s(args.duration)

    t0 = time.perf_counter()
    warm, _ = _timed_run(60.0, args.sensors)
    first = next(iter(warm.values()))[0]
    print(
        f"warm-up: 60 s run in {time.perf_counter() - t0:.2f} s (first step {1e3 * first:.1f} ms: "
        "kernels loaded or compiled)"
    )

    times, wall = _timed_run(duration, args.sensors)
    total = sum(sum(v) for v in times.values())
    n = sum(len(v) for v in times.values())
    print(
        f"{duration / 3600:.1f} h closed loop on perfect knowledge in {wall:.2f} s, of which "
        f"the flight software {total:.2f} s ({n} steps, {1e6 * total / n:.1f} us per step)"
    )
    print(f"{'mode':10s} {'slewing':8s} {'steps':>6s} {'mean us':>9s} {'median':>8s} {'p90':>8s}")
    out = {}
    for (mode, slewing), v in sorted(times.items()):
        a = 1e6 * np.asarray(v)
        row = {"steps": a.size, "mean_us": a.mean(), "median_us": np.median(a)}
        row["p90_us"] = float(np.percentile(a, 90))
        out[(mode, slewing)] = row
        print(
            f"{mode:10s} {slewing!s:8s} {a.size:6d} {row['mean_us']:9.1f} "
            f"{row['median_us']:8.1f} {row['p90_us']:8.1f}"
        )
    for label, key in (("SCIENCE hold", ("SCIENCE", False)), ("SCIENCE slew", ("SCIENCE", True))):
        if key in out:
            print(f"{label}: {out[key]['mean_us']:.1f} us per step (mean)")
    return out


if __name__ == "__main__":
    main()
