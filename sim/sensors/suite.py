"""The sensor suite of one run: builds every sensor and samples those due at each tick.

Scheduling uses integer ticks of the attitude step, never accumulated floating time: sensor ``s``
with period ``k_s`` ticks is due at tick ``n`` when ``n % k_s == 0``, where
``n = round((t_s - t0_s) / attitude_dt_s)`` (``t0_s``: the first time sampled, unless given).
``t_s`` must lie on that grid (within 1e-6 of a step); every period must be a whole multiple of
the attitude step. All sensors are therefore due at the first tick.

Each sensor draws only from ``seeds.generator(sensor.name)``, so adding or removing a sensor
(e.g. ``star_tracker_2``) leaves every other sensor's stream unchanged.
"""

from __future__ import annotations

from typing import Any

from sim.models.interfaces import Measurement, MeasurementBlock
from sim.seeding import RunSeeds
from sim.sensors.attitude_sensors import (
    SUN_SENSOR_FACES,
    Gyro,
    StarTracker,
    SunSensor,
    WheelTachometer,
)
from sim.sensors.base import Sensor
from sim.sensors.comms_sensors import DownlinkCn0
from sim.sensors.config import SensorsConfig
from sim.sensors.groups import ScalarGroup, groupable
from sim.sensors.nav_sensors import NavCamera, Radiometric
from sim.sensors.power_sensors import TelemetrySensor

__all__ = ["SensorSuite", "sensor_names"]


def sensor_names(config: SensorsConfig) -> list[str]:
    """Names of the sensors a suite built from ``config`` has, in sampling order."""
    return [s[0] for s in _specs(config)]


def _specs(c: SensorsConfig) -> list[tuple[str, Any]]:
    """(name, factory(rng) -> Sensor) for every sensor of the config, in sampling order."""
    out: list[tuple[str, Any]] = []
    for name, st in (("star_tracker_1", c.star_tracker_1), ("star_tracker_2", c.star_tracker_2)):
        if st.enabled:
            out.append((name, lambda rng, n=name, st=st: StarTracker(n, st, rng)))
    out.append(("gyro", lambda rng: Gyro("gyro", c.gyro, rng)))
    for face, normal in SUN_SENSOR_FACES.items():
        n = f"sun_sensor_{face}"
        out.append((n, lambda rng, n=n, normal=normal: SunSensor(n, normal, c.sun_sensors, rng)))
    for k, array in enumerate(c.array_names):
        for typ, cfg in (("array_current", c.array_current), ("array_voltage", c.array_voltage)):
            n = f"{typ}_{array}"
            out.append((n, lambda rng, n=n, t=typ, g=cfg, k=k: TelemetrySensor(n, t, g, rng, k)))
    out.append(
        (
            "bus_voltage",
            lambda rng: TelemetrySensor("bus_voltage", "bus_voltage", c.bus_voltage, rng),
        )
    )
    for k in range(c.battery_count):
        for typ in ("battery_current", "battery_voltage", "battery_temperature"):
            n = f"{typ}_{k + 1}"
            cfg = getattr(c, typ)
            out.append((n, lambda rng, n=n, t=typ, g=cfg, k=k: TelemetrySensor(n, t, g, rng, k)))
    for k in range(c.wheel_count):
        n = f"wheel_tach_{k + 1}"
        out.append((n, lambda rng, n=n, k=k: WheelTachometer(n, k, c.wheel_tach, rng)))
    out.append(
        (
            "data_stored",
            lambda rng: TelemetrySensor("data_stored", "data_stored", c.data_stored, rng),
        )
    )
    out.append(("radiometric", lambda rng: Radiometric("radiometric", c.radiometric, rng)))
    out.append(("nav_camera", lambda rng: NavCamera("nav_camera", c.nav_camera, rng)))
    out.append(("downlink_cn0", lambda rng: DownlinkCn0("downlink_cn0", c.downlink_cn0, rng)))
    return out


