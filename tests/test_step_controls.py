"""The control-only step (FlightSoftware.step_controls, World.apply_controls): on a source with a
control view (perfect knowledge), a step where only control runs gives its three commands as
values, with no Knowledge and no Command objects. It must leave the flight software and the
World exactly as the full step does, and give way to the full step whenever anything else
happens (the executive, a TCM, the transmitter, a desaturation)."""

from __future__ import annotations

import copy
import functools

import numpy as np
import pytest

from awareness.harness.runner import build
from awareness.onboard.executive import Mode
from awareness.onboard.flight_software import FlightSoftware
from sim.models.interfaces import Command, Reports
from sim.scenario import default_scenario, with_overrides

HOURS = 3.0


def _scenario():
    """All four modes within three hours (as tests/test_closed_loop.py's case study): a
    recharge at once (SoC 29 %), a TCM due at +3 min, a downlink of the memory's 350 MB."""
    return with_overrides(
        default_scenario(),
        initial={"soc": 0.29},
        onboard={"recharge_done_soc": 0.6, "tcm_times_h": [0.05]},
        spacecraft={"battery": {"capacity_wh": 30.0}},
        data={"initial_bytes": 3.5e8},
    )


@functools.cache  # (read, never changed: the full one serves two modules)
def _run(controls_only: bool, quiet: bool = False):
    """The all-modes scenario for three hours on perfect knowledge: with control-only steps
    or not, and with quiet seconds (awareness.harness.quiet, tests/test_quiet.py) or not."""
    run = build(_scenario(), knowledge="perfect")
    assert run.onboard.controls_only  # perfect knowledge offers its control view
    run.onboard.controls_only = controls_only
    run.start(HOURS * 3600.0)
    if not quiet:
        run._quiet = None
    run.advance_to(round(HOURS * 3600.0 / run.world.clock.dt_s))
    return run


@pytest.fixture(scope="module")
def twins():
    """The same run with control-only steps (no quiet seconds) and without, and what each
    step_controls gave."""
    calls: list = []
    real = FlightSoftware.step_controls

    def spy(self, t_s, measurements):
        out = real(self, t_s, measurements)
        calls.append((self.mode, out is not None))
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(FlightSoftware, "step_controls", spy)
        lean = _run(True)
        full = _run(False)
    return lean, full, calls


def test_a_run_is_the_same_with_control_only_steps(twins):
    lean, full, _ = twins
    a, b = lean.record(HOURS * 3600.0), full.record(HOURS * 3600.0)
    assert a.table.keys() == b.table.keys()
    for k in a.table:
        assert np.array_equal(a.table[k], b.table[k], equal_nan=True), k
    assert a.modes == b.modes
    assert a.onboard_summary == b.onboard_summary
    assert a.measurement_counts == b.measurement_counts
    _same_telemetry(lean.onboard.fsw.telemetry(), full.onboard.fsw.telemetry())


