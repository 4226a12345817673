"""The estimated knowledge source: the onboard filters behind the knowledge seam.

:class:`EstimatedKnowledge` is the flight software's KnowledgeSource (DESIGN.md, "The knowledge
seam") built from the design record, the operators' ``[estimation]`` figures and the ground's
uplinked initial knowledge only: it never sees the truth. Once per control step,
``update(t_s, measurements, last_commands)``

1. books the commands of the last step (the SEP thrust: the orbit filter's control input and the
   propellant used, from the design's thrust and exhaust speed), and tells the orbit filter
   whether the bus can power that thrust (:meth:`EstimatedKnowledge._sep_power_limited`: a
   battery at its discharge current limit starves the PPU, whose thrust then falls short of the
   command by an amount the onboard software cannot predict);
2. routes the measurements that arrived, in time order, to the filters: gyro samples propagate
   the attitude filter (in blocks between the other attitude updates); star trackers and sun
   sensors update it (each at most every ``star_tracker_update_s`` / ``sun_sensor_update_s``:
   a sensor's first sample in each period; the others are not used); range, range-rate and
   the camera's line of sight update the orbit filter; battery currents and voltages the
   state-of-charge estimator; wheel tachometers and the mass memory's fill are read as they
   are (a reading that is not one finite number, or flagged invalid, is ignored);
3. returns a Knowledge at ``t_s`` with the covariances, the gyro bias, the innovation records
   of this step (for the detectors and the record) and the sensors' health: "suspect" for a
   sensor whose last ``suspect_after_gated`` updates the chi-square gate refused, "silent" for
   a sensor that reports every period and has sent nothing for :data:`SILENT_AFTER_PERIODS`
   of its periods (or control steps, if longer) plus its latency.

Time is ordered here, once for every filter: each filter's onboard clock is set to ``t_s``
(core.Estimator.set_clock), so that a sample stamped after it is refused as "future" and moves
no filter's time (nor, for the decimated sensors, uses up a slot).

Late samples within a stated lag are used, not dropped: the attitude filter is committed to
``t_s - lag`` (``lag``: the largest latency of the gyro, star trackers and sun sensors, 0 by
default): its samples after that are held to the next step, where the ones that arrived late
are merged in time order, and the knowledge at ``t_s`` is the filter propagated over the held
gyro samples (:meth:`EstimatedKnowledge._knowledge`). The orbit filter is committed to
``t_s - lag`` at most every ``orbit_commit_s`` (``lag``: the largest latency of the orbit
sensors, so that a camera fix that arrives late is still in order) and extrapolated from there to ``t_s`` for the knowledge by a second-order Taylor step in
the Sun's and the body's gravity (over at most ~11 s: 0.5 |da/dt| dt^3 / 3 is below a millimetre).
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Sequence

import numpy as np

from awareness.onboard.estimation import link as L
from awareness.onboard.estimation.core import (
    SILENT_AFTER_PERIODS,
    Innovation,
    beyond_clock,
    time_key,
)
from awareness.onboard.knowledge import InitialKnowledge, Knowledge, OnboardConfig
from sim.models import quaternion as Q
from sim.models.constants import GM_SUN_M3_S2
from sim.models.interfaces import Command, Measurement, MeasurementBlock

__all__ = ["SILENT_AFTER_PERIODS", "EstimatedKnowledge", "estimated_knowledge"]


_GROUPS: dict[str, str] = {}


def _sensor_group(sensor_id: str) -> str:
    """Which filter a sensor feeds (by its id's prefix, the suite's naming contract)."""
    group = _GROUPS.get(sensor_id)
    if group is None:
        group = _GROUPS[sensor_id] = _group_of(sensor_id)
    return group


_COUNT_KEYS: dict[tuple[str, str], str] = {}


def _count_key(sensor_id: str, reason: str) -> str:
    """``"<sensor group>:<reason or ok>"``, the key of EstimatedKnowledge.counts (made once
    per sensor and reason: a few records a second)."""
    key = _COUNT_KEYS.get((sensor_id, reason))
    if key is None:
        if len(_COUNT_KEYS) >= 4096:  # (arbitrary ids or reasons: keep the cache bounded)
            _COUNT_KEYS.clear()
        key = _COUNT_KEYS[sensor_id, reason] = f"{_sensor_group(sensor_id)}:{reason or 'ok'}"
    return key


def _group_of(sensor_id: str) -> str:
    if sensor_id == "gyro":
        return "gyro"
    if sensor_id.startswith("star_tracker"):
        return "star_tracker"
    if sensor_id.startswith("sun_sensor"):
        return "sun_sensor"
    if sensor_id in ("radiometric", "nav_camera"):
        return "orbit"
    if sensor_id.startswith(("battery_current_", "battery_voltage_")):
        return "battery"
    if sensor_id.startswith("wheel_tach_"):
        return "wheel_tach"
    if sensor_id == "data_stored":
        return "data_stored"
    if sensor_id == "downlink_cn0":
        return "link"
    return "other"


class EstimatedKnowledge:
    """The flight software's knowledge from its own filters (see the module docstring).

    ``attitude``: an attitude filter (awareness.onboard.estimation.attitude: MEKF or USQUE);
    ``orbit``: an orbit filter (awareness.onboard.estimation.orbit: EKF or UKF); ``battery``: the
    state-of-charge estimator (awareness.onboard.estimation.battery). Built by
    :func:`estimated_knowledge` from the design.
    """

    def __init__(
        self, design, estimation, initial: InitialKnowledge, attitude, orbit, battery, link=None
    ) -> None:
        self.design = design
        self.estimation = estimation
        self.attitude = attitude
        self.orbit = orbit
        self.battery = battery
        #: the link's C/N0 offset (estimation.link.Cn0OffsetFilter), or None
        self.link = link
        self.label = (
            f"estimated ({type(attitude).__name__}, {type(orbit).__name__}, "
            f"{type(battery).__name__})"
        )
        ns = design.sensors
        self._orbit_lag_s = max(ns.nav_camera.latency_s, ns.radiometric.latency_s)
        self._expected = _periodic_sensors(design)  # sensor -> (period, latency) [s]
        self.attitude_lag_s = max(
            lat for sid, (_, lat) in self._expected.items() if _sensor_group(sid) in _ATTITUDE
        )
        self._held: list[Measurement] = []  # attitude samples after the last commit
        self._orbit_commit_s = 10.0
        self._next_use: dict[str, float] = {}
        self._plans: dict[tuple, list] = {}  # a block's sensor ids -> the rows _wanted reads
        self._t = float(initial.t_s)
        self._wheel_speeds = np.array(initial.wheel_speeds_rad_s, dtype=float)
        self._data_stored = float(initial.data_stored_bytes)
        self._propellant = float(initial.sep_propellant_kg)
        self._dry_mass = float(initial.mass_kg) - self._propellant
        self._throttle = 0.0
        self._throttle_log: list[tuple[float, float]] = [(self._t, 0.0)]
        self._omega_sum = np.zeros(3)
        self._omega_n = 0
        #: each pack's last battery current reading [A] (discharge negative), by sensor id
        self._currents: dict[str, float] = {}
        b, sig = design.battery, float(ns.battery_current.sigma)
        #: a pack whose current (less the SoC filter's sensor bias) is this far below zero is
        #: at its discharge limit [A]: the limit less 3 sigma of the sensor's noise
        self._limit_a = float(b.i_max_discharge_a) - 3.0 * sig
        self.counts: dict[str, int] = {}  # innovations by "<sensor group>:<reason or ok>"
        self._gated_in_row: dict[str, int] = {}
        self._health: dict[str, str] = {}  # sensor -> "suspect" or "silent" (module docstring)
        #: sensors the executive has excluded (:meth:`exclude`): their samples reach no filter
        self.excluded: dict[str, str] = {}  # sensor -> the reason
        self._now = float(initial.t_s)
        self._arrived: dict[str, float] = dict.fromkeys(self._expected, float(initial.t_s))
        self._step_s = 0.0

    # --- the seam -------------------------------------------------------------------------

    def update(
        self, t_s: float, measurements: Sequence[Measurement], last_commands: Sequence[Command]
    ) -> Knowledge:
        self._book_commands(t_s, last_commands)
        set_limited = getattr(self.orbit, "set_thrust_limited", None)
        if set_limited is not None:
            set_limited(self._throttle > 0.0 and self._sep_power_limited())
        self._step_s = max(self._step_s, t_s - self._t)
        self._now = t_s
        for f in (self.attitude, self.orbit, self.battery, self.link):
            set_clock = getattr(f, "set_clock", None)
            if set_clock is not None:
                set_clock(t_s)
        self._note_arrivals(measurements, t_s)
        held = self.attitude_lag_s > 0.0 or self._held
        gathered = None if held else self._gather(measurements)
        if gathered is None:  # a plain sequence, or reports the column path does not take
            ordered = sorted(
                [*self._held, *map(self._current_from_its_start, self._wanted(measurements))],
                key=_order_key,
            )
            if held:
                ordered = self._hold_attitude(ordered, t_s - self.attitude_lag_s)
            gyro = [m for m in ordered if m.sensor_id == "gyro"]
            others = [m for m in ordered if m.sensor_id != "gyro"]
            self._route(others, _GyroList(gyro))
        else:
            others, gyro = gathered
            others.sort(key=time_key)  # stable: as _order_key among the non-gyro reports
            self._route(others, gyro)
        self._commit_orbit(t_s)
        self._t = t_s
        self._check_silence(t_s)
        return self._knowledge(t_s)

    def exclude(self, sensor_id: str, reason: str) -> None:
        """Stop feeding ``sensor_id``'s samples to any filter (the executive's response to a
        sensor isolated as faulty; awareness.onboard.aware): the Knowledge's health then says
        ``"excluded"``. The gyro cannot be excluded (it is the attitude filter's propagation
        input: a failed gyro calls for safe mode instead)."""
        if sensor_id == "gyro":
            raise ValueError(
                "exclude: the gyro propagates the attitude filter; it cannot be excluded"
            )
        self.excluded[sensor_id] = str(reason)

    def include(self, sensor_id: str) -> None:
        """Undo :meth:`exclude` (a sensor found good again)."""
        self.excluded.pop(sensor_id, None)

    def _hold_attitude(self, ordered: list[Measurement], t_commit: float) -> list[Measurement]:
        """The measurements to route now; the attitude group's after ``t_commit`` are held for
        the next step (module docstring)."""
        now, self._held = [], []
        for m in ordered:
            if _sensor_group(m.sensor_id) in _ATTITUDE and time_key(m) > t_commit:
                self._held.append(m)
            else:
                now.append(m)
        return now

    def _note_arrivals(self, measurements, t_s: float) -> None:
        """When each sensor last reported (any sample, valid or not, arrives: it is not silent)."""
        arrived = self._arrived
        for x in getattr(measurements, "parts", None) or measurements:
            if type(x) is MeasurementBlock:
                arrived.update(dict.fromkeys(x.sensor_ids, t_s))
            else:
                arrived[x.sensor_id] = t_s

    def _check_silence(self, t_s: float) -> None:
        """Mark "silent" the periodic sensors that stopped reporting (module docstring), and
        clear the mark of those that report again."""
        health = self._health
        for sid, (period, latency) in self._expected.items():
            limit = SILENT_AFTER_PERIODS * max(period, self._step_s) + latency
            if t_s - self._arrived.get(sid, t_s) > limit:
                health[sid] = "silent"
            elif health.get(sid) == "silent":
                del health[sid]

    def _usable(self, valid, t: float, value) -> bool:
        """A sample that can use up a decimation slot: valid, finite in time and value, and not
        stamped after the onboard clock."""
        return (
            bool(valid)
            and -math.inf < t < math.inf
            and _finite_sum(value)
            and not (beyond_clock(t, self._now))
        )

    # --- pieces ---------------------------------------------------------------------------

    def _route(self, others: list[Measurement], gyro: _GyroList | _GyroColumns) -> None:
        """Route the non-gyro measurements, in time order, to the filters; the gyro samples
        carry the attitude to each star tracker or sun sensor update first. The order is that
        of all of them sorted by :func:`_order_key` (a gyro sample at or before a report's
        time goes first): ``gyro.take(t)`` hands over the gyro samples not yet used whose time
        key is at most ``t``, in their sorted order."""
        excluded = self.excluded
        for m in others:
            if excluded and m.sensor_id in excluded:
                continue
            group = _sensor_group(m.sensor_id)
            if group in _DECIMATED:
                if self._due(m, group):  # the gyro carries the attitude to it first
                    self._flush_gyro(gyro.take(time_key(m)))
                    if group == "sun_sensor":
                        self.attitude.set_sun_direction_i(self._u_sun_i())
                    self.attitude.update(m)
            elif group == "orbit":
                self._update_orbit(m)
            elif group == "battery":
                self.battery.update(m)
                if m.sensor_id.startswith("battery_current_"):
                    v = _reading(m)
                    if v is not None:
                        self._currents[m.sensor_id] = v
            elif group == "wheel_tach":
                k = _WHEELS.get(m.sensor_id)
                if k is None:
                    if len(_WHEELS) >= 4096:  # (arbitrary ids: keep the cache bounded)
                        _WHEELS.clear()
                    k = _WHEELS[m.sensor_id] = _unit_index(m.sensor_id)
                v = _reading(m)
                if v is not None and 0 <= k < self._wheel_speeds.size:
                    self._wheel_speeds[k] = v
            elif group == "data_stored":
                v = _reading(m)
                if v is not None:
                    self._data_stored = v
            elif group == "link" and self.link is not None:
                self._update_link(m)
        self._flush_gyro(gyro.take(math.inf))

    def _wanted(self, measurements) -> list[Measurement]:
        """The measurements this step can use: a MeasurementBlock's rows
        (sim.models.interfaces.Reports) are read from its columns, and a Measurement is made
        only of a row that feeds something. Left out: sensors no filter reads, and the star
        tracker and sun sensor samples that :meth:`_due` would not use: its rule (:meth:`_slot`)
        run here on a copy of its state, over each sensor's reports in time order, as the
        update loop meets them (a report it refuses never changes that state, so leaving it
        out changes no decision). Reports of one sensor out of time order: every one is kept
        (the update loop sorts them). The reference of :meth:`_gather`, which also reads the
        gyro rows as columns (the path for reports :meth:`_gather` does not take)."""
        parts = getattr(measurements, "parts", None)
        if parts is None:
            return list(measurements)
        out: list[Measurement] = []
        next_use = dict(self._next_use)
        last_t: dict[str, float] = {}
        for x in parts:
            if type(x) is not MeasurementBlock:
                group = _sensor_group(x.sensor_id)
                if group in _DECIMATED:
                    t = time_key(x)
                    if t < last_t.get(x.sensor_id, -math.inf):
                        return list(measurements)
                    last_t[x.sensor_id] = t
                    if not self._slot(
                        next_use, x.sensor_id, group, t, self._usable(x.valid, t, x.value)
                    ):
                        continue
                out.append(x)
                continue
            ids, t_s = x.sensor_ids, x.t_s
            for i, group in self._plan(ids)[2]:
                if group in _DECIMATED:
                    sid = ids[i]
                    t = float(t_s[i])
                    t = t if math.isfinite(t) else -math.inf  # as time_key
                    if t < last_t.get(sid, -math.inf):
                        return list(measurements)
                    last_t[sid] = t
                    usable = self._usable(x.valid[i], t, x.values[i])
                    if not self._slot(next_use, sid, group, t, usable):
                        continue
                out.append(x[i])
        return out

    def _plan(self, ids: tuple) -> tuple:
        """What a block of these sensor ids holds: ``(gyro rows, other rows that feed a
        filter as (row, group), both)``, cached (there are few layouts)."""
        plan = self._plans.get(ids)
        if plan is None:
            if len(self._plans) >= 512:  # (dropouts make more: keep the cache bounded)
                self._plans.clear()
            groups = [(i, _sensor_group(sid)) for i, sid in enumerate(ids)]
            used = [(i, g) for i, g in groups if g != "other"]
            gyro = np.array([i for i, g in used if g == "gyro"], dtype=np.intp)
            rest = [(i, g) for i, g in used if g != "gyro"]
            plan = self._plans[ids] = (
                gyro if gyro.size else None,
                rest,
                used,
                self._runs(ids, rest),
            )
        return plan

    def _runs(self, ids: tuple, rest: list[tuple[int, str]]) -> list[tuple]:
        """The rows ``rest`` of a block as :meth:`_gather` reads them, in their order: each
        longest stretch of rows of one decimated sensor as ``(_RUN_DECIMATED, sensor id, rows,
        whether a star tracker)``, every other row as ``(_RUN_ROW, row, sensor id, whether a battery
        current)``."""
        runs: list[tuple] = []
        for i, group in rest:
            sid = ids[i]
            if group in _DECIMATED:
                last = runs[-1] if runs else None
                if last is not None and last[0] is _RUN_DECIMATED and last[1] == sid:
                    last[2].append(i)
                else:
                    runs.append((_RUN_DECIMATED, sid, [i], group == "star_tracker"))
            else:
                current = group == "battery" and sid.startswith("battery_current_")
                runs.append((_RUN_ROW, i, sid, current))
        return runs

    def _gather(self, measurements) -> tuple[list[Measurement], _GyroColumns] | None:
        """:meth:`_wanted` for Reports, but the gyro rows are read as columns
        (:class:`_GyroColumns`, no Measurement made of a sample that propagates), the battery
        currents are stamped at their period's start (:meth:`_current_from_its_start`) and
        the rows of sensors no filter reads are left out: ``(the other wanted measurements in
        the reports' order, the gyro samples)``. None for what this path does not take: not
        Reports, reports of a decimated sensor out of time order, or gyro reports that are
        not float64 rows of 3 rates at float times (the update then takes :meth:`_wanted`'s
        measurements, whose gyro samples make the same calls one by one)."""
        parts = getattr(measurements, "parts", None)
        if parts is None:
            return None
        out: list[Measurement] = []
        gyro: list[tuple] = []  # (times, rates, valid, sources) of each gyro part
        next_use = dict(self._next_use)
        last_t: dict[str, float] = {}
        st_period, sun_period = self._update_period("star_tracker"), self._update_period("")
        current_period = self.design.sensors.battery_current.period_s
        for x in parts:
            if type(x) is not MeasurementBlock:
                sid = x.sensor_id
                group = _sensor_group(sid)
                if group == "gyro":
                    t, w = x.t_s, x.value
                    if not (isinstance(t, float) and _rates(w)):
                        return None
                    gyro.append((np.array([t]), np.array([w]), np.array([bool(x.valid)]), [x]))
                    continue
                if group in _DECIMATED:
                    t = time_key(x)
                    if t < last_t.get(sid, -math.inf):
                        return None
                    last_t[sid] = t
                    if t < next_use.get(sid, -math.inf):  # _slot refuses it, usable or not
                        continue
                    if self._usable(x.valid, t, x.value):
                        period = st_period if group == "star_tracker" else sun_period
                        next_use[sid] = t + period - 1e-9
                elif group == "other":
                    continue
                elif group == "battery":
                    x = self._current_from_its_start(x)
                out.append(x)
                continue
            ids, t_s, valid, values = x.sensor_ids, x.t_s, x.valid, x.values
            rows, _, _, runs = self._plan(ids)
            if rows is not None:
                if not (_rates(values, 2) and isinstance(t_s, np.ndarray)):
                    return None
                if t_s.dtype != np.float64:
                    return None
                gyro.append((t_s[rows], values[rows], np.asarray(valid)[rows] != 0, (x, rows)))
            if not runs:
                continue
            # the columns as lists once (a row is then made as x[i] makes it, from the same
            # numbers: float(t_s[i]) is float(ts[i]), bool(valid[i]) is bool(vl[i]))
            ts, vl, ta = _as_list(t_s), _as_list(valid), _as_list(x.t_avail_s)
            covs = x.covs
            for run in runs:
                if run[0] is _RUN_DECIMATED:
                    # _slot over a run of one decimated sensor's rows: in time order (else
                    # None, as row by row), the first row at or after next_use is taken; a
                    # usable one moves next_use on, an unusable one leaves it (the next row
                    # is then taken too). The rows between are refused, as row by row.
                    _, sid, idx, star = run
                    period = st_period if star else sun_period
                    prev = last_t.get(sid, -math.inf)
                    keys = []
                    for i in idx:
                        t = float(ts[i])
                        t = t if math.isfinite(t) else -math.inf  # as time_key
                        if t < prev:
                            return None
                        keys.append(t)
                        prev = t
                    last_t[sid] = prev
                    n = len(keys)
                    j = bisect_left(keys, next_use.get(sid, -math.inf))
                    while j < n:
                        i, t = idx[j], keys[j]
                        j += 1
                        if self._usable(vl[i], t, values[i]):
                            u = next_use[sid] = t + period - 1e-9
                            j = bisect_left(keys, u, j)
                        out.append(
                            Measurement.trusted(
                                float(ts[i]), sid, values[i], covs[i], float(ta[i]), bool(vl[i])
                            )
                        )
                    continue
                _, i, sid, current = run
                t = float(ts[i])
                if current and math.isfinite(t):  # stamped at its period's start (as the method)
                    t -= current_period
                out.append(
                    Measurement.trusted(t, sid, values[i], covs[i], float(ta[i]), bool(vl[i]))
                )
        return out, _GyroColumns(gyro)

    def _slot(self, next_use: dict, sensor_id: str, group: str, t: float, usable: bool) -> bool:
        """The decimation rule of the star trackers and sun sensors: a sensor's first sample at
        or after each update period is used; a sample that is not ``usable`` (invalid, or not
        finite in time or value) goes to the filter, to be rejected with its reason, without
        using up the slot. Updates ``next_use``."""
        if t < next_use.get(sensor_id, -math.inf):
            return False
        if usable:
            next_use[sensor_id] = t + self._update_period(group) - 1e-9
        return True

    def _update_period(self, group: str) -> float:
        e = self.estimation
        return e.star_tracker_update_s if group == "star_tracker" else e.sun_sensor_update_s

    def _book_commands(self, t_s: float, commands: Sequence[Command]) -> None:
        """The SEP throttle commanded at the last step acts from its command's time (the World
        applies it from then): logged for the orbit filter's piecewise-constant thrust, and the
        propellant used from then to ``t_s`` booked at it (the SEP is the only propulsion the
        orbit filter models)."""
        for c in commands:
            if c.target == "sep" and isinstance(c.value, dict) and "throttle" in c.value:
                self._throttle = float(c.value["throttle"]) if self._propellant > 0.0 else 0.0
                self._throttle_log.append((float(c.t_s), self._throttle))
        sep = self.design.sep
        dt = t_s - self._t
        if self._throttle > 0.0 and dt > 0.0:
            used = self._throttle * sep.max_thrust_n / sep.exhaust_speed_m_s * dt
            self._propellant = max(0.0, self._propellant - used)

    def _sep_power_limited(self) -> bool:
        """Whether the bus cannot power the SEP as commanded, read in the batteries' telemetry:
        a pack whose last current (less the SoC filter's estimate of the sensor's bias) is at
        its discharge limit, or whose SoC estimate is below 1 % while it discharges. The truth's
        PPU then makes thrust of the power it gets (sim.world: the bus's shortfall comes off
        the SEP's share), which the onboard software cannot predict: the design record holds
        no load ratings to balance against. The orbit filter is told
        (``set_thrust_limited``), not left to read the missing thrust as a ranging fault."""
        if not self._currents:
            return False
        bias = getattr(self.battery, "bias_a", None)
        soc = getattr(self.battery, "soc", None)
        for sid, i_a in self._currents.items():
            k = _unit_index(sid)
            if bias is not None and 0 <= k < len(bias):
                i_a -= float(bias[k])
            if -i_a >= self._limit_a:
                return True
            if soc is not None and 0 <= k < len(soc) and i_a < 0.0 and float(soc[k]) < 0.01:
                return True
        return False

    @property
    def mass_kg(self) -> float:
        return self._dry_mass + self._propellant

    def _thrust_i(self, throttle: float | None = None) -> np.ndarray:
        """The SEP force [N] at ``throttle`` (default: now's), inertial axes, through the
        attitude estimate."""
        sep = self.design.sep
        throttle = self._throttle if throttle is None else throttle
        if throttle == 0.0:
            return np.zeros(3)
        return Q.rotate(self.attitude.q_i_b, throttle * sep.max_thrust_n * sep.axis_b)

    def _throttle_at(self, t_s: float) -> float:
        """The throttle in force at ``t_s`` (the last logged change at or before it)."""
        throttle = 0.0
        for t_c, th in self._throttle_log:
            if t_c > t_s:
                break
            throttle = th
        return throttle

    def _predict_orbit_to(self, t_s: float) -> None:
        """Predict the orbit filter to ``t_s`` with the thrust piecewise constant between the
        throttle changes (each acts from its command's time), then forget the changes before
        the filter's new time but the one in force."""
        if not (math.isfinite(t_s) and t_s > self.orbit.t_s):
            return
        for t_c, _ in self._throttle_log:
            if self.orbit.t_s < t_c < t_s:
                self.orbit.predict(t_c, u=self._u(self._throttle_at(self.orbit.t_s)))
        self.orbit.predict(t_s, u=self._u(self._throttle_at(self.orbit.t_s)))
        while len(self._throttle_log) > 1 and self._throttle_log[1][0] <= self.orbit.t_s:
            self._throttle_log.pop(0)

    def _u(self, throttle: float) -> tuple[np.ndarray, float]:
        return self._thrust_i(throttle), self.mass_kg

    def _due(self, m: Measurement, group: str) -> bool:
        """Whether to use this sample: a sensor's first sample at or after each update period
        (a sample that is invalid or not finite goes to the filter, to be rejected with its
        reason, without using up the slot)."""
        t = time_key(m)
        return self._slot(self._next_use, m.sensor_id, group, t, self._usable(m.valid, t, m.value))

    def _flush_gyro(self, rows) -> None:
        """Propagate the attitude over the gyro samples handed over (``rows``: a list of
        Measurements, or ``(times, rates, valid, invalid Measurements)`` columns from
        :class:`_GyroColumns`): one compiled block of the valid ones, after an update on each
        invalid one (rejected as "invalid", with its record; the filter itself falls back to
        sample by sample and records any it rejects)."""
        if not rows:
            return
        if type(rows) is tuple:
            t, w, invalid = rows
            for m in invalid:
                self.attitude.update(m)  # rejected as "invalid", with its record
        else:
            good = [m for m in rows if m.valid]
            for m in rows:
                if not m.valid:
                    self.attitude.update(m)  # rejected as "invalid", with its record
            if not good:
                rows.clear()
                return
            w = np.array([m.value for m in good])
            t = np.array([m.t_s for m in good])
            rows.clear()
        if t.size:
            self.attitude.propagate_gyro_block(t, w)
            if np.all(np.isfinite(w)):
                self._omega_sum += (w - self.attitude.bias_rad_s).sum(axis=0)
                self._omega_n += t.size

    def _current_from_its_start(self, m: Measurement) -> Measurement:
        """A battery current sample is the mean over the sample period that ends at its time tag
        (the telemetry's averaging ADC, sim.sensors.power_sensors); the SoC estimator holds a
        current from its time on, so the sample is stamped at the start of its period."""
        if not m.sensor_id.startswith("battery_current_"):
            return m
        t = time_key(m)
        if not math.isfinite(t):
            return m  # to be rejected as it is
        period = self.design.sensors.battery_current.period_s
        return Measurement.trusted(t - period, m.sensor_id, m.value, m.cov, m.t_avail_s, m.valid)

    def _u_sun_i(self) -> np.ndarray:
        """Unit spacecraft -> Sun direction from the orbit estimate (inertial)."""
        r = np.array(self._orbit_state()[1][0:3])
        return -r / math.sqrt(float(r @ r))

    def _orbit_state(self) -> tuple[float, np.ndarray, np.ndarray]:
        """The orbit filter's ``(t_s, x, P)``, read only (core.Estimator.state_view: no copies;
        through :attr:`estimate` for a filter without it)."""
        view = getattr(self.orbit, "state_view", None)
        if view is None:
            est = self.orbit.estimate
            return est.t_s, est.x, est.P
        return view()

    def _update_orbit(self, m: Measurement) -> None:
        if m.sensor_id == "nav_camera":
            est = self.attitude.estimate
            self.orbit.set_attitude(self.attitude.q_i_b, est.P[:3, :3])
        t = time_key(m)
        # what the filter will not reject outright (a future sample must not move its time)
        if m.valid and np.isfinite(np.sum(m.value)) and not beyond_clock(t, self._now):
            self._predict_orbit_to(t)  # thrust changes in between, each from its own time
        self.orbit.update(m, u=self._u(self._throttle_at(t)))

    def _update_link(self, m: Measurement) -> None:
        """The C/N0 offset on a downlink C/N0 sample: the model's prediction at the estimated
        range and pointing (the attitude filter's now, the orbit filter's position carried to
        the sample's time) set first (estimation.link.Cn0OffsetFilter)."""
        t = time_key(m)
        if math.isfinite(t) and not beyond_clock(t, self._now):
            r, _, _, _, _ = self._orbit_at(t)
            to_earth = self.design.ephemeris.r_earth_sun_i(t) - r
            range_m = float(np.sqrt(to_earth @ to_earth))
            P_att = self.attitude.state_view()[2][:3, :3]
            target_b = Q.rotate_inverse(self.attitude.q_i_b, to_earth / range_m)
            d = self.design
            dist = L.cn0_distribution(d.link, range_m, P_att, d.antenna.boresight_b, target_b)
            self.link.set_prediction(dist.mean_dbhz, L.pointing_var_db2(dist))
        self.link.update(m)

    def _commit_orbit(self, t_s: float) -> None:
        t_commit = t_s - self._orbit_lag_s
        if t_commit - self.orbit.t_s >= self._orbit_commit_s:
            self._predict_orbit_to(t_commit)

    def _orbit_at(
        self, t_s: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(r_sc, v_sc, r_sb, v_sb) heliocentric at ``t_s`` by a second-order Taylor step from
        the orbit filter's time (module docstring), and the filter's (r, v) covariance at its
        own time (not grown over the at most ~11 s of the step: a tenth of a percent). New
        arrays (the covariance a view of the filter's, to be copied).

        The step in plain floats, element by element the arithmetic of
        :meth:`_orbit_at_reference` (numpy's elementwise operations round as Python's); the
        three dot products stay numpy's (BLAS sums in its own order)."""
        t_f, x, P = self._orbit_state()
        dt = t_s - t_f
        r, v = x[0:3], x[3:6]
        if x.size >= 12:
            r_sb, v_sb = x[6:9], x[9:12]
        else:
            r_sb, v_sb = self.design.ephemeris.small_body_state_i(t_f)
        if not dt > 0.0:
            return np.array(r), np.array(v), np.array(r_sb), np.array(v_sb), P[:6, :6]
        d = r - r_sb
        s_sun = float(r @ r) ** 1.5
        s_sb = float(d @ d) ** 1.5
        s_b = float(r_sb @ r_sb) ** 1.5
        gm_sun, gm_sb, mass = -GM_SUN_M3_S2, self.design.gm_small_body_m3_s2, self.mass_kg
        rl, vl, dl = r.tolist(), v.tolist(), d.tolist()
        rbl, vbl = r_sb.tolist(), v_sb.tolist()
        fl = self._thrust_i().tolist()
        out_r, out_v, out_rb, out_vb = [], [], [], []
        for i in range(3):  # each operation as numpy's, in its order (left to right)
            a = gm_sun * rl[i] / s_sun
            a = a - gm_sb * dl[i] / s_sb
            a = a + fl[i] / mass
            out_r.append(rl[i] + vl[i] * dt + 0.5 * a * dt * dt)
            out_v.append(vl[i] + a * dt)
            a_b = gm_sun * rbl[i] / s_b
            out_rb.append(rbl[i] + vbl[i] * dt + 0.5 * a_b * dt * dt)
            out_vb.append(vbl[i] + a_b * dt)
        return (
            np.array(out_r),
            np.array(out_v),
            np.array(out_rb),
            np.array(out_vb),
            P[:6, :6],
        )

    def _orbit_at_reference(
        self, t_s: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_orbit_at` in numpy arrays, from the filter's :attr:`estimate` (the
        reference tests/test_estimator_speed_paths.py pins it to)."""
        est = self.orbit.estimate
        x = est.x
        dt = t_s - est.t_s
        r, v = x[0:3], x[3:6]
        if x.size >= 12:
            r_sb, v_sb = x[6:9], x[9:12]
        else:
            r_sb, v_sb = self.design.ephemeris.small_body_state_i(est.t_s)
        if dt > 0.0:
            a = -GM_SUN_M3_S2 * r / float(r @ r) ** 1.5
            d = r - r_sb
            a = a - self.design.gm_small_body_m3_s2 * d / float(d @ d) ** 1.5
            a = a + self._thrust_i() / self.mass_kg
            a_sb = -GM_SUN_M3_S2 * r_sb / float(r_sb @ r_sb) ** 1.5
            r, v = r + v * dt + 0.5 * a * dt * dt, v + a * dt
            r_sb, v_sb = r_sb + v_sb * dt + 0.5 * a_sb * dt * dt, v_sb + a_sb * dt
        return r, v, r_sb, v_sb, est.P[:6, :6]

    def _knowledge(self, t_s: float) -> Knowledge:
        # (a sample within the future tolerance may have carried the attitude just past t_s:
        # it is read where it is)
        t_att = max(t_s, self.attitude.t_s)
        peek = getattr(self.attitude, "peek_attitude", None)
        pending = [
            m for m in self._held if m.sensor_id == "gyro" and self._usable(m.valid, m.t_s, m.value)
        ]
        if pending:  # the held gyro samples carry a copy of the attitude to now
            q, P_att = self.attitude.peek_attitude(
                t_att,
                np.array([m.t_s for m in pending]),
                np.array([m.value for m in pending]),
            )
        elif peek is None:
            att = self.attitude.peek(t_att)
            q, P_att = np.array(att.x[:4]), np.array(att.P)
        else:  # the same numbers, without a copy of the filter
            q, P_att = peek(t_att)
        if self._omega_n:
            omega = self._omega_sum / self._omega_n  # the mean rate over the control period
            self._omega_sum = np.zeros(3)
            self._omega_n = 0
        else:
            omega = self.attitude.omega_b
        r, v, r_sb, v_sb, P_orbit = self._orbit_at(t_s)
        innovations: list[Innovation] = [
            *self.attitude.drain(),
            *self.orbit.drain(),
            *self.battery.drain(),
            *(self.link.drain() if self.link is not None else ()),
        ]
        counts = self.counts
        for rec in innovations:
            key = _count_key(rec.sensor_id, rec.reason)
            counts[key] = counts.get(key, 0) + 1
            self._track_gating(rec)
        return Knowledge(
            t_s=t_s,
            source=self.label,
            q_i_b=q,
            omega_b=np.asarray(omega, dtype=float),
            wheel_speeds_rad_s=self._wheel_speeds.copy(),
            r_sc_sun_i=r,
            v_sc_sun_i=v,
            r_sb_sun_i=r_sb,
            v_sb_sun_i=v_sb,
            r_earth_sun_i=self.design.ephemeris.r_earth_sun_i(t_s),
            soc=self.battery.mean_soc,
            mass_kg=self.mass_kg,
            data_stored_bytes=self._data_stored,
            sep_propellant_kg=self._propellant,
            gyro_bias_rad_s=np.array(self.attitude.bias_rad_s),
            P_attitude=P_att,
            P_orbit=np.array(P_orbit),
            soc_sigma=self.battery.mean_soc_sigma,
            innovations=tuple(innovations),
            health={**self._health, **dict.fromkeys(self.excluded, "excluded")},
            cn0_offset_db=self.link.offset_db if self.link is not None else None,
            cn0_offset_sigma_db=self.link.sigma_db if self.link is not None else None,
        )

    def _track_gating(self, rec: Innovation) -> None:
        """A sensor whose updates the gate has refused ``suspect_after_gated`` times in a row is
        marked "suspect" in Knowledge.health until one passes again. A filter that gates out
        every sample of a sensor is either protecting itself from a faulty sensor or has lost
        track of the truth (after a gyro bias jump, say): which one is for the detectors and the
        executive to decide; this only says that it is happening."""
        sid = rec.sensor_id
        if rec.accepted and rec.nu.size:
            self._gated_in_row[sid] = 0
            self._health.pop(sid, None)
        elif rec.reason == "gated":
            n = self._gated_in_row.get(sid, 0) + 1
            self._gated_in_row[sid] = n
            if n >= self.estimation.suspect_after_gated:
                self._health[sid] = "suspect"


def _periodic_sensors(design) -> dict[str, tuple[float, float]]:
    """The sensors that report every period whatever the geometry, with ``(period, latency)``
    [s]: the gyro, the enabled star trackers, the sun sensors, each battery's current and
    voltage, each wheel's tachometer (the radiometric link reports in passes and the camera when
    the body is in view: their gaps are not silence)."""
    ns = design.sensors

    def pl(cfg) -> tuple[float, float]:
        return float(cfg.period_s), float(getattr(cfg, "latency_s", 0.0))

    out = {"gyro": pl(ns.gyro)}
    for st in design.star_trackers:
        if st.enabled:
            out[st.name] = pl(getattr(ns, st.name, ns.star_tracker_1))
    for face in design.sun_sensor_normals_b:
        out[f"sun_sensor_{face}"] = pl(ns.sun_sensors)
    for k in range(1, int(ns.battery_count) + 1):
        out[f"battery_current_{k}"] = pl(ns.battery_current)
        out[f"battery_voltage_{k}"] = pl(ns.battery_voltage)
    for k in range(1, int(ns.wheel_count) + 1):
        out[f"wheel_tach_{k}"] = pl(ns.wheel_tach)
    return out


def _reading(m: Measurement) -> float | None:
    """The one finite number a valid housekeeping reading holds, or None."""
    v = m.value
    if type(v) is np.ndarray and v.dtype == _FLOAT64 and v.shape == (1,):  # every sensor's
        x = float(v[0])
        return x if m.valid and math.isfinite(x) else None
    try:
        v = np.asarray(m.value, dtype=float)
    except (TypeError, ValueError):
        return None
    if not m.valid or v.size != 1 or not math.isfinite(float(v.flat[0])):
        return None
    return float(v.flat[0])


#: The sensor groups whose samples are decimated (EstimatedKnowledge._slot).
_DECIMATED = ("star_tracker", "sun_sensor")
#: The sensor groups of the attitude filter (held back by its lag).
_ATTITUDE = ("gyro", "star_tracker", "sun_sensor")
#: The kinds of EstimatedKnowledge._runs.
_RUN_DECIMATED, _RUN_ROW = "decimated", "row"


def _as_list(a) -> list | Sequence:
    """A column as a list (numpy's scalars cost ~0.1 us a read); a list as it is."""
    return a.tolist() if type(a) is np.ndarray else a


def _finite_sum(value) -> bool:
    """Whether the sum of ``value`` is finite (no NaN or infinity in it)."""
    if type(value) is np.ndarray and value.dtype == _FLOAT64:  # the same sum, without np.sum
        return math.isfinite(float(value.sum()))
    return bool(np.isfinite(np.sum(value)))


_FLOAT64 = np.dtype(np.float64)


#: sensor id -> :func:`_unit_index` (the routing loop reads four tachometers a second).
_WHEELS: dict[str, int] = {}


def _unit_index(sensor_id: str) -> int:
    """0-based unit of ``<sensor>_<k>`` (wheel_tach_3 -> 2, battery_current_1 -> 0; -1 for an
    id that names none)."""
    tail = sensor_id.rsplit("_", 1)[-1]
    return int(tail) - 1 if tail.isdigit() else -1


def _order_key(m: Measurement) -> tuple[float, int]:
    """Time of validity (a bad time first, to be rejected), and at one time the gyro first (it
    carries the attitude to that time, where the other updates then act)."""
    return (time_key(m), 0 if m.sensor_id == "gyro" else 1)


class _GyroList:
    """The gyro Measurements of one step in the update loop's order (sorted by
    :func:`_order_key`), handed over by :meth:`take`."""

    __slots__ = ("_rows",)

    def __init__(self, rows: list[Measurement]) -> None:
        self._rows = rows

    def take(self, t: float) -> list[Measurement]:
        """The samples not yet taken whose time key is at most ``t``."""
        rows = self._rows
        j = 0
        while j < len(rows) and time_key(rows[j]) <= t:
            j += 1
        out, self._rows = rows[:j], rows[j:]
        return out


class _GyroColumns:
    """The gyro samples of one step as columns (EstimatedKnowledge._gather): times, rates
    (k, 3) and validity, in the update loop's order (by time key, a bad time first as
    -inf, stable), handed over by :meth:`take` as :meth:`EstimatedKnowledge._flush_gyro`
    takes them. A Measurement is made only of an invalid sample (its rejection record)."""

    __slots__ = ("_i", "_keys", "_order", "_parts", "t", "valid", "w")

    def __init__(self, parts: list[tuple]) -> None:
        self._parts = parts
        self._i = 0
        self._order = None
        if not parts:
            self.t = np.zeros(0)
            self.w = np.zeros((0, 3))
            self.valid = np.zeros(0, dtype=bool)
        elif len(parts) == 1:
            self.t, self.w, self.valid, _ = parts[0]
        else:
            self.t = np.concatenate([p[0] for p in parts])
            self.w = np.concatenate([p[1] for p in parts])
            self.valid = np.concatenate([p[2] for p in parts])
        t = self.t
        keys = np.where(np.isfinite(t), t, -math.inf)
        if keys.size > 1 and not bool(np.all(keys[1:] >= keys[:-1])):
            self._order = order = np.argsort(keys, kind="stable")  # as sorted(): stable
            keys, self.t, self.w, self.valid = (
                keys[order],
                t[order],
                self.w[order],
                self.valid[order],
            )
        self._keys = keys

    def _source(self, k: int) -> Measurement:
        """The Measurement of sample ``k`` (of the sorted order)."""
        if self._order is not None:
            k = int(self._order[k])
        for _, _, _, src in self._parts:
            n = len(src[1]) if type(src) is tuple else len(src)
            if k < n:
                return src[0][int(src[1][k])] if type(src) is tuple else src[k]
            k -= n
        raise IndexError(k)

    def take(self, t: float) -> tuple | None:
        """``(times, rates, invalid Measurements)`` of the valid samples not yet taken whose
        time key is at most ``t`` (None if there is none of either)."""
        i = self._i
        j = int(np.searchsorted(self._keys, t, side="right")) if t < math.inf else self._keys.size
        if j <= i:
            return None
        self._i = j
        valid = self.valid[i:j]
        if bool(valid.all()):
            return self.t[i:j], self.w[i:j], ()
        invalid = [self._source(k) for k in range(i, j) if not valid[k - i]]
        keep = np.flatnonzero(valid) + i
        return self.t[keep], self.w[keep], invalid


def _rates(w, ndim: int = 1) -> bool:
    """Whether ``w`` is a float64 array of gyro rates: (3,) (``ndim`` 1) or (k, 3)."""
    return type(w) is np.ndarray and w.dtype == np.float64 and w.ndim == ndim and w.shape[-1] == 3


def estimated_knowledge(design, config: OnboardConfig, initial: InitialKnowledge):
    """The default onboard knowledge source (a knowledge factory for
    awareness.harness.runner.simulate): the filters chosen in ``config.estimation``, built
    from ``design`` (the spacecraft and its sensors as specified, the ephemerides it carries),
    starting at ``config.t0_s`` from the uplinked ``initial`` knowledge."""
    from awareness.onboard.estimation.attitude import AttitudeMEKF, AttitudeUKF
    from awareness.onboard.estimation.battery import CoulombCountingSoC
    from awareness.onboard.estimation.orbit import (
        OrbitProcessNoise,
        orbit_filter_from_design,
        prior_with_ephemeris,
    )

    est = config.estimation
    t0_s = float(config.t0_s)
    ns = design.sensors
    gate = est.gate_probability
    att_cls = AttitudeMEKF if est.attitude_filter == "mekf" else AttitudeUKF
    attitude = att_cls.from_design(
        design,
        ns.gyro,
        t0_s,
        initial.q_i_b,
        sigma_attitude0_rad=initial.attitude_sigma_rad,
        sun_fov_half_angle_rad=math.radians(ns.sun_sensors.fov_half_angle_deg),
        gate_probability=gate,
    )
    x_sc = np.concatenate([initial.r_sc_sun_i, initial.v_sc_sun_i])
    P_sc = np.diag([initial.position_sigma_m**2] * 3 + [initial.velocity_sigma_m_s**2] * 3)
    x0, P0 = prior_with_ephemeris(
        design.ephemeris,
        t0_s,
        x_sc,
        P_sc,
        sigma_sb_r_m=max(design.small_body_sigma_m, 1e-3),
        sigma_sb_v_m_s=max(design.small_body_sigma_m_s, 1e-9),
    )
    noise = OrbitProcessNoise(
        psd_srp_m2_s3=0.0,  # the SRP: the cannonball in the mean model, its error a state
        sigma_thrust_frac=est.thrust_error_fraction,
        srp_cross_fraction=est.srp_cross_fraction,
        srp_sigma_frac=est.srp_sigma_fraction,
        srp_correlation_s=est.srp_correlation_s,
        sigma_thrust_limited_frac=est.thrust_limited_fraction,
    )
    orbit = orbit_filter_from_design(
        est.orbit_filter,
        design,
        design.ephemeris,
        design.gm_small_body_m3_s2,
        t0_s,
        x0,
        P0,
        process_noise=noise,
        gate_probability=gate,
    )
    battery = CoulombCountingSoC.from_design(
        design,
        ns,
        t0_s,
        initial.soc,
        sigma_soc0=initial.soc_sigma,
        resistance_rel_sigma=est.battery_resistance_rel_sigma,
        gate_probability=gate,
    )
    link = L.Cn0OffsetFilter(t0_s, gate_probability=gate)
    return EstimatedKnowledge(design, est, initial, attitude, orbit, battery, link)