class SensorSuite:
    """All sensors of a run.

    ``SensorSuite(config, seeds, attitude_dt_s=0.1, t0_s=None, grouped=True)``;
    ``.components`` maps name -> sensor (the World merges it into ``world.components``);
    ``.sample(state, t_s)`` returns the Measurements due at ``t_s``, in the suite's fixed order
    (:func:`sensor_names`). ``grouped``: consecutive scalar sensors of one period are sampled
    together (sim.sensors.groups.ScalarGroup: the same Measurements, bit for bit, for a
    fraction of the cost); False samples each on its own (the reference the tests pin it to).
    """

    def __init__(
        self,
        config: SensorsConfig | None,
        seeds: RunSeeds,
        attitude_dt_s: float = 0.1,
        t0_s: float | None = None,
        grouped: bool = True,
    ) -> None:
        config = SensorsConfig() if config is None else config
        if not isinstance(config, SensorsConfig):
            raise ValueError(f"config: must be a SensorsConfig, got {type(config).__name__}")
        if not isinstance(seeds, RunSeeds):
            raise ValueError(f"seeds: must be a RunSeeds, got {type(seeds).__name__}")
        if not attitude_dt_s > 0.0:
            raise ValueError(f"attitude_dt_s: must be > 0, got {attitude_dt_s!r}")
        self.config = config
        self.attitude_dt_s = float(attitude_dt_s)
        self.t0_s = t0_s
        self.components: dict[str, Sensor] = {}
        self._every: list[tuple[int, Sensor]] = []
        for name, make in _specs(config):
            sensor = make(seeds.generator(name))
            k = round(sensor.period_s / self.attitude_dt_s)
            if k < 1 or abs(k * self.attitude_dt_s - sensor.period_s) > 1e-9 * max(
                1.0, sensor.period_s
            ):
                raise ValueError(
                    f"{name}.period_s: must be a whole multiple of attitude_dt_s "
                    f"({self.attitude_dt_s} s), got {sensor.period_s}"
                )
            self.components[name] = sensor
            self._every.append((k, sensor))
        if grouped:
            self._every = _grouped(self._every)
        self._groups = [x for _, x in self._every if isinstance(x, ScalarGroup)]
        self._last_tick: int | None = None  # the last tick of sample_items or a history
        self._last_due_tick: int | None = None  # ... of sample_items or sample_due
        if t0_s is not None:
            self._set_t0(float(t0_s))

    @property
    def schedule(self) -> list[tuple[int, Sensor | ScalarGroup]]:
        """``(period in attitude ticks, sensor or group of sensors)``, in sampling order (a
        group's ``sample`` gives a list of Measurements, a sensor's one or None)."""
        return list(self._every)

    def _set_t0(self, t0_s: float) -> None:
        self.t0_s = t0_s
        for sensor in self.components.values():
            sensor.t0_s = t0_s  # drift_start_s is counted from the start of the run
        for _, x in self._every:
            if isinstance(x, ScalarGroup):
                x.set_t0(t0_s)

    def tick_of(self, t_s: float) -> int:
        """The integer tick of ``t_s`` (sets ``t0_s`` on first use)."""
        if self.t0_s is None:
            self._set_t0(float(t_s))
        x = (t_s - self.t0_s) / self.attitude_dt_s
        n = round(x)
        if abs(x - n) > 1e-6:
            raise ValueError(
                f"t_s={t_s!r} is not on the attitude grid t0_s + n * {self.attitude_dt_s} "
                f"(t0_s={self.t0_s})"
            )
        return n

    def history_items(
        self,
        state: Any,
        q_rows: Any,
        omega_rows: Any,
        t0_s: float,
        ticks: range,
        only: list[tuple[int, Sensor]],
        u_sun_rows: Any = None,
    ) -> list[MeasurementBlock]:
        """The samples of the attitude-only sensors ``only`` (gyro, star trackers) due at the
        past ``ticks`` of a stretch, one MeasurementBlock per sensor (sensor by sensor, not in
        tick order: what the runner hands on, without a Python object per report). Row ``j``
        of ``q_rows``, ``omega_rows`` and ``u_sun_rows`` (the Sun direction in body axes of the
        row's power step; None: the state's for all) is tick ``ticks[j]``, at time
        ``t0_s + tick * dt``; the last may be the world as it is now."""
        dt = self.attitude_dt_s
        times = [t0_s + n * dt for n in ticks]
        if self._last_tick is not None and ticks[0] <= self._last_tick:
            raise ValueError(f"tick {ticks[0]} is not after the last sampled tick")
        out: list[MeasurementBlock] = []
        n_rows = len(ticks)
        for k, sensor in only:
            if not sensor.attitude_only:
                raise ValueError(f"{sensor.name}: reads more than the attitude (no history)")
            if k == 1:  # every row: slices, no copies
                at = times
                q, w = q_rows[:n_rows], omega_rows[:n_rows]
                u = None if u_sun_rows is None else u_sun_rows[:n_rows]
            else:
                due = [j for j, n in enumerate(ticks) if n % k == 0]
                if not due:
                    continue
                at = [times[j] for j in due]
                q, w = q_rows[due], omega_rows[due]
                u = None if u_sun_rows is None else u_sun_rows[due]
            out.append(sensor.sample_block(q, w, at, state, u))
        self._last_tick = ticks[-1]
        return out

    def sample(
        self, state: Any, t_s: float, only: list[tuple[int, Sensor]] | None = None
    ) -> list[Measurement]:
        """Measurements of the sensors due at ``t_s`` (each sensor at most once per tick), in
        the suite's order; ``only``: a sub-list of :attr:`schedule` to consider (the caller
        knows no other sensor is due then)."""
        out: list[Measurement] = []
        for x in self.sample_items(state, t_s, only):
            if type(x) is MeasurementBlock:
                out += x
            else:
                out.append(x)
        return out

    def sample_items(
        self, state: Any, t_s: float, only: list[tuple[int, Sensor]] | None = None
    ) -> list[Measurement | MeasurementBlock]:
        """:meth:`sample` with each group's reports as one MeasurementBlock."""
        n = self.tick_of(t_s)
        if self._last_tick is not None and n <= self._last_tick:
            if n == self._last_tick:
                return []
            raise ValueError(f"t_s={t_s!r} is earlier than the last sampled tick")
        if self._last_due_tick is not None and n <= self._last_due_tick:
            raise ValueError(f"t_s={t_s!r} is not after the last sampled tick")
        self._last_tick = self._last_due_tick = n
        return self._due(state, t_s, n, self._every if only is None else only)

    def sample_due(
        self, state: Any, t_s: float, sensors: list[tuple[int, Sensor]]
    ) -> list[Measurement | MeasurementBlock]:
        """:meth:`sample_items` for ``sensors`` alone (those that read more than the attitude),
        while the others' rows up to ``t_s`` may still be sampled later from a history."""
        n = self.tick_of(t_s)
        if self._last_due_tick is not None and n <= self._last_due_tick:
            raise ValueError(f"t_s={t_s!r} is not after the last sampled tick")
        self._last_due_tick = n
        return self._due(state, t_s, n, sensors)

    def hold_due(
        self, state: Any, t_s: float, sensors: list[tuple[int, Sensor]]
    ) -> list[Measurement]:
        """:meth:`sample_due`, the groups' samples held for :meth:`flush_groups` (one compiled
        pass over many times: for a caller that does not read them at once); the samples of
        the other sensors due are returned."""
        n = self.tick_of(t_s)
        if self._last_due_tick is not None and n <= self._last_due_tick:
            raise ValueError(f"t_s={t_s!r} is not after the last sampled tick")
        self._last_due_tick = n
        return self._due(state, t_s, n, sensors, hold=True)  # type: ignore[return-value]

    def flush_groups(self) -> list[MeasurementBlock]:
        """The groups' held samples (:meth:`hold_due`), a MeasurementBlock per group."""
        return [g.flush() for g in self._groups if g._held]

    def holding(self) -> bool:
        """Whether some group holds samples (:meth:`flush_groups` would return some)."""
        return any(g._held for g in self._groups)

    @staticmethod
    def _due(
        state: Any, t_s: float, n: int, sensors, hold: bool = False
    ) -> list[Measurement | MeasurementBlock]:
        """The samples of ``sensors`` due at tick ``n`` (``hold``: the groups' held)."""
        out: list[Measurement | MeasurementBlock] = []
        for k, sensor in sensors:
            if n % k == 0:
                if isinstance(sensor, ScalarGroup):
                    if hold:
                        sensor.hold(state, t_s)
                    else:
                        out.append(sensor.sample_block(state, t_s))
                else:
                    m = sensor.sample(state, t_s)
                    if m is not None:
                        out.append(m)
        return out


def _grouped(every: list[tuple[int, Sensor]]) -> list[tuple[int, Sensor | ScalarGroup]]:
    """``every`` with each run of consecutive groupable sensors of one period and kind (two or
    more) replaced by their ScalarGroup: the order of the Measurements is unchanged."""
    out: list[tuple[int, Sensor | ScalarGroup]] = []
    run: list[Sensor] = []
    k_run = None

    def close() -> None:
        if len(run) > 1:
            out.append((k_run, ScalarGroup(list(run))))
        else:
            out.extend((k_run, s) for s in run)
        run.clear()

    for k, sensor in every:
        kind = groupable(sensor)
        if run and (kind is None or k != k_run or kind != groupable(run[0])):
            close()
        if kind is None:
            out.append((k, sensor))
        else:
            run.append(sensor)
            k_run = k
    close()
    return out
