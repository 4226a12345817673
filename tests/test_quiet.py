"""Quiet seconds (awareness.harness.quiet): on perfect knowledge, runs of seconds where only
the World's second, the groups' holds and a control-only step happen, in one compiled call.
A run with them must be the same bits as the second-by-second loop, whatever stops them: the
SRP plates rebuilt as the wings turn, a control step that needs the full step (the
transmitter switched, a desaturation), a World second that fails."""

from __future__ import annotations

import collections
import pickle

import numpy as np
import pytest

import awareness.harness.runner as R
from awareness.harness.quiet import STOP_CONTROL, STOP_NONE, STOP_PLATES, STOP_WORLD
from awareness.harness.runner import build
from sim.scenario import default_scenario
from tests.test_step_controls import HOURS, _run, _same_telemetry


def _same_runs(a: R.Run, b: R.Run, duration_s: float) -> None:
    ra, rb = a.record(duration_s), b.record(duration_s)
    assert ra.table.keys() == rb.table.keys()
    for k in ra.table:
        assert np.array_equal(ra.table[k], rb.table[k], equal_nan=True), k
    assert ra.modes == rb.modes and ra.onboard_summary == rb.onboard_summary
    assert ra.measurement_counts == rb.measurement_counts
    assert pickle.dumps(ra.measurements) == pickle.dumps(rb.measurements)
    _same_telemetry(a.onboard.fsw.telemetry(), b.onboard.fsw.telemetry())
    sa, sb = vars(a.world.state), vars(b.world.state)
    assert sa.keys() == sb.keys()
    for k in sa:
        assert np.array_equal(sa[k], sb[k]), k
    assert a.world.cmd_wing_angle_rad == b.world.cmd_wing_angle_rad
    assert np.array_equal(a.world.cmd_wheel_torques_nm, b.world.cmd_wheel_torques_nm)
    assert a.onboard.fsw._n == b.onboard.fsw._n


@pytest.fixture()
def stops(monkeypatch):
    """The STOP_* of every quiet call, and the seconds each ran."""
    seen: collections.Counter = collections.Counter()
    real = R.Run._run_quiet

    def spy(self, n, now, keep_dt):
        out = real(self, n, now, keep_dt)
        seen[int(self._quiet.result[2])] += 1
        seen["seconds"] += int(self._quiet.result[0])
        return out

    monkeypatch.setattr(R.Run, "_run_quiet", spy)
    return seen


def test_all_modes_for_three_hours_are_the_same_bits_with_quiet_seconds(stops):
    """Recharge, TCM, downlink (transmitter switched on during it): the record, the
    measurement counts, the flight software's state and the truth at the end."""
    quiet = _run(True, quiet=True)
    assert stops["seconds"] > 0.3 * HOURS * 3600  # (the TCM takes half of these hours)
    full = _run(False)
    _same_runs(quiet, full, HOURS * 3600.0)


@pytest.fixture(scope="module")
def default_2h():
    """Two hours of the default scenario on perfect knowledge, measurements recorded, run
    to a quarter past and then on (as a caller stepping a run would)."""

    def run(quiet: bool) -> R.Run:
        r = build(default_scenario(), knowledge="perfect")
        r.start(7200.0, record_measurements=True)
        if not quiet:
            r._quiet = None
        r.advance_to(18_005)  # (stops mid-second: the next call resumes there)
        r.advance_to(72_000)
        return r

    return run


def test_default_scenario_is_the_same_bits_and_mostly_quiet(default_2h, stops):
    quiet = default_2h(True)
    assert stops["seconds"] > 0.3 * 7200  # (a long slew and a TCM in these hours)
    assert stops[STOP_PLATES] >= 1 and stops[STOP_NONE] >= 1
    _same_runs(quiet, default_2h(False), 7200.0)


