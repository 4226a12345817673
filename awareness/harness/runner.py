"""A run as a function: :func:`simulate` turns a scenario, faults and a seed into a
:class:`~awareness.harness.record.RunRecord`. No file I/O; the same inputs give the same bits on
any worker. Writing a run directory (awareness.harness.rundir), campaigns and the CLI are built
on it.

Order of one tick: the world steps (faults due at that tick act first, inside World.step); the
sensors due sample the new state; on control ticks the onboard software reads its knowledge and
the measurements that have become available, and its commands are applied for the next tick.

Everything is validated before the first step: the scenario (sim.scenario), the faults against
the components that exist (an unknown target, or a sensor fault on a run without sensors, is a
FaultSpecError), faults due after the end of the run, and the size of the record.
"""

from __future__ import annotations

import copy
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from awareness.harness.columns import truth_columns
from awareness.harness.platform import platform_info
from awareness.harness.quiet import (
    QUIET_UNRECORDED,
    SNAP_SCALARS,
    STOP_CONTROL,
    STOP_WORLD,
    quiet_seconds_kernel,
    snap_layout,
)
from awareness.harness.record import MeasurementRecorder, RunRecord
from awareness.harness.recorder import Recorder
from awareness.onboard.executive import Mode
from faults import FaultInjector, FaultSpec, FaultSpecError, faults_from_tables
from sim.disturbances import PLATES_REBUILD_RAD
from sim.models import world_step as WS
from sim.models.constants import GM_SUN_M3_S2
from sim.models.design import dispersed_ephemeris
from sim.models.interfaces import MeasurementBlock, Reports
from sim.scenario import Scenario, ScenarioError, design_of, sensors_config
from sim.seeding import RunSeeds
from sim.sensors import SensorSuite
from sim.sensors.groups import ScalarGroup
from sim.world import AttitudeHistory, World, jd_to_s

#: The largest record simulate() will hold in memory [bytes] unless told otherwise: a one-day
#: default run is about 10 MB, so this allows some 200 days at the default record step.
MAX_RECORD_BYTES = 2 * 1024**3

PERFECT = "perfect"
ESTIMATED = "estimated"