def _same_telemetry(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def test_most_steps_are_control_only_and_every_mode_gives_way_when_it_must(twins):
    lean, _, calls = twins
    steps = round(HOURS * 3600.0 / lean.onboard.period_s)
    assert len(calls) == steps  # (the run without never asked)
    taken = sum(ok for _, ok in calls)
    # Outside the TCM (a long burn here), all but the executive's steps (1 in 10) and the
    # transmitter's switches are control-only; the run saw every mode.
    outside = [ok for mode, ok in calls if mode != Mode.TCM]
    assert 0.85 * len(outside) < sum(outside) <= 0.9 * len(outside)
    assert steps - taken >= steps // 10
    assert not any(ok for mode, ok in calls if mode == Mode.TCM)
    record = lean.record(HOURS * 3600.0)
    assert {"RECHARGE", "TCM", "DOWNLINK"} <= {m["to"] for m in record.modes}
    # The transmitter was switched during the downlink (by full steps).
    assert np.count_nonzero(np.diff(record.table["transmit_cmd"])) >= 1


@pytest.fixture(scope="module")
def _mid_run():
    run = build(default_scenario(), knowledge="perfect")
    run.start(3600.0)
    k = run.world.clock.every(run.onboard.period_s)
    run.advance_to(12_000 + 3 * k)
    assert run.onboard.fsw._n % run.onboard.fsw._k_exec != 0
    return run


@pytest.fixture()
def mid_run(_mid_run):
    """A perfect-knowledge run 20 min in (a control step just taken), at a step where only
    control runs (not the executive's): a copy of its own for each test."""
    return _mid_run.fork()


def _state(fsw: FlightSoftware) -> dict:
    return {
        "n": fsw._n,
        "seen": fsw.measurements_seen,
        "desat": fsw.desat_active,
        "transmit": fsw.transmit,
        "mode": fsw.mode,
        "telemetry": fsw.telemetry(),
        "lean_last": id(fsw._lean_last),
    }


def _values(cmds: list[Command]) -> dict:
    return {c.target: c.value for c in cmds}


def test_step_controls_gives_the_full_steps_commands_and_state(mid_run):
    twin = copy.deepcopy(mid_run)
    lean, full = mid_run.onboard.fsw, twin.onboard.fsw
    t = mid_run.world.t_s
    got = lean.step_controls(t, Reports([]))
    cmds = full.step(t, Reports([]))
    assert got is not None
    assert [c.target for c in cmds] == ["wings", "wheels", "thrusters"]
    want = _values(cmds)
    assert got[0] == want["wings"]
    assert np.array_equal(got[1], want["wheels"]) and np.array_equal(got[2], want["thrusters"])
    s_lean, s_full = _state(lean), _state(full)
    _same_telemetry(s_lean.pop("telemetry"), s_full.pop("telemetry"))
    del s_lean["lean_last"], s_full["lean_last"]
    assert s_lean == s_full
    # The next full step hands the source the commands of the control-only step.
    t2 = t + lean.period_s
    seen = []
    lean.knowledge.update = lambda t_s, m, last: seen.append(last) or lean.knowledge.read()
    lean.step(t2, Reports([]))
    assert _values(seen[0]).keys() == want.keys()
    assert seen[0][0].value == want["wings"]
    assert all(np.array_equal(_values(seen[0])[k], want[k]) for k in ("wheels", "thrusters"))


@pytest.mark.parametrize("case", ["executive", "tcm", "desaturation", "transmitter", "no view"])
def test_step_controls_gives_way_and_changes_nothing(mid_run, case):
    fsw, world = mid_run.onboard.fsw, mid_run.world
    if case == "executive":
        fsw._n = fsw._k_exec * 7
    elif case == "tcm":
        fsw.mode = Mode.TCM
    elif case == "desaturation":  # a wheel past 70 % of its top speed starts a dump
        world.state.wheel_speeds_rad_s[0] = 0.9 * world.design.wheels.max_speed_rad_s
    elif case == "transmitter":  # on while not downlinking: it must be switched off
        fsw.transmit = True
    else:
        fsw._control_view = None
    before = _state(fsw)
    assert fsw.step_controls(world.t_s, Reports([])) is None
    after = _state(fsw)
    _same_telemetry(after.pop("telemetry"), before.pop("telemetry"))
    assert after == before


def test_apply_controls_is_the_three_commands(mid_run):
    world = mid_run.world
    twin = copy.deepcopy(world)
    tau = np.array([1e-3, -2e-3, 3e-4, 0.0])[: len(world.cmd_wheel_torques_nm)]
    forces = np.zeros(len(world.cmd_thruster_forces_n))
    held = world.cmd_thruster_forces_n
    world.apply_controls(0.25, tau, forces)
    for c in (Command(0.0, "wings", 0.25), Command(0.0, "wheels", tau)):
        twin.apply(c)
    twin.apply(Command(0.0, "thrusters", forces))
    assert world.cmd_wing_angle_rad == twin.cmd_wing_angle_rad == 0.25
    assert np.array_equal(world.cmd_wheel_torques_nm, twin.cmd_wheel_torques_nm)
    assert world.cmd_wheel_torques_nm is not tau  # the world's own copy
    if not held.any():  # the same thruster command keeps the held object (its cache key)
        assert world.cmd_thruster_forces_n is held


@pytest.mark.parametrize(
    "args, name",
    [
        ((float("nan"), None, None), "wings"),
        ((0.0, [0.0, float("inf")], None), "wheels"),
        ((0.0, None, [float("nan")]), "thrusters"),
    ],
)
def test_apply_controls_names_a_bad_command(mid_run, args, name):
    world = mid_run.world
    n_w, n_t = len(world.cmd_wheel_torques_nm), len(world.cmd_thruster_forces_n)
    wing, tau, forces = args
    tau = np.zeros(n_w) if tau is None else np.resize(np.asarray(tau, float), n_w)
    forces = np.zeros(n_t) if forces is None else np.resize(np.asarray(forces, float), n_t)
    with pytest.raises(ValueError, match=f"command {name}"):
        world.apply_controls(wing, tau, forces)


def test_apply_controls_rechecks_the_thrusters_after_any_other_command(mid_run):
    """The idle thrusters' read-only array is taken without a check while the command it left
    is held; a thruster command in between (a desaturation's, by apply) is undone by it."""
    world = mid_run.world
    tau = np.zeros(len(world.cmd_wheel_torques_nm))
    idle = np.zeros(len(world.cmd_thruster_forces_n))
    idle.setflags(write=False)
    world.apply_controls(0.0, tau, idle)
    held = world.cmd_thruster_forces_n
    world.apply_controls(0.0, tau, idle)
    assert world.cmd_thruster_forces_n is held
    firing = np.zeros_like(idle)
    firing[0] = 0.5
    world.apply(Command(0.0, "thrusters", firing))
    assert world.cmd_thruster_forces_n[0] == 0.5
    world.apply_controls(0.0, tau, idle)
    assert not world.cmd_thruster_forces_n.any()