def _early(quiet: bool) -> R.Run:
    """The default scenario 30 min and 2 s in (the first slew, in SCIENCE; past the orbit
    and link steps of the half hour: quiet seconds come next)."""
    run = build(default_scenario(), knowledge="perfect")
    run.start(7200.0)
    if not quiet:
        run._quiet = None
    run.advance_to(18_020)
    return run


def _failing(quiet: bool) -> R.Run:
    """:func:`_early`, with an infinite thruster torque that makes the attitude ticks
    non-finite."""
    run = _early(quiet)
    run.world.state.thruster_torque_b = np.array([np.inf, 0.0, 0.0])
    return run


def test_a_world_second_that_fails_inside_quiet_seconds_fails_as_it_would_alone():
    """The World's own error, at the same tick, and the same record of what was computed."""
    errors, runs = [], []
    for quiet in (True, False):
        run = _failing(quiet)
        end = run.world.clock.tick + 600
        with pytest.raises(ValueError, match="non-finite state") as e:
            run.advance_to(end)
        errors.append((str(e.value), run.world.clock.tick))
        runs.append(run)
    assert errors[0] == errors[1]
    a, b = (r.record(7200.0, stop=ValueError("x")) for r in runs)
    for k in a.table:
        assert np.array_equal(a.table[k], b.table[k], equal_nan=True), k
    assert a.measurement_counts == b.measurement_counts


def test_stop_world_is_what_the_kernel_says_on_a_failed_second(monkeypatch):
    seen = []
    real = R.Run._run_quiet

    def spy(self, n, now, keep_dt):
        try:
            return real(self, n, now, keep_dt)
        finally:
            seen.append(int(self._quiet.result[2]))

    run = _failing(True)
    monkeypatch.setattr(R.Run, "_run_quiet", spy)
    with pytest.raises(ValueError):
        run.advance_to(run.world.clock.tick + 600)
    assert seen == [STOP_WORLD]


def test_a_desaturation_inside_quiet_seconds_is_the_full_steps(stops):
    """A wheel past 70 % of its top speed: the control step gives way (STOP_CONTROL) and
    the full step starts the desaturation, as without quiet seconds."""
    runs = []
    for quiet in (True, False):
        run = _early(quiet)
        run.world.state.wheel_speeds_rad_s[0] = 0.75 * run.world.design.wheels.max_speed_rad_s
        run.advance_to(run.world.clock.tick + 3000)
        runs.append(run)
    assert stops[STOP_CONTROL] >= 1
    assert runs[0].record(7200.0).table["desat_active"].any()
    _same_runs(*runs, 7200.0)


def test_quiet_seconds_only_where_they_apply():
    est = build(default_scenario(), knowledge="estimated")
    est.start(60.0)
    assert est._quiet is None  # the filters read every measurement
    perfect = build(default_scenario(), knowledge="perfect")
    perfect.start(60.0)
    assert perfect._quiet is not None
    # A group reading what a quiet second changes but does not record: none.
    run = build(default_scenario(), knowledge="perfect")
    group = next(g for g in run.sensors._groups if g.kind == "element")
    group._field_names = [*group._field_names, "wing_angles_rad"]
    run.start(60.0)
    assert run._quiet is None


def test_a_fork_of_a_run_with_quiet_seconds_goes_on_the_same(default_2h):
    run = default_2h(True)
    twin = run.fork()
    end = run.world.clock.tick + 3000
    run.advance_to(end)
    twin.advance_to(end)
    _same_runs(run, twin, 7200.0)


def test_the_quiet_kernel_takes_the_world_s_arguments_as_the_world_step_kernel_does():
    """quiet_seconds_kernel passes World.fused_args through as a block: its parameters there
    are world_step_kernel's, in the same order (a change to one must be made to the other)."""
    import inspect

    from awareness.harness.quiet import quiet_seconds_kernel
    from sim.models.world_step import world_step_kernel

    world = list(inspect.signature(world_step_kernel.py_func).parameters)
    quiet = list(inspect.signature(quiet_seconds_kernel.py_func).parameters)
    start = quiet.index(world[0])
    assert quiet[start : start + len(world)] == world