class RunStopped(Exception):
    """A run stopped before its end; ``record`` holds what was computed (``complete`` False)."""

    def __init__(self, record: RunRecord, message: str) -> None:
        super().__init__(message)
        self.record = record


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run; ``record`` holds what was computed. A KeyboardInterrupt still."""

    def __init__(self, record: RunRecord) -> None:
        super().__init__("interrupted")
        self.record = record


@dataclass
class Run:
    """The live objects of one run (World, sensors, injector, onboard) and its loop: built and
    validated by :func:`build`, started by :meth:`start`, advanced by :meth:`advance_to`, and
    turned into a RunRecord by :meth:`record`. :meth:`fork` copies it whole (every piece of
    state lives in these objects), so a campaign can run to a fault onset once and branch."""

    scenario: Scenario
    world: World
    sensors: SensorSuite | None
    injector: FaultInjector | None
    onboard: Any
    seeds: RunSeeds
    specs: tuple[FaultSpec, ...]
    knowledge_label: str
    recorder: Recorder | None = None
    measurements: MeasurementRecorder | None = None
    _counts_single: dict = field(default_factory=dict)  # samples by sensor (but groups')
    _block_counts: dict = field(default_factory=dict)  # group blocks by their sensors' tuple
    pending: list = field(default_factory=list)  # sampled, not yet available onboard (latency)
    _last_kept: dict = field(default_factory=dict)
    _k_rec: int = 0
    _k_ctl: int = 0
    _stride: int = 1
    _history: AttitudeHistory | None = None
    _fast: list = field(default_factory=list)
    _slow: list = field(default_factory=list)
    _defer: bool = False
    _cap: int = 1
    _rows: int = 0  # history rows held, from tick _row0_tick on
    _row0_tick: int = 0
    _quiet: Any = None  # quiet seconds' scratch (awareness.harness.quiet), None: not used

    def columns(self) -> list:
        """The record's columns: the World's truth and commands, and the onboard's."""
        onboard = self.onboard
        return truth_columns(self.world) + (onboard.columns() if onboard is not None else [])

    def start(self, duration_s: float, record_measurements: bool = False, columns=None) -> None:
        """Set up the record for ``duration_s`` (``columns``: :meth:`columns`, if the caller
        has them already) and take the first row (the flight software's first commands
        applied)."""
        world, onboard = self.world, self.onboard
        columns = self.columns() if columns is None else columns
        n_ticks = round(duration_s / world.clock.dt_s)
        self._k_rec = world.clock.every(self.scenario.steps.record_s)
        self._k_ctl = world.clock.every(onboard.period_s) if onboard is not None else 0
        self.recorder = Recorder(columns, n_ticks // self._k_rec + 2)
        if record_measurements and self.sensors is not None:
            self.measurements = MeasurementRecorder(order=list(self.sensors.components))
        # Ticks between the instants something looks at the world (a control step, a record
        # row, a sample of a sensor that reads more than the attitude) run in one compiled
        # stretch (World.advance); the attitude-only sensors (star trackers, gyro) due in
        # between are sampled afterwards from the stretch's per-tick attitude history.
        self._stride = self._k_rec
        if self._k_ctl:
            self._stride = math.gcd(self._stride, self._k_ctl)
        if self.sensors is not None:
            self._stride = math.gcd(self._stride, world.k_power)  # the Sun direction's update
            for k, sensor in self.sensors.schedule:
                if not sensor.attitude_only:
                    self._stride = math.gcd(self._stride, k)
            # The only sensors that can be due between stretches' ends: sampled from the
            # history, the stretch's last tick included; the others at the stretch's end.
            self._fast = [(k, x) for k, x in self.sensors.schedule if k % self._stride]
            self._slow = [(k, x) for k, x in self.sensors.schedule if not k % self._stride]
            # Flight software that does not read measurements (perfect knowledge), or none:
            # the fast sensors' rows are held over stretches up to a record step and sampled
            # in one pass (the same samples, fewer calls).
            self._defer = onboard is None or not getattr(onboard, "reads_measurements", True)
            self._cap = self._stride
            if self._defer:
                self._cap = max(
                    self._stride, min(self._k_rec, 10_000) // self._stride * self._stride
                )
            self._history = AttitudeHistory(self._cap)
            self._quiet = _QuietScratch.for_run(self)
        if onboard is not None:
            for c in onboard.step(world.t_s, []):
                world.apply(c)
        self.recorder.append(world, onboard)

    def advance_to(self, tick: int, bar=None) -> None:
        """Run to the clock tick ``tick`` (sensors, onboard, record at their ticks)."""
        world, suite, onboard = self.world, self.sensors, self.onboard
        k_rec, k_ctl = self._k_rec, self._k_ctl
        keep_dt = self.scenario.steps.record_s - 0.5 * world.clock.dt_s
        clock = world.clock
        take = self._take  # (samples are taken at once: a stop keeps what was sampled)
        lean = onboard is not None and getattr(onboard, "controls_only", False)
        quiet = self._quiet
        while clock.tick < tick:
            now = clock.tick
            n = min(self._stride - now % self._stride, tick - now)
            if quiet is not None and now % k_ctl == 0 and (s := self._quiet_span(now, tick)):
                # Quiet seconds in one compiled call (awareness.harness.quiet); then on with
                # the next, or with this tick's control step if it needs the full step.
                if self._run_quiet(s, now, keep_dt):
                    continue
                now = clock.tick
            elif suite is None:
                world.advance(n)
                now += n
            else:
                # A fault acts at the end of its tick, before that tick's samples: the ticks
                # sampled from the history must come before it, so a stretch stops short of
                # the fault's tick, which then runs alone, after the rows held are sampled.
                j = world.ticks_to_fault_event()
                if j is not None:
                    n = min(n, max(1, j - 1))
                if n == 1:
                    take(self._sample_held(), keep_dt)
                    world.advance(1)
                    take(suite.sample_items(world.state, world.t_s), keep_dt)
                else:
                    if self._rows + n > self._cap:
                        take(self._sample_held(), keep_dt)
                    self._hold(n)
                    # Held rows are sampled when someone would see them: the flight software
                    # (if it reads measurements; else at its last step), the record, the end
                    # of this call; the sensors that read more than the attitude at the
                    # stretch's end (the groups' samples held too where the fast sensors'
                    # rows are).
                    end = now + n
                    if self._defer:
                        take(suite.hold_due(world.state, world.t_s, self._slow), keep_dt)
                    if onboard is not None and end % k_ctl == 0:
                        seen = not self._defer or tick - end < k_ctl
                    else:
                        seen = False
                    if seen or end % k_rec == 0 or end >= tick:
                        take(self._sample_held(), keep_dt)
                    if not self._defer:
                        take(suite.sample_due(world.state, world.t_s, self._slow), keep_dt)
                now += n
            if onboard is not None and now % k_ctl == 0:
                t = world.t_s
                if self.pending:
                    ready, self.pending = _available(self.pending, t)
                    reports = Reports(ready)
                else:  # (on perfect knowledge, most steps: the samples are held)
                    reports = _NO_REPORTS
                # A step where only control runs (on perfect knowledge) gives its three
                # commands as values; the others, or any onboard, the list of Commands.
                controls = onboard.step_controls(t, reports) if lean else None
                if controls is not None:
                    world.apply_controls(*controls)
                else:
                    for c in onboard.step(t, reports):
                        world.apply(c)
            if now % k_rec == 0:
                self.recorder.append(world, onboard)
                if bar is not None:
                    bar.update(k_rec)

    def _quiet_span(self, now: int, tick: int) -> int:
        """How many quiet seconds (awareness.harness.quiet) can run from tick ``now`` (a
        control step just taken) short of ``tick``: 0 when fewer than two."""
        world, fsw = self.world, self.onboard.fsw
        if (
            world.injector is not None
            or self.pending
            or fsw.mode == Mode.TCM
            or fsw.q_target is None
            or fsw.desat_active
            or not world.quiet_now()
        ):
            return 0
        k, k_rec, k_exec = self._k_ctl, self._k_rec, fsw._k_exec
        k_comms, k_orbit = world.k_comms, world.k_orbit
        others = self._quiet.others
        n = 0
        for s in range(QUIET_MAX_SECONDS):
            start = now + s * k
            end = start + k
            if (
                end >= tick  # (the call's last step, and its samples, on the usual path)
                or end % k_rec == 0
                or start % k_comms == 0
                or start % k_orbit == 0
                or (fsw._n + s) % k_exec == 0
                or self._rows + end - now > self._cap
                or any(end % kk == 0 for kk in others)
            ):
                break
            n = s + 1
        return n if n >= 2 else 0

    def _run_quiet(self, n_seconds: int, now: int, keep_dt: float) -> bool:
        """Run ``n_seconds`` quiet seconds from tick ``now`` (awareness.harness.quiet) and
        leave everything as the second-by-second loop would; False when the last second run
        still needs its control step (the full step)."""
        world, st, onboard = self.world, self.world.state, self.onboard
        fsw, q = onboard.fsw, self._quiet
        h, k = self._history, self._k_ctl
        r0 = self._rows
        if r0 == 0:
            self._row0_tick = now + 1
        args = world.fused_args(k, h, r0)
        cmd = args[WS.ARG_CMD].copy()  # the kernel's own, which the control steps update
        args[WS.ARG_CMD] = cmd
        orbit = world.orbit
        slew_state, has_slew, q_target, _, cfg, geom, n_rotors, n_wings, ctl_out = (
            fsw.control_args()
        )  # (no desaturation under way: _quiet_span)
        result = q.result
        quiet_seconds_kernel(
            n_seconds, now, world.clock.t0_s, world.power.age_at_start_s,
            world.disturbances._plates_angle, PLATES_REBUILD_RAD, st.wing_angles_rad,
            *args,
            orbit.t_valid_s, orbit._anchor_r, orbit._anchor_v, orbit._anchor_a, q.r, q.v,
            h.u_sun_b,
            slew_state, has_slew, q_target, cfg, geom, n_rotors, n_wings, ctl_out,
            fsw.mode == Mode.DOWNLINK, fsw.transmit, fsw.half_beam_rad,
            q.snap, q.t_rows, q.ctl_rows, result,
        )  # fmt: skip
        done, applied, stop, stage = (int(x) for x in result[:4])
        if done:  # the World as _step_fused and _after_ticks leave it, and the groups' holds
            last = q.snap[done - 1]
            world.quiet_finish(
                done * k, q.r, q.v, {name: float(last[j]) for name, j in q.scalars}, args
            )
            self._rows = r0 + done * k
            self.sensors._last_due_tick = world.clock.tick
            q.hold_groups(st, now, done)
        if applied:  # the flight software as step_controls and the World as apply_controls
            world.cmd_wheel_torques_nm = cmd
            world.cmd_wing_angle_rad = wing = float(result[4])
            c = q.ctl_rows[applied - 1]
            onboard.controls_taken(
                applied, float(q.t_rows[applied - 1]), wing, cmd.copy(), c[0], c[1], c[2:5].copy()
            )
        if stop == STOP_WORLD:  # that second's refused stage on the World's own path
            args[WS.ARG_AGE] = world.power.age_at_start_s + world.clock.elapsed_s
            world.fused_finish(stage, args, k, h, self._rows)
            h.u_sun_b[self._rows : self._rows + k] = st.u_sun_b
            self._rows += k
            self._take(self.sensors.hold_due(st, world.t_s, self._slow), keep_dt)
            return False
        return stop != STOP_CONTROL

    def _hold(self, n: int) -> None:
        """Advance the world ``n`` ticks, keeping each tick's attitude, body rate and Sun
        direction in the history after the rows already held (the fast sensors sample them
        later in one pass per sensor: :meth:`_sample_held`)."""
        world, h, r = self.world, self._history, self._rows
        if r == 0:
            self._row0_tick = world.clock.tick + 1
        world.advance(n, h, r)
        # Constant over a stretch: the Sun direction is updated at the power step, which a
        # stretch (a divisor of it) can only begin with.
        h.u_sun_b[r : r + n] = world.state.u_sun_b
        self._rows = r + n

    def _sample_held(self) -> list:
        """The samples held: the fast sensors' of the held rows and the groups' (all
        MeasurementBlocks); none held after."""
        r = self._rows
        groups = self.sensors.flush_groups() if self._defer else []
        if r == 0:
            return groups
        h, t0 = self._history, self._row0_tick
        self._rows = 0
        return groups + self.sensors.history_items(
            self.world.state,
            h.q_i_b,
            h.omega_b,
            self.world.clock.t0_s,
            range(t0, t0 + r),
            self._fast,
            u_sun_rows=h.u_sun_b,
        )

    def _take(self, samples, keep_dt: float) -> None:
        """Count the samples, keep those the measurement record keeps, and queue them for the
        flight software."""
        counts, meas, last_kept = self._counts_single, self.measurements, self._last_kept
        blocks = self._block_counts
        for x in samples:
            if type(x) is MeasurementBlock:
                ids = x.sensor_ids
                if ids and ids[0] == ids[-1] and ids.count(ids[0]) == len(ids):  # one sensor's
                    counts[ids[0]] = counts.get(ids[0], 0) + len(ids)
                elif ids:  # a group's: counted by its sensors' tuple (see counts), for the
                    # few layouts there are; dropouts make many more: those counted at once
                    if type(ids) is not tuple:
                        ids = tuple(ids)
                    n = blocks.get(ids)
                    if n is not None:
                        blocks[ids] = n + 1
                    elif len(blocks) < 64:
                        blocks[ids] = 1
                    else:
                        for sid in ids:
                            counts[sid] = counts.get(sid, 0) + 1
                if meas is not None:
                    self._keep(x, meas, keep_dt)
            else:
                sid = x.sensor_id
                counts[sid] = counts.get(sid, 0) + 1
                if meas is not None and x.t_s - last_kept.get(sid, -math.inf) >= keep_dt:
                    meas.append(x)
                    last_kept[sid] = x.t_s
        if self.onboard is not None and samples:
            self.pending += samples

    @property
    def counts(self) -> dict[str, int]:
        """Samples taken so far by sensor, in name order."""
        counts = dict(self._counts_single)
        for ids, n in self._block_counts.items():
            for sid in ids:
                counts[sid] = counts.get(sid, 0) + n
        return dict(sorted(counts.items()))

    def _keep(self, block: MeasurementBlock, meas: MeasurementRecorder, keep_dt: float) -> None:
        """The rows of ``block`` the measurement record keeps (one a ``steps.record_s``)."""
        last_kept = self._last_kept
        for j, (sid, t) in enumerate(zip(block.sensor_ids, block.t_s.tolist(), strict=True)):
            if t - last_kept.get(sid, -math.inf) >= keep_dt:
                meas.append(block[j])
                last_kept[sid] = t

    def fork(self, faults: Sequence[FaultSpec] = ()) -> Run:
        """A copy of the run as it stands, to go on independently (copy.deepcopy of every
        object). ``faults``: FaultSpecs for the copy alone, allowed when the run has none yet
        and each onset is still to come (run a nominal to the onset once, then branch)."""
        source = getattr(getattr(self.onboard, "fsw", None), "knowledge", None)
        if not getattr(source, "forkable", True):
            raise ValueError(
                "fork: this run's onboard awareness holds a gtsam smoother, which cannot be "
                "copied; fork a run with [awareness] enabled = false (the estimators alone)"
            )
        twin = copy.deepcopy(self)
        if faults:
            if twin.injector is not None:
                raise FaultSpecError("fork(faults=...): the run already has faults")
            now = twin.world.elapsed_s
            for s in faults:
                if s.onset_s < now:
                    raise FaultSpecError(
                        f"fault {s.fault_id!r}: onset {s.onset_s:g} s is before the fork "
                        f"({now:g} s)"
                    )
            twin.injector = FaultInjector(faults, twin.world.components, t0_s=twin.world.t0_s)
            twin.world.attach_faults(twin.injector)
            twin.specs = tuple(faults)
        return twin

    def record(self, duration_s: float, wall_s: float = 0.0, stop: BaseException | None = None):
        """The RunRecord of what was computed (``complete`` unless ``stop``)."""
        world, onboard = self.world, self.onboard
        suite = self.sensors
        if suite is not None and (self._rows or suite.holding()):  # stopped with samples held
            try:
                keep_dt = self.scenario.steps.record_s - 0.5 * world.clock.dt_s
                self._take(self._sample_held(), keep_dt)
            except Exception:  # what the record holds already is not to be lost to this
                self._rows = 0
        reason = ""
        if isinstance(stop, KeyboardInterrupt):
            reason = f"interrupted (Ctrl-C) at {world.elapsed_s:g} s of {duration_s:g} s"
        elif stop is not None:
            reason = (
                f"stopped by an error at {world.elapsed_s:g} s of {duration_s:g} s: "
                f"{type(stop).__name__}: {stop}"
            )
        rec, meas = self.recorder, self.measurements
        return RunRecord(
            scenario=self.scenario,
            seed_entropy=self.seeds.sequence.entropy,
            seed_spawn_key=tuple(int(k) for k in self.seeds.sequence.spawn_key),
            knowledge=self.knowledge_label,
            t0_s=world.t0_s,
            requested_s=duration_s,
            table=rec.table(),
            units=rec.units(),
            docs=rec.docs(),
            fault_specs=self.specs,
            fault_log=tuple(self.injector.log) if self.injector is not None else (),
            modes=tuple(onboard.mode_records()) if onboard is not None else (),
            measurements=meas.log() if meas is not None else None,
            measurement_counts=self.counts,
            innovations=onboard.innovation_log() if onboard is not None else None,
            awareness=onboard.awareness_record() if onboard is not None else None,
            onboard_summary=onboard.summary() if onboard is not None else {},
            complete=stop is None,
            reason=reason,
            wall_s=wall_s,
            platform=platform_info(),
        )


_NO_REPORTS = Reports(())

#: The most quiet seconds in one call (an executive step comes every 10 s by default).
QUIET_MAX_SECONDS = 16


class _QuietScratch:
    """What a run's quiet seconds (awareness.harness.quiet) need besides the run's objects:
    the kernel's scratch, where each group field lies in its per-second rows, and the periods
    [ticks] of the sensors that are not groups (a quiet second has none due)."""

    def __init__(self, run: Run, layout: dict) -> None:
        width = layout[""][1]
        self.layout = layout
        self.snap = np.empty((QUIET_MAX_SECONDS, width))
        self.t_rows = np.empty(QUIET_MAX_SECONDS)
        self.ctl_rows = np.empty((QUIET_MAX_SECONDS, 5))
        self.result = np.empty(5)
        self.r, self.v = np.empty((3, 3)), np.empty((3, 3))
        self.scalars = [(name, layout[name][0]) for name in SNAP_SCALARS]
        self.groups = [(kk, x) for kk, x in run._slow if isinstance(x, ScalarGroup)]
        self.others = [kk for kk, x in run._slow if not isinstance(x, ScalarGroup)]
        self.k = run._k_ctl

    @classmethod
    def for_run(cls, run: Run) -> _QuietScratch | None:
        """The scratch, or None where quiet seconds do not apply to ``run``: not on perfect
        knowledge, a World that the fused second does not take (sim.world), control and power
        steps not one per stride, a group reading what a quiet second changes but does not
        record (awareness.harness.quiet.SNAP_*)."""
        world, onboard = run.world, run.onboard
        if (
            onboard is None
            or not getattr(onboard, "controls_only", False)
            or not onboard.fsw.compiled
            or not run._defer
            or world._fused_cells is None
            or not run._k_ctl == run._stride == world.k_power
        ):
            return None
        layout = snap_layout(world.state)
        for _, x in run._slow:
            if isinstance(x, ScalarGroup):
                fields = x._field_names if x.kind == "element" else ["u_sun_b", "irradiance_w_m2"]
                if any(f in QUIET_UNRECORDED for f in fields if f not in layout):
                    return None
        return cls(run, layout)

    def hold_groups(self, state, now: int, done: int) -> None:
        """Each group's samples due at the ends of the ``done`` seconds from tick ``now``."""
        k = self.k
        for kk, g in self.groups:
            rows = [s for s in range(done) if (now + (s + 1) * k) % kk == 0]
            if rows:
                g.hold_rows(state, self.t_rows[rows], _RowsOf(self.layout, self.snap[rows], state))


class _RowsOf:
    """A field's value at each quiet second held: its recorded rows (SNAP_*), or the state's
    value (which a quiet second leaves as it is) repeated."""

    def __init__(self, layout: dict, snap: np.ndarray, state) -> None:
        self.layout, self.snap, self.state = layout, snap, state

    def __call__(self, f: str) -> np.ndarray:
        span = self.layout.get(f)
        if span is not None:
            return self.snap[:, span[0] : span[1]]
        x = np.atleast_1d(getattr(self.state, f))
        return np.broadcast_to(x, (len(self.snap), x.size))


def _available(pending: list, t_s: float) -> tuple[list, list]:
    """The reports of ``pending`` (Measurements and MeasurementBlocks) available at ``t_s``,
    and the rest (a block straddling ``t_s`` is split)."""
    ready, later = [], []
    for x in pending:
        if type(x) is MeasurementBlock:
            if not len(x):
                continue
            first, last = x.avail_span()
            if last <= t_s:
                ready.append(x)
            elif first > t_s:
                later.append(x)
            else:
                for m in x:
                    (ready if m.t_avail_s <= t_s else later).append(m)
        elif x.t_avail_s <= t_s:
            ready.append(x)
        else:
            later.append(x)
    return ready, later


def _seeds(scenario: Scenario, seed: int | np.random.SeedSequence | None) -> RunSeeds:
    if seed is None:
        seed = scenario.run.seed
    try:
        return RunSeeds(seed)
    except ValueError as exc:
        raise ScenarioError(f"seed: {exc}") from None


def build(
    scenario: Scenario,
    faults: Sequence[FaultSpec] = (),
    with_sensors: bool = True,
    *,
    seed: int | np.random.SeedSequence | None = None,
    knowledge: str | Callable | None = None,
    duration_s: float | None = None,
    allow_late_faults: bool = False,
) -> Run:
    """World, sensor suite, fault injector and onboard software of a run, all validated before
    any step.

    ``faults``: FaultSpecs on top of the scenario's own ``[[faults]]``. A bad fault (unknown
    target, a sensor fault without sensors, out-of-range magnitude) raises FaultSpecError here.
    ``knowledge``: ``"estimated"`` (the flight software on its own filters, with the
    awareness of awareness.onboard.aware when the scenario's ``[awareness] enabled``, the
    default; awareness.onboard.estimation.knowledge.estimated_knowledge alone otherwise),
    ``"perfect"`` (on a labelled
    copy of the truth), ``factory(design, config, initial) -> KnowledgeSource`` (the design
    record, the awareness.onboard.knowledge.OnboardConfig and the uplinked initial knowledge:
    nothing else of the scenario) or None
    (no flight software).
    With ``duration_s``, a fault due at or after the end is an error (a warning with
    ``allow_late_faults``).
    """
    seeds = _seeds(scenario, seed)
    design = design_of(scenario)
    world = World(scenario, design, _true_ephemeris(scenario, design, seeds))
    suite = None
    if with_sensors:
        suite = SensorSuite(
            sensors_config(scenario), seeds, scenario.steps.attitude_s, t0_s=world.t0_s
        )
        world.components.update(suite.components)
    specs = (*faults_from_tables(scenario.faults, "faults"), *faults)
    injector = None
    if specs:
        if not with_sensors:
            sensors = set(_sensor_names(scenario))
            for s in specs:
                if s.target in sensors:
                    raise FaultSpecError(
                        f"fault {s.fault_id!r}: target {s.target!r} is a sensor, and this run "
                        "has no sensors (--truth-only)"
                    )
        if duration_s is not None:
            _check_late(specs, duration_s, allow_late_faults)
        injector = FaultInjector(specs, world.components, t0_s=world.t0_s)
        world.attach_faults(injector)
    onboard, label = None, "none (no flight software)"
    if knowledge is not None:
        from awareness.harness.closed_loop import ClosedLoopOnboard

        if knowledge == ESTIMATED:
            if scenario.awareness.enabled:
                from awareness.onboard.aware import aware_knowledge as knowledge
            else:
                from awareness.onboard.estimation.knowledge import estimated_knowledge

                knowledge = estimated_knowledge
        elif isinstance(knowledge, str) and knowledge != PERFECT:
            raise ScenarioError(
                f"knowledge: must be {ESTIMATED!r}, {PERFECT!r}, None or a factory, got "
                f"{knowledge!r}"
            )
        from awareness.onboard.estimation.core import EstimatorInputError

        try:
            onboard = ClosedLoopOnboard(world, None if knowledge == PERFECT else knowledge, seeds)
        except EstimatorInputError as exc:  # a figure of [estimation] or the design it cannot use
            msg = str(exc)
            raise ScenarioError(
                msg if msg.startswith("awareness.") else f"estimation: {msg}"
            ) from None
        label = onboard.knowledge_label
    return Run(scenario, world, suite, injector, onboard, seeds, tuple(specs), label)


def _true_ephemeris(scenario: Scenario, design, seeds: RunSeeds):
    """The run's true ephemerides: the small body's state at the start departs from the design's
    elements by an error of ``small_body.ephemeris_sigma_*`` per axis, drawn from the run's
    "small_body_ephemeris" generator (None: no dispersion)."""
    sb = scenario.small_body
    if sb.ephemeris_sigma_m == 0.0 and sb.ephemeris_sigma_m_s == 0.0:
        return None
    rng = seeds.generator("small_body_ephemeris")
    dr = sb.ephemeris_sigma_m * rng.standard_normal(3)
    dv = sb.ephemeris_sigma_m_s * rng.standard_normal(3)
    t0 = jd_to_s(scenario.run.epoch_jd_tdb)
    return dispersed_ephemeris(design.ephemeris, t0, dr, dv, GM_SUN_M3_S2)


def _sensor_names(scenario: Scenario) -> list[str]:
    from sim.sensors import sensor_names

    return sensor_names(sensors_config(scenario))


def _check_late(specs: Sequence[FaultSpec], duration_s: float, allow: bool) -> None:
    for s in specs:
        if s.onset_s > duration_s:
            msg = (
                f"fault {s.fault_id!r}: onset {s.onset_s:g} s is after the end of the run "
                f"({duration_s:g} s); it would never act"
            )
            if not allow:
                raise FaultSpecError(msg + " (allow it with --allow-late-faults)")
            warnings.warn(msg, stacklevel=3)


def record_bytes(scenario: Scenario, duration_s: float, n_columns: int) -> int:
    """Memory the record of a run needs [bytes] (float64 table)."""
    rows = int(duration_s // scenario.steps.record_s) + 2
    return rows * n_columns * 8


def simulate(
    scenario: Scenario,
    faults: Sequence[FaultSpec] = (),
    seed: int | np.random.SeedSequence | None = None,
    knowledge: str | Callable | None = ESTIMATED,
    *,
    duration_s: float | None = None,
    with_sensors: bool = True,
    record_measurements: bool = False,
    allow_late_faults: bool = False,
    progress: bool = False,
    max_record_bytes: int = MAX_RECORD_BYTES,
    on_ready: Callable[[], None] | None = None,
) -> RunRecord:
    """Run ``scenario`` with ``faults`` and return its record (no files written).

    ``seed``: an int or a SeedSequence (a campaign spawns one per run); None takes the
    scenario's ``run.seed``. ``knowledge``: see :func:`build` (None with ``with_sensors=False``
    is the truth alone). ``duration_s``: instead of the scenario's ``run.duration_s``.
    ``record_measurements``: keep the measurements too (sensors faster than
    ``steps.record_s`` decimated to it). ``on_ready``: called once every input has been checked
    and the run built, before its first step (the CLI warms the kernel cache up there, so that
    a bad input is refused at once, also on a machine's first run).

    A bad input raises ScenarioError or FaultSpecError naming the field, before any step. If
    the run stops early, the record of what was computed (``complete=False``, ``reason``) is
    carried by the exception: RunInterrupted (Ctrl-C, a KeyboardInterrupt) or RunStopped (any
    other exception, chained as its cause).
    """
    duration = scenario.run.duration_s if duration_s is None else float(duration_s)
    if not (math.isfinite(duration) and duration > 0.0):
        raise ScenarioError(f"run.duration_s: must be a finite duration > 0, got {duration!r}")
    run = build(
        scenario,
        faults,
        with_sensors,
        seed=seed,
        knowledge=knowledge,
        duration_s=duration,
        allow_late_faults=allow_late_faults,
    )
    world = run.world
    columns = run.columns()
    width = sum(c.width for c in columns)
    need = record_bytes(scenario, duration, width)
    if need > max_record_bytes:
        most_s = (max_record_bytes // (8 * width) - 2) * scenario.steps.record_s
        raise ScenarioError(
            f"run.duration_s: {duration:g} s needs a {need / 2**30:.1f} GiB record at "
            f"steps.record_s = {scenario.steps.record_s:g} s; at most {most_s / 86400:.0f} d "
            f"fit in {max_record_bytes / 2**30:.1f} GiB (shorten the run or raise steps.record_s)"
        )
    if on_ready is not None:
        on_ready()
    n_ticks = round(duration / world.clock.dt_s)
    bar = _progress(n_ticks, progress)
    t0 = time.perf_counter()
    stop: BaseException | None = None
    try:
        run.start(duration, record_measurements, columns)
        run.advance_to(n_ticks, bar)
    except BaseException as exc:  # nothing computed is lost: the record so far goes with it
        stop = exc
    finally:
        wall = time.perf_counter() - t0
        if bar is not None:
            bar.close()
    if run.recorder is None:  # stopped before the first row
        raise stop  # type: ignore[misc]
    record = run.record(duration, wall, stop)
    if isinstance(stop, KeyboardInterrupt):
        raise RunInterrupted(record) from stop
    if stop is not None:
        raise RunStopped(record, record.reason) from stop
    return record


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="tick", unit_scale=True, desc="simulating", mininterval=0.5)


def run_scenario(
    scenario: Scenario,
    duration_s: float | None = None,
    out_dir=None,
    progress: bool = False,
    faults: Sequence[FaultSpec] = (),
    knowledge: str | Callable | None = ESTIMATED,
    with_sensors: bool = True,
    **kwargs: Any,
) -> RunRecord:
    """:func:`simulate`, and with ``out_dir`` its run directory written
    (awareness.harness.rundir.write_run_dir, which refuses a non-empty directory unless
    ``overwrite=True`` is passed)."""
    from awareness.harness.rundir import check_out_dir, write_run_dir

    overwrite = kwargs.pop("overwrite", False)
    if out_dir is not None:
        check_out_dir(out_dir, overwrite)  # before simulating, not after
    try:
        record = simulate(
            scenario,
            faults,
            knowledge=knowledge,
            duration_s=duration_s,
            with_sensors=with_sensors,
            progress=progress,
            **kwargs,
        )
    except (RunStopped, RunInterrupted) as stop:
        if out_dir is not None:
            write_run_dir(stop.record, out_dir, overwrite=overwrite)
        raise
    if out_dir is not None:
        write_run_dir(record, out_dir, overwrite=overwrite)
    return record


__all__ = [
    "MAX_RECORD_BYTES",
    "Run",
    "RunInterrupted",
    "RunStopped",
    "build",
    "record_bytes",
    "run_scenario",
    "simulate",
]
