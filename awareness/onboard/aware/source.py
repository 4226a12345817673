"""The aware knowledge source: the estimators, the fusion graph, the detectors, isolation and
the executive's response, behind the knowledge seam.

:class:`AwareKnowledge` is a KnowledgeSource (awareness.onboard.knowledge) built from the design
record, the operators' ``[estimation]`` and ``[awareness]`` figures and the ground's uplinked
initial knowledge, like the estimators it wraps; it never sees the truth. Once per control step,
``update(t_s, measurements, last_commands)``:

1. the estimators (awareness.onboard.estimation.knowledge.EstimatedKnowledge) update and give
   the Knowledge the flight software flies on, with their innovation records;
2. the commands of the last step say which transients are expected (:class:`Transients`);
3. every innovation record feeds its stream's detectors (awareness.onboard.aware.monitor);
4. the raw samples feed the fusion graph (awareness.onboard.fusion: attitude, gyro bias, the
   star tracker's alignment, each array's health) and the wheel checks
   (awareness.onboard.aware.wheels); at each of the graph's keyframes its fault parameters are
   tested against nominal: the alignment against zero, each array's health against its value
   :data:`HEALTH_WINDOW_S` before; the attitude filter's gyro bias against its value
   :data:`BIAS_WINDOW_S` before; the link's learned C/N0 offset against zero;
5. the checks no filter needs: a sensor gone silent (the estimators' health), a star tracker
   reporting invalid while the Sun is out of its exclusion cone;
6. every alarm becomes a symptom; the isolation (awareness.onboard.aware.isolation) ranks the
   hypotheses once the episode's first symptom is :data:`CONFIRM_S` old, and each new best
   explanation is a :class:`~awareness.onboard.aware.isolation.Diagnosis`;
7. the response (``[awareness] respond``): a sensor diagnosed faulty is excluded from the
   filters and the graph (a star tracker: the attitude then flies on gyro, sun sensors and
   arrays); a failed wheel is marked ``"failed"`` (the flight software drops it from the
   allocation); an array, a battery, the transmitter marked ``"degraded"`` (the downlink rate
   already follows the learned C/N0 offset); a failed gyro axis, which nothing onboard can fly
   around, marks awareness ``"lost"`` (the executive goes to safe mode). Each action is an
   :class:`Action` with its reason.

The Knowledge returned is the estimators', with ``health`` carrying these marks.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from awareness.onboard.aware.isolation import Diagnosis, Isolator, Symptom, hypotheses
from awareness.onboard.aware.monitor import Alarm, Monitor, Stream
from awareness.onboard.aware.wheels import WheelCheck
from awareness.onboard.estimation.core import EstimatorInputError
from awareness.onboard.estimation.link import CN0_OFFSET_PSD_DB2_S
from awareness.onboard.knowledge import InitialKnowledge, Knowledge, OnboardConfig
from sim.models import quaternion as Q
from sim.models.attitude import gimbal_slew_kernel
from sim.models.design import WING_GIMBAL_RATE_RAD_S
from sim.models.interfaces import Command, MeasurementBlock
from sim.models.power import solar_irradiance_w_m2_at

#: After an episode's first symptom, isolation waits this long [s] for the rest of the
#: signature (a gyro bias jump shows in the tracker's innovations before the bias estimate
#: has moved) before it names a component.
CONFIRM_S = 60.0
#: The array current predicted at unit health is the LF power (eq:power-solar-lf) over this
#: voltage [V]: a cell's current at its maximum-power point is nearly proportional to the
#: irradiance on it (the temperature moves its voltage), so that the health, measured over
#: predicted current, stays within a few per cent through the run (the power ratio, which
#: carries the temperature, does not: 0.84-1.07 on the default run); the constant's own
#: error is the health's offset from 1, within its prior.
ARRAY_NOMINAL_V = 28.0
#: ... and that proportionality holds to about this fraction [1-sigma] across incidence angles
#: (measured on the default run: the current over irradiance times cosine spans -8 % to +3 %
#: of its median; the low-incidence fall-off of a cell's fill factor): the model's error,
#: added to the telemetry's noise, so that the arrays do not pull the attitude.
ARRAY_MODEL_REL_SIGMA = 0.10
#: The star tracker's alignment as the ground last calibrated it [rad, 1-sigma per axis]: 36
#: arcsec (assumed: an in-flight calibration against the stars and the Sun of a 10 arcsec
#: tracker). The graph estimates the alignment from here; its attitude carries what is left
#: of this uncertainty about the Sun line, which nothing but the tracker sees.
ALIGNMENT_PRIOR_RAD = math.radians(0.01)
#: ... and how fast it may drift [rad/sqrt(s)]: 3e-6 (0.01 deg in 10 h, a thermal drift; a
#: step in the tracker's frame is caught by the attitude filter's innovations, not here):
#: a faster walk lets the estimated alignment, and with it the fused attitude, wander by the
#: Sun sensors' noise (measured: 3e-5 rad/sqrt(s) gave 0.4-0.7 mrad rms against the attitude
#: filter's 0.1-0.2 mrad on the default run).
ALIGNMENT_WALK_RAD_SQRT_S = 3e-6
#: The alignment is tested once the graph has had this long [s] to tell it from the initial
#: attitude error (both enter the tracker's reading alike until the Sun-line sensors and the
#: arrays have seen the attitude move).
ALIGNMENT_WARMUP_S = 600.0
#: The tracker innovations' slope is a ramp beyond this chi-square (3 dof; p about 1e-6).
RAMP_CHI2 = 30.0
#: The wings slew (an expected transient of the arrays) while their angle is this far [rad]
#: from the command.
WING_SLEWING_RAD = math.radians(0.5)
#: A control step's gyro samples go to the graph as one mean rate when they span at most this
#: long [s] (_add_gyro).
GYRO_MEAN_SPAN_S = 1.5
#: After a diagnosis, the alarms it explains are its after-effects for this long [s] (a
#: filter re-learning a reopened bias, a component's streams settling after it is excluded).
SETTLE_S = 900.0
#: The health test compares each array's health with its value this long before [s].
HEALTH_WINDOW_S = 600.0
#: A tracker fault diagnosed this long [s] after a gyro bias jump is the gyro's (_escalate).
ESCALATE_AFTER_BIAS_S = 3600.0
#: The link test compares the learned C/N0 offset with its value at least this long before [s]
#: (the offset itself is not tested against zero: the link's figures are uncertain by 0.69 dB,
#: so each run's link sits somewhere in that spread, learned, and only a change is a fault).
LINK_WINDOW_S = 600.0
#: The gyro-bias test compares the bias estimate with its value this long before [s].
BIAS_WINDOW_S = 300.0
#: A star tracker invalid this many samples in a row with the Sun out of its cone: lost track.
INVALID_IN_A_ROW = 30
#: The 1-sigma added to the attitude filter's gyro bias [rad/s] and attitude [rad] on a
#: diagnosed bias jump: three times the largest jump isolated here (1e-4 rad/s), and the
#: attitude error such a jump builds over the minute isolation takes (6e-3 rad).
BIAS_REOPEN_RAD_S = 3e-4
ATTITUDE_REOPEN_RAD = 1e-2
#: Commanded wheel torque above this fraction of the limit: a slew (an expected transient).
SLEW_TORQUE_FRACTION = 0.2

_DONE = ("excluded", "failed")  # a component so marked: its alarms are not diagnosed again
#: [s] the fusion graph's keyframe period here (the detectors' rate on its streams)
KEYFRAME_S = 20.0

#: The ``[awareness]`` defaults for an OnboardConfig without the table: sim.scenario's
#: AwarenessSection (which the onboard software may not import), pinned to it by
#: tests/test_awareness_parts.py.
_DEFAULTS = {"enabled": True, "false_alarm_rate_per_h": 0.01, "transient_s": 120.0, "respond": True}


def _setting(config, name: str):
    return _DEFAULTS[name] if config is None else getattr(config, name)


@dataclass(frozen=True)
class Action:
    """One response of the executive to a diagnosis."""

    t_s: float
    action: str  # "exclude", "reconfigure", "mark_failed", "mark_degraded", "safe_mode"
    component: str
    reason: str

    def as_dict(self) -> dict:
        return {"t_s": self.t_s, "action": self.action, "component": self.component,
                "reason": self.reason}  # fmt: skip


class PastValue:
    """A fault parameter's recent estimates, for the change tests (health, gyro bias, link
    offset): :meth:`push` keeps ``(t, value, covariance)`` and returns the newest one more
    than ``window_s`` older than ``t`` (the reference), or None while there is none."""

    def __init__(self, window_s: float) -> None:
        self.window_s = float(window_s)
        self._hist: deque = deque()

    @property
    def last(self):
        """The newest value pushed (None when empty)."""
        return self._hist[-1][1] if self._hist else None

    def clear(self) -> None:
        self._hist.clear()

    def push(self, t: float, value, cov):
        h = self._hist
        h.append((t, value, cov))
        while len(h) > 1 and t - h[1][0] > self.window_s:
            h.popleft()
        return h[0] if t - h[0][0] > self.window_s else None


class Transients:
    """Which expected transients the commands have started (module docstring, step 2), by
    category, each until ``transient_s`` after its last cause: ``"slew"`` (a step whose wheel
    torque exceeded :data:`SLEW_TORQUE_FRACTION` of the limit), ``"burn"`` (the SEP throttle
    changed), ``"power"`` (loads or instruments switched: a mode change), ``"link"`` (the
    transmitter switched or the downlink rate changed: downlink start and stop)."""

    CATEGORY: ClassVar[dict[str, str]] = {"sep": "burn", "transmitter": "link", "link_rate": "link"}

    def __init__(self, transient_s: float, max_wheel_torque_nm: float) -> None:
        self.transient_s = float(transient_s)
        self._slew_torque = SLEW_TORQUE_FRACTION * float(max_wheel_torque_nm)
        self._last: dict[str, object] = {}
        self.until_s: dict[str, float] = dict.fromkeys(("slew", "burn", "power", "link"), -math.inf)
        self.reasons: deque[tuple[float, str]] = deque(maxlen=256)

    def commands(self, t_s: float, cmds) -> None:
        for c in cmds:
            target = c.target
            if target == "wheels":
                if max(abs(float(x)) for x in c.value) > self._slew_torque:
                    self._mark(t_s, "slew", "slew")
                continue
            if target in ("wings", "thrusters"):
                continue
            value = c.value
            key = value.get("throttle") if isinstance(value, dict) else value
            try:
                key = float(key)
            except (TypeError, ValueError):
                key = str(key)
            if target in self._last and self._last[target] != key:
                self._mark(t_s, self.CATEGORY.get(target, "power"), target)
            self._last[target] = key

    def _mark(self, t_s: float, category: str, why: str) -> None:
        self.until_s[category] = t_s + self.transient_s
        self.reasons.append((t_s, why))

    def active(self, t_s: float, categories: tuple[str, ...]) -> bool:
        """Whether a transient of one of ``categories`` is under way at ``t_s``."""
        until = self.until_s
        return any(t_s < until[c] for c in categories)


#: The transients that blank each stream (by its name's prefix): what the commands make a
#: stream do that is not a fault. Attitude streams, the alignment, the gyro bias and the
#: wheels are never blanked: their filters and checks model slews and commanded torques.
BLANKED_BY: dict[str, tuple[str, ...]] = {
    "innovation:radiometric": ("burn",),
    "innovation:nav_camera": ("burn",),
    "innovation:battery_voltage": ("power", "link", "burn"),
    "innovation:downlink_cn0": ("link", "slew"),
    "link_offset": ("link", "slew"),
    "health:": ("slew", "power", "burn"),
}


def blanked_by(stream: str) -> tuple[str, ...]:
    for prefix, cats in BLANKED_BY.items():
        if stream.startswith(prefix):
            return cats
    return ()


class AwareKnowledge:
    """The flight software's knowledge with awareness (module docstring)."""

    reads_measurements = True
    #: a gtsam smoother cannot be deep-copied (awareness.harness.runner.Run.fork refuses)
    forkable = False

    def __init__(self, estimated, design, config: OnboardConfig, initial: InitialKnowledge):
        from awareness.onboard.fusion import FusionConfig, FusionGraph

        self.estimated = estimated
        self.design = design
        aw = config.awareness
        self.respond = bool(_setting(aw, "respond"))
        self.label = f"{estimated.label} + awareness (gtsam fusion graph, detectors)"
        ns = design.sensors
        self.transients = Transients(_setting(aw, "transient_s"), design.wheels.max_torque_nm)
        self._arrays = design.arrays
        self._array_names = tuple(design.arrays.names)
        n_arr = len(self._array_names)
        self.graph = FusionGraph(
            FusionConfig(
                n_arrays=n_arr,
                gyro_sigma_v_rad_sqrt_s=ns.gyro.sigma_v_rad_sqrt_s,
                gyro_sigma_u_rad_s1p5=ns.gyro.sigma_u_rad_s1p5,
                health_prior_sigma=0.3,
                alignment_prior_sigma_rad=ALIGNMENT_PRIOR_RAD,
                alignment_walk_rad_sqrt_s=ALIGNMENT_WALK_RAD_SQRT_S,
                tracker_max_samples=10,  # the keyframe's last ten tracker samples (1 Hz)
                # 20 s keyframes (the graph's default 10 s): the smoother's share of a
                # simulated second 206 -> 117 us, the fused attitude's rms per body axis
                # (96, 215, 87) -> (97, 243, 94) urad fault-free, 1.92 -> 1.45 mrad rms
                # across the Sun line in the hour after the tracker is excluded
                # (benchmarks/fusion_accuracy.py --hours 2 --exclude-at 1, seed 6100). The
                # parameter epochs stay at 60 s; the window holds two keyframes, as at 10 s.
                keyframe_s=KEYFRAME_S,
                parameter_keyframes=3,
                lag_s=1.5 * KEYFRAME_S,
            ),
            float(initial.t_s),
            np.asarray(initial.q_i_b, dtype=float),
            float(initial.attitude_sigma_rad),
            np.zeros(3),
            max(10.0 * ns.gyro.initial_bias_sigma_rad_s, 1e-6),
        )
        self._keyframe_s = self.graph.config.keyframe_s
        self._health_walk = self.graph.config.health_walk_per_sqrt_s
        self._trackers = {m.name: m for m in design.star_trackers if m.enabled}
        self._sun_normals = {f"sun_sensor_{k}": np.array(v, float)
                             for k, v in design.sun_sensor_normals_b.items()}  # fmt: skip
        self._sun_sigma = ns.sun_sensors.sigma_output
        self._sun_fov = math.radians(ns.sun_sensors.fov_half_angle_deg)
        self._cos_excl = {
            name: math.cos(math.radians(getattr(ns, name).exclusion_half_angle_deg))
            for name in self._trackers
        }
        self._array_sigma_a = ns.array_current.sigma
        self._next_use: dict[str, float] = {}  # sensor -> the time its next sample is used
        self._t_gyro_last: float | None = None  # the last gyro sample handed to the graph
        self._blank_cats: dict[str, tuple[str, ...]] = {}
        self._plans: dict[tuple, list] = {}  # a block's sensor ids -> the rows _scan reads
        self._kinds: dict[str, str | None] = {}
        self._wing_angle = 0.0  # the wings' angle as the drive moves them to the command
        self._wing_cmd = 0.0
        self._t_wing = float(initial.t_s)
        wd = design.wheels
        sigma_tach = ns.wheel_tach.sigma_rpm * 2.0 * math.pi / 60.0
        self._wheel_names = tuple(f"wheel_{j + 1}" for j in range(len(wd.axes_b)))
        self.wheels = [
            WheelCheck(
                float(wd.inertia_kg_m2[j]),
                wd.max_torque_nm,
                wd.viscous_friction_nm_s,
                sigma_tach,
                wd.max_speed_rad_s,
            )
            for j in range(len(wd.axes_b))
        ]
        rate = _setting(aw, "false_alarm_rate_per_h")
        try:
            self.monitor = Monitor(self._streams(design, config.estimation), rate)
        except ValueError as exc:  # a rate the slowest stream cannot share
            raise EstimatorInputError(
                f"awareness.false_alarm_rate_per_h: {rate!r}: {exc}"
            ) from None
        batteries = tuple(f"battery_{k + 1}" for k in range(design.battery_count))
        sensors = (*self._trackers, *self._sun_normals, "radiometric", "nav_camera")
        self.isolator = Isolator(
            hypotheses(self._array_names, batteries, self._wheel_names, sensors)
        )
        self._health_past = [PastValue(HEALTH_WINDOW_S) for _ in range(n_arr)]
        self._bias_past = PastValue(BIAS_WINDOW_S)
        self._link_past = PastValue(LINK_WINDOW_S)
        self._invalid_run: dict[str, int] = {}
        #: (t, innovation, gated) of the trackers' recent updates (_tracker_shape)
        self._tracker_recent: deque[tuple[float, np.ndarray, bool]] = deque(maxlen=128)
        self._silent_seen: set[str] = set()
        self._episode_s: float | None = None
        self.diagnoses: list[Diagnosis] = []
        self.actions: list[Action] = []
        self._status: dict[str, str] = {}  # component -> health mark of the response
        self._last_diag: tuple[str, str] | None = None
        self._settling: list[tuple[float, str, str]] = []  # (until, component, class)
        #: the alarms kept (what alarms.parquet holds); an after-effect of a diagnosis (a failed
        #: wheel alarms every second) is counted by test in ``explained_alarms`` instead
        self.alarms: list[Alarm] = []
        self.explained_alarms: dict[str, int] = {}
        self._next_periodic = -math.inf
        self._t0 = float(initial.t_s)
        #: the alignment's nominal value and its covariance (zero; re-taken after a gyro bias
        #: jump has settled: the alignment keeps part of the drift the jump caused before it
        #: was isolated), and when to re-take it
        self._align_ref: tuple[np.ndarray, np.ndarray] = (np.zeros(3), np.zeros((3, 3)))
        self._align_rebase_s: float | None = None

    def __getattr__(self, name: str):
        """The estimators' own attributes (``attitude``, ``orbit``, ``battery``, ``link``,
        ``counts``, ...) read through: the aware source is the estimators plus awareness."""
        if name == "estimated":  # (not yet set: during construction or unpickling)
            raise AttributeError(name)
        return getattr(self.estimated, name)

    # --- the streams and their tests ------------------------------------------------------

    def _streams(self, design, estimation) -> list[Stream]:
        ns = design.sensors
        st_period = min(getattr(ns, n).period_s for n in self._trackers)
        st_rate = 3600.0 / max(estimation.star_tracker_update_s, st_period)
        sun_rate = 3600.0 / max(estimation.sun_sensor_update_s, ns.sun_sensors.period_s)
        kf_rate = 3600.0 / self._keyframe_s
        out = [Stream(f"innovation:{n}", n, "innovation", 3, st_rate) for n in self._trackers]
        out += [Stream(f"innovation:{n}", n, "innovation", 1, sun_rate) for n in self._sun_normals]
        out += [
            Stream("innovation:radiometric", "radiometric", "innovation", 2,
                   3600.0 / ns.radiometric.period_s),
            Stream("innovation:nav_camera", "nav_camera", "innovation", 2,
                   3600.0 / ns.nav_camera.period_s),
            Stream("innovation:downlink_cn0", "transmitter", "innovation", 1,
                   3600.0 / ns.downlink_cn0.period_s),
        ]  # fmt: skip
        v_rate = 3600.0 / ns.battery_voltage.period_s
        out += [
            Stream(
                f"innovation:battery_voltage_{k + 1}", f"battery_{k + 1}", "innovation", 1, v_rate
            )
            for k in range(design.battery_count)
        ]
        out.append(Stream("alignment", "star_tracker_1", "parameter", 3, kf_rate))
        out += [Stream(f"health:{a}", a, "parameter", 1, kf_rate) for a in self._array_names]
        out.append(Stream("gyro_bias_step", "gyro", "parameter", 3, kf_rate))
        out.append(Stream("link_offset", "transmitter", "parameter", 1,
                          3600.0 / ns.downlink_cn0.period_s))  # fmt: skip
        tach_rate = 3600.0 / ns.wheel_tach.period_s
        out += [Stream(f"wheel:{w}", w, "residual", 1, tach_rate) for w in self._wheel_names]
        return out

    # --- the seam -------------------------------------------------------------------------

    def update(self, t_s: float, measurements, last_commands: list[Command]) -> Knowledge:
        k = self.estimated.update(t_s, measurements, last_commands)
        tr = self.transients
        tr.commands(t_s, last_commands)
        for c in last_commands:
            if c.target == "wheels":
                for j, tau in enumerate(
                    np.asarray(c.value, dtype=float).tolist()[: len(self.wheels)]
                ):
                    self.wheels[j].command(c.t_s, tau)
            elif c.target == "wings":
                self._wing_cmd = float(c.value)
        self._wing_slew(t_s)
        mon = self.monitor
        for rec in k.innovations:
            if rec.nu.size and rec.nis is not None:
                stream = f"innovation:{rec.sensor_id}"
                mon.innovation(rec.t_s, stream, rec.nu, rec.S, self._blank(stream, rec.t_s))
                if rec.sensor_id in self._trackers:
                    self._tracker_recent.append((rec.t_s, rec.nu, rec.reason == "gated"))
            elif rec.reason == "invalid" and rec.sensor_id in self._trackers:
                self._tracker_invalid(rec.t_s, rec.sensor_id, k)
        self._scan(measurements, k)
        est = self.graph.step(t_s)
        if est is not None:
            self._keyframe(est)
        if t_s >= self._next_periodic:
            self._next_periodic = t_s + self._keyframe_s - 1e-9
            self._periodic(t_s, k)
        self._silence(t_s, k)
        mon.close_period(t_s)
        new = []
        for a in mon.take_new():
            if self._explained(a):
                self.explained_alarms[a.test] = self.explained_alarms.get(a.test, 0) + 1
            else:
                new.append(a)
        self.alarms.extend(new)
        for a in new:
            if a.stream.startswith("wheel:") and not self.isolator.details(a.stream):
                self.wheels[self._wheel_names.index(a.component)].restart_fit()
        if new:  # (the after-effects of a diagnosed fault are kept, not diagnosed again)
            self.isolator.add(self._symptom(a) for a in new)
            if self._episode_s is None:
                self._episode_s = t_s
        if self._episode_s is not None and t_s - self._episode_s >= CONFIRM_S:
            self._isolate(t_s)
        if self._status:  # (a sensor silent or suspect says so more precisely than "degraded")
            health = k.health
            for comp, status in self._status.items():
                if status != "degraded" or comp not in health:
                    health[comp] = status
        return k

    # --- the graph's inputs -----------------------------------------------------------------

    def _wing_slew(self, t_s: float) -> None:
        """The wings' angle: the drive slews to the command at its rate (the design's
        WING_GIMBAL_RATE_RAD_S, the short way round); while it slews, the arrays' health is
        not tested (an expected transient)."""
        dt = t_s - self._t_wing
        self._t_wing = t_s
        if dt > 0.0 and self._wing_angle != self._wing_cmd:
            self._wing_angle = float(
                gimbal_slew_kernel(1, self._wing_angle, self._wing_cmd, WING_GIMBAL_RATE_RAD_S * dt)
            )
        if abs(self._wing_cmd - self._wing_angle) > WING_SLEWING_RAD:
            self.transients._mark(t_s, "slew", "wings")

    def _blank(self, stream: str, t_s: float) -> bool:
        cats = self._blank_cats.get(stream)
        if cats is None:
            cats = self._blank_cats[stream] = blanked_by(stream)
        return bool(cats) and self.transients.active(t_s, cats)

    def _scan(self, measurements, k: Knowledge) -> None:
        """Hand the samples to the graph and the wheel checks: the gyro's rows as columns; a
        star tracker's first valid sample in each second, each sun sensor's and each array's
        first in each keyframe (the graph's factors use one per keyframe), every wheel
        tachometer sample. A block's rows are read through a plan made once per sensor list."""
        parts = getattr(measurements, "parts", measurements)
        for x in parts:
            if type(x) is MeasurementBlock:
                ids = x.sensor_ids
                if ids and ids[0] == "gyro" and ids[-1] == "gyro":
                    vals = x.values
                    if getattr(vals, "ndim", 0) == 2 and vals.shape[1] >= 3:
                        keep = np.asarray(x.valid, dtype=bool)
                        t = np.asarray(x.t_s)
                        if keep.all():
                            self._add_gyro(t, vals[:, :3])
                        else:
                            self._add_gyro(t[keep], vals[keep, :3])
                    continue
                plan = self._plans.get(ids)
                if plan is None:
                    if len(self._plans) > 256:
                        self._plans.clear()
                    plan = self._plans[ids] = [
                        (i, sid, kind) for i, sid in enumerate(ids)
                        if (kind := self._kind(sid)) is not None
                    ]  # fmt: skip
                if not plan:
                    continue
                t_s, valid, next_use = x.t_s, x.valid, self._next_use
                for i, sid, kind in plan:
                    t = float(t_s[i])
                    if valid[i] and (kind == "wheel" or t >= next_use.get(sid, -math.inf)):
                        self._sample(t, sid, kind, x.values[i], x.covs[i], k)
            else:
                sid = x.sensor_id
                if sid == "gyro":
                    if x.valid:
                        self.graph.add_gyro(np.array([x.t_s]), np.asarray(x.value).reshape(1, 3))
                    continue
                kind = self._kind(sid)
                if kind is not None and x.valid:
                    self._sample(x.t_s, sid, kind, x.value, x.cov, k)

    def _add_gyro(self, t: np.ndarray, w: np.ndarray) -> None:
        """A control step's gyro samples to the graph as one: their mean rate over the span
        from the sample before them to the last (the graph's sample convention). The
        preintegration then takes one step a second instead of ten; the rotation's error from
        averaging is second order in the rate change over the second (about 1e-8 rad at the
        wheels' largest acceleration), the noise the same (the mean of ten samples of a white
        rate over the same span)."""
        n = t.shape[0]
        if n == 0:
            return
        if n == 1 or not (t[-1] - t[0] <= GYRO_MEAN_SPAN_S):
            self.graph.add_gyro(t, w)
            return
        if self._t_gyro_last is None or not (0.0 < t[0] - self._t_gyro_last <= 1.0):
            self.graph.add_gyro(t[:1], w[:1])  # the first sample: its own span
            t, w = t[1:], w[1:]
        self.graph.add_gyro(t[-1:], w.mean(axis=0, keepdims=True))
        self._t_gyro_last = float(t[-1])

    def _kind(self, sid: str) -> str | None:
        kind = self._kinds.get(sid, "")
        if kind == "":
            if sid in self._trackers:
                kind = "tracker"
            elif sid in self._sun_normals:
                kind = "sun"
            elif sid.startswith("array_current_"):
                kind = "array" if self._array_index(sid[14:]) is not None else None
            elif sid.startswith("wheel_tach_"):
                j = int(sid[11:]) - 1 if sid[11:].isdigit() else -1
                kind = "wheel" if 0 <= j < len(self.wheels) else None
            else:
                kind = None
            if len(self._kinds) < 4096:
                self._kinds[sid] = kind
        return kind

    def _sample(self, t: float, sid: str, kind: str, value, cov, k: Knowledge) -> None:
        if kind == "wheel":
            v = float(value[0])
            j = int(sid[11:]) - 1
            w = self.wheels[j].sample(t, v)
            if w is not None:  # which fault the wheel's fit says: asked only at an alarm
                self.monitor.residual(t, f"wheel:{self._wheel_names[j]}", [w], False,
                                      self.wheels[j].fault_class)  # fmt: skip
            return
        if t < self._next_use.get(sid, -math.inf) or sid in self.estimated.excluded:
            return
        if not all(math.isfinite(v) for v in value.tolist()):
            return
        if kind == "tracker":
            self._next_use[sid] = t + 1.0 - 1e-9
            self._invalid_run[sid] = 0
            self.graph.add_star_tracker(t, value, cov, self._trackers[sid].q_b_st)
            return
        self._next_use[sid] = t + self._keyframe_s - 1e-9
        if kind == "sun":
            self.graph.add_sun_sensor(t, self._sun_normals[sid], float(value[0]),
                                      self._sun_sigma, _u_sun_i(k), self._sun_fov)  # fmt: skip
            return
        self._array_sample(t, float(value[0]), self._array_index(sid[14:]), k)

    def _array_index(self, name: str) -> int | None:
        try:
            return self._array_names.index(name)
        except ValueError:
            return None

    def _array_sample(self, t: float, current: float, j: int, k: Knowledge) -> None:
        if current <= 0.05:
            return
        n_b = self._arrays.normals_at(self._wing_angle)[j]
        r = np.asarray(k.r_sc_sun_i, dtype=float)
        g = solar_irradiance_w_m2_at(math.sqrt(float(r @ r)))
        scale = g * float(self._arrays.aep_m2[j]) / ARRAY_NOMINAL_V

        def model(u_b: np.ndarray, n_b=n_b, scale=scale):
            c = float(n_b @ u_b)
            if c <= 0.0:
                return 0.0, np.zeros(3)
            return scale * c, scale * n_b

        u_i = _u_sun_i(k)
        if float(n_b @ Q.rotate_inverse(k.q_i_b, u_i)) > 0.2:
            sigma = math.hypot(self._array_sigma_a, ARRAY_MODEL_REL_SIGMA * current)
            self.graph.add_array_current(t, j, current, sigma, u_i, model)

    # --- the fault parameters, at each keyframe -----------------------------------------

    def _keyframe(self, est) -> None:
        t = est.t_s
        mon = self.monitor
        a, Pa = np.asarray(est.alignment_rotvec_b), np.asarray(est.P_alignment)
        if self._align_rebase_s is not None and t >= self._align_rebase_s:
            self._align_ref, self._align_rebase_s = (a.copy(), Pa.copy()), None
        if "star_tracker_1" not in self.estimated.excluded and t >= self._t0 + ALIGNMENT_WARMUP_S:
            a0, P0 = self._align_ref
            mon.parameter(t, "alignment", a - a0, Pa + P0, False)

        for j, name in enumerate(self._array_names):
            h, s = float(est.health[j]), float(est.health_sigma[j])
            past = self._health_past[j]
            if self._blank(f"health:{name}", t) or not (math.isfinite(h) and math.isfinite(s)):
                past.clear()  # the reference restarts after a transient
                continue
            ref = past.push(t, h, s * s)
            if ref is not None:
                t0, h0, v0 = ref
                var = s * s + v0 + self._health_walk**2 * (t - t0)
                mon.parameter(t, f"health:{name}", np.array([h - h0]), np.array([[var]]), False,
                              "step")  # fmt: skip

    def _periodic(self, t: float, k: Knowledge) -> None:
        """The estimators' fault parameters, every keyframe period: the gyro bias against its
        value :data:`BIAS_WINDOW_S` before, the link's learned C/N0 offset against its value
        :data:`LINK_WINDOW_S` before."""
        mon = self.monitor
        b = np.asarray(k.gyro_bias_rad_s, dtype=float)
        Pb = np.asarray(k.P_attitude, dtype=float)[3:6, 3:6]
        ref = self._bias_past.push(t, b, Pb)
        if ref is not None:
            t0, b0, P0 = ref
            d = b - b0
            q_u = self.design.sensors.gyro.sigma_u_rad_s1p5**2 * (t - t0)
            share = d * d / max(float(d @ d), 1e-300)
            detail = "one_axis" if float(share.max()) > 0.9 else "all_axes"
            mon.parameter(t, "gyro_bias_step", d, Pb + P0 + q_u * np.eye(3), False, detail)
        if k.cn0_offset_db is not None and k.cn0_offset_sigma_db is not None:
            o, so = float(k.cn0_offset_db), float(k.cn0_offset_sigma_db)
            past = self._link_past
            # (the offset moves only when C/N0 is measured: tested then)
            ref = past.push(t, o, so * so) if past.last != o else None
            if ref is not None:
                t0, o0, v0 = ref
                var = so * so + v0 + CN0_OFFSET_PSD_DB2_S * (t - t0)
                mon.parameter(t, "link_offset", np.array([o - o0]), np.array([[var]]),
                              self._blank("link_offset", t), "down" if o < o0 else "up")  # fmt: skip

    # --- checks ---------------------------------------------------------------------------

    def _tracker_invalid(self, t_s: float, sid: str, k: Knowledge) -> None:
        """An invalid tracker sample: expected with the Sun in its exclusion cone."""
        mount = self._trackers[sid]
        u_b = Q.rotate_inverse(k.q_i_b, _u_sun_i(k))
        if float(np.asarray(mount.boresight_b) @ u_b) >= self._cos_excl[sid] - 0.02:
            self._invalid_run[sid] = 0
            return
        n = self._invalid_run.get(sid, 0) + 1
        self._invalid_run[sid] = n
        if n == INVALID_IN_A_ROW:
            self.monitor.check(t_s, f"invalid:{sid}", sid, "invalid out of the Sun")

    def _silence(self, t_s: float, k: Knowledge) -> None:
        for sid, status in k.health.items():
            if status == "silent" and sid not in self._silent_seen:
                self._silent_seen.add(sid)
                self.monitor.check(t_s, f"silent:{sid}", sid, "silent")
            elif status != "silent" and sid in self._silent_seen:
                self._silent_seen.discard(sid)

    # --- isolation and response -------------------------------------------------------------

    def _explained(self, a: Alarm) -> bool:
        """Whether an alarm is an after-effect of a diagnosis: on a component excluded or
        failed, on the component of a diagnosis that explains it, or on another component's
        stream that a diagnosis less than :data:`SETTLE_S` old explains."""
        if self._status.get(a.component) in _DONE:
            return True
        return any(  # a diagnosis explains its own component's streams for good, the others'
            (c == a.component or a.t_s < until) and self.isolator.explains(c, cls, a.stream)
            for until, c, cls in self._settling
        )

    @staticmethod
    def _symptom(a: Alarm) -> Symptom:
        return Symptom(a.t_s, a.stream, a.kind, a.detail)

    def _isolate(self, t_s: float) -> None:
        if self._status.get("awareness") == "lost":  # safe mode: the ground's call from here
            self._episode_s = None
            return
        shape = self._tracker_shape(t_s)
        for name in self._trackers:
            self.isolator.set_detail(f"innovation:{name}", shape, ("ramp", "step", "accepted"))
        for j, w in enumerate(self.wheels):  # the wheels' fits have learned since their alarm
            self.isolator.set_detail(
                f"wheel:{self._wheel_names[j]}", "failure" if w.failed else "friction",
                ("failure", "friction"),
            )  # fmt: skip
        d = self.isolator.rank(t_s)
        if d is None:
            self._episode_s = None
            return
        self._episode_s = None  # the next symptom opens a new episode
        d = self._escalate(d)
        key = (d.component, d.fault_class)
        if key == self._last_diag:
            return
        self._last_diag = key
        self.diagnoses.append(d)
        if d.component != "unknown":
            self._settling.append((d.t_s + SETTLE_S, d.component, d.fault_class))
        if self.respond:
            self._act(d)

    def _escalate(self, d: Diagnosis) -> Diagnosis:
        """A star-tracker fault diagnosed within :data:`ESCALATE_AFTER_BIAS_S` of a gyro bias
        jump whose response (the bias reopened) has settled is the gyro's, not the
        tracker's: a dead gyro axis reads as a bias jump at first, and no re-learnt bias flies
        around it, so the tracker's innovations come back after the settling. Escalated to a
        gyro axis failure (safe mode), the tracker's hypothesis kept as the alternative."""
        if d.component not in self._trackers:
            return d
        jumps = [
            x for x in self.diagnoses if (x.component, x.fault_class) == ("gyro", "gyro_bias_jump")
        ]
        if not jumps or not 0.0 <= d.t_s - jumps[-1].t_s <= ESCALATE_AFTER_BIAS_S:
            return d
        alts = (("gyro", "gyro_axis_failure", d.score), *d.alternatives)
        return Diagnosis(d.t_s, "gyro", "gyro_axis_failure", d.score, alts, d.symptoms)

    def _tracker_shape(self, t_s: float) -> str:
        """What the star tracker's innovations over the last :data:`CONFIRM_S` look like:
        ``"ramp"`` when they grow (least-squares slope significant at chi-square(3) >
        :data:`RAMP_CHI2` and along their mean: the attitude drifts, a gyro bias jump the
        filter does not follow; a step the filter absorbs decays instead), ``"step"`` when the attitude filter's gate refuses most of them without a
        ramp (a step in the tracker's own frame beyond the gate: misalignment, bias),
        ``"accepted"`` otherwise."""
        rows = [(t, nu, g) for t, nu, g in self._tracker_recent if t >= t_s - CONFIRM_S]
        if len(rows) < 10:
            return "accepted"
        t = np.array([r[0] for r in rows])
        nu = np.array([r[1] for r in rows])
        tc = t - t.mean()
        slope = (tc @ (nu - nu.mean(axis=0))) / (tc @ tc)
        resid = nu - nu.mean(axis=0) - np.outer(tc, slope)
        var = np.maximum((resid**2).sum(axis=0) / max(len(rows) - 2, 1), 1e-30) / (tc @ tc)
        growing = float(slope @ nu.mean(axis=0)) > 0.0  # (a step being absorbed decays)
        if growing and float(np.sum(slope**2 / var)) > RAMP_CHI2:
            return "ramp"
        return "step" if 2 * sum(r[2] for r in rows) > len(rows) else "accepted"

    def _act(self, d: Diagnosis) -> None:
        t, c, cls = d.t_s, d.component, d.fault_class
        why = f"diagnosed {cls} of {c} (score {d.score:.2f})"
        if c in self._trackers:
            if cls == "loss_of_track" or c in self.estimated.excluded:
                self._mark(t, "mark_failed" if cls == "loss_of_track" else "exclude", c,
                           "failed" if cls == "loss_of_track" else "excluded", why)  # fmt: skip
            else:
                self.estimated.exclude(c, why)
                self.graph.exclude("star_tracker")
                self._mark(t, "exclude", c, "excluded",
                           why + ": attitude on gyro, sun sensors and arrays")  # fmt: skip
            self.isolator.forget(f"innovation:{c}")
            self.isolator.forget("alignment")
        elif c in self._sun_normals or c in ("radiometric", "nav_camera"):
            self.estimated.exclude(c, why)
            self._mark(t, "exclude", c, "excluded", why)
            self.isolator.forget(f"innovation:{c}")
        elif c in self._wheel_names:
            failed = cls == "wheel_failure"
            self._mark(t, "mark_failed" if failed else "mark_degraded", c,
                       "failed" if failed else "degraded",
                       why + (": dropped from the allocation" if failed else ""))  # fmt: skip
            self.isolator.forget(f"wheel:{c}")
        elif c == "gyro":
            if cls == "gyro_axis_failure":
                self._mark(t, "safe_mode", c, "failed", why + ": no attitude propagation")
                self._status["awareness"] = "lost"
            elif cls != "gyro_bias_jump":  # silent: the filters already propagate without it
                self._mark(t, "mark_degraded", c, "degraded", why)
            else:  # the attitude filter re-learns the bias (it was sure of the old one)
                self.estimated.attitude.reopen(ATTITUDE_REOPEN_RAD, BIAS_REOPEN_RAD_S)
                self.graph.allow_jump(BIAS_REOPEN_RAD_S, ATTITUDE_REOPEN_RAD)
                self._align_rebase_s = t + SETTLE_S
                self._mark(t, "reconfigure", c, "degraded",
                           why + ": the attitude filter's bias uncertainty reopened")  # fmt: skip
            self.isolator.forget("gyro_bias_step")
            self.isolator.forget("innovation:star_tracker")
        elif c in self._array_names:
            self._mark(t, "mark_degraded", c, "degraded",
                       why + ": charging planned with the array's learned health")  # fmt: skip
            self.isolator.forget(f"health:{c}")
        elif c in ("transmitter", "ground_station"):
            self._mark(t, "mark_degraded", c, "degraded",
                       why + ": downlink rate from the learned C/N0 offset")  # fmt: skip
        elif c.startswith("battery_"):
            self._mark(t, "mark_degraded", c, "degraded", why)

    def _mark(self, t: float, action: str, component: str, status: str, reason: str) -> None:
        self._status[component] = status
        self.actions.append(Action(t, action, component, reason))

    # --- the record -------------------------------------------------------------------------

    def awareness_record(self) -> dict:
        """What the run directory and the RunRecord keep of the awareness."""
        return {
            "alarms": [a.as_row() for a in self.alarms],
            "explained_alarms": dict(self.explained_alarms),
            "diagnoses": [d.as_dict() for d in self.diagnoses],
            "actions": [a.as_dict() for a in self.actions],
            "thresholds": self.monitor.thresholds(),
            "statistics": self.monitor.statistics(),
        }


def _u_sun_i(k: Knowledge) -> np.ndarray:
    r = np.asarray(k.r_sc_sun_i, dtype=float)
    return -r / math.sqrt(float(r @ r))


def aware_knowledge(design, config: OnboardConfig, initial: InitialKnowledge) -> AwareKnowledge:
    """The default onboard knowledge source with awareness (a knowledge factory for
    awareness.harness.runner.simulate): the estimators of
    awareness.onboard.estimation.knowledge.estimated_knowledge wrapped as the module says."""
    from awareness.onboard.estimation.knowledge import estimated_knowledge

    return AwareKnowledge(estimated_knowledge(design, config, initial), design, config, initial)


__all__ = ["CONFIRM_S", "Action", "AwareKnowledge", "Transients", "aware_knowledge"]
