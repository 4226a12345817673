"""Sensor parameters: frozen dataclasses with defaults and their sources.

Every figure that comes from ``../shared/REFERENCE-PARAMETERS.md`` (the MuSCAT DART mission file)
says so; every other figure is marked *assumed* with the reasoning, or cites its textbook.

``SensorsConfig.from_dict(table, path="sensors")`` builds the whole set from nested dicts (a
``[sensors]`` table of a scenario) and raises ``ValueError`` naming the dotted field
(``sensors.gyro.sigma_v_rad_sqrt_s: must be >= 0, got -1.0``).

Validation messages of the dataclasses start with the field name (``"period_s: must be > 0"``)
so that :func:`_build` can prefix the dotted path of the table it came from.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from typing import Any

from sim.models.constants import DAY_S

__all__ = [
    "DownlinkCn0Config",
    "GyroConfig",
    "NavCameraConfig",
    "RadiometricConfig",
    "SensorsConfig",
    "StarTrackerConfig",
    "SunSensorsConfig",
    "TelemetryConfig",
    "WheelTachConfig",
]

_SQRT_HALF = math.sqrt(0.5)


def _finite(obj: Any, name: str) -> float:
    v = getattr(obj, name)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{name}: must be a finite number, got {v!r}")
    return float(v)


def _positive(obj: Any, name: str) -> None:
    if not _finite(obj, name) > 0.0:
        raise ValueError(f"{name}: must be > 0, got {getattr(obj, name)!r}")


def _nonneg(obj: Any, name: str) -> None:
    if not _finite(obj, name) >= 0.0:
        raise ValueError(f"{name}: must be >= 0, got {getattr(obj, name)!r}")


def _in_range(obj: Any, name: str, lo: float, hi: float, lo_open: bool = False) -> None:
    v = _finite(obj, name)
    if v < lo or v > hi or (lo_open and v == lo):
        op = "(" if lo_open else "["
        raise ValueError(f"{name}: must be in {op}{lo}, {hi}], got {v!r}")


def _vector(obj: Any, name: str, n: int, unit_norm: bool = False) -> None:
    v = getattr(obj, name)
    try:
        vals = tuple(float(x) for x in v)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: must be {n} numbers, got {v!r}") from exc
    if len(vals) != n or not all(math.isfinite(x) for x in vals):
        raise ValueError(f"{name}: must be {n} finite numbers, got {v!r}")
    norm = math.sqrt(sum(x * x for x in vals))
    if unit_norm and abs(norm - 1.0) > 1e-6:
        raise ValueError(f"{name}: must be a unit quaternion (norm 1 within 1e-6), norm is {norm}")
    object.__setattr__(obj, name, vals)


def _rate(obj: Any) -> None:
    _positive(obj, "period_s")
    _nonneg(obj, "latency_s")


@dataclass(frozen=True)
class StarTrackerConfig:
    """One star tracker. Sensor axes: boresight along sensor +z.

    Defaults: noise 2e-4 rad (1 sigma, cross-boresight), 10 Hz, 90 deg field of view, "blinded
    by the Sun in view": REFERENCE-PARAMETERS (MuSCAT DART file); hence the exclusion half-angle
    of 45 deg (half the FOV). About the boresight the error is several times larger, because the
    roll is estimated from star separations of at most a FOV across (Liebe 2002, "Accuracy
    performance of star trackers - a tutorial", IEEE TAES 38(2), 587-599: roll error about 6-16x
    the cross-boresight error); assumed 8x, i.e. 1.6e-3 rad.
    Mount ``q_b_st`` (scalar-last, ``v_b = R_b_st v_st``): the default is a +90 deg rotation
    about body x, which puts the boresight on body -y, perpendicular to the Sun-facing -z (wings),
    the camera +z and the antenna +x (assumed layout).
    """

    enabled: bool = True
    period_s: float = 0.1
    latency_s: float = 0.0
    sigma_cross_rad: float = 2e-4
    sigma_about_rad: float = 1.6e-3
    exclusion_half_angle_deg: float = 45.0
    q_b_st: tuple[float, ...] = (_SQRT_HALF, 0.0, 0.0, _SQRT_HALF)

    def __post_init__(self) -> None:
        _rate(self)
        _nonneg(self, "sigma_cross_rad")
        _nonneg(self, "sigma_about_rad")
        _in_range(self, "exclusion_half_angle_deg", 0.0, 180.0, lo_open=True)
        _vector(self, "q_b_st", 4, unit_norm=True)


#: Second tracker (off by default): boresight on body -x, the face away from the Earth-pointing
#: antenna (a rotation of -90 deg about body y takes sensor +z to body -x).
_ST2_MOUNT = (0.0, -_SQRT_HALF, 0.0, _SQRT_HALF)


@dataclass(frozen=True)
class GyroConfig:
    """Three-axis rate gyro, body axes (identity mount), Farrenkopf's noise model.

    ``sigma_v_rad_sqrt_s`` (angle random walk): REFERENCE-PARAMETERS gives 9.7e-5 rad/s at 10 Hz
    (MuSCAT DART file), read as the 1-sigma white rate noise of one 0.1 s sample, so
    sigma_v = 9.7e-5 * sqrt(0.1) = 3.07e-5 rad/sqrt(s).
    ``sigma_u_rad_s1p5`` (rate random walk of the bias): sqrt(10) * 1e-10 rad/s^1.5, the value of
    Crassidis & Junkins, *Optimal Estimation of Dynamic Systems*, 2nd ed. 2012, sec. 7.2
    attitude-estimation example (also Markley & Crassidis 2014, sec. 6.4).
    ``initial_bias_rad_s``: fixed part of the initial bias; ``initial_bias_sigma_rad_s``: 1-sigma
    per axis of a random part drawn once from the gyro's generator (0.1 deg/h = 4.85e-7 rad/s, the
    order of the same textbook example).
    ``max_rate_rad_s``: range 400 deg/s (assumed, typical of tactical MEMS/FOG IMUs, e.g. the
    Sensonor STIM300 datasheet). ``lsb_rad_s``: quantisation step, 0 for none.
    """

    period_s: float = 0.1
    latency_s: float = 0.0
    sigma_v_rad_sqrt_s: float = 9.7e-5 * math.sqrt(0.1)
    sigma_u_rad_s1p5: float = math.sqrt(10.0) * 1e-10
    initial_bias_rad_s: tuple[float, ...] = (0.0, 0.0, 0.0)
    initial_bias_sigma_rad_s: float = 4.85e-7
    max_rate_rad_s: float = math.radians(400.0)
    lsb_rad_s: float = 0.0

    def __post_init__(self) -> None:
        _rate(self)
        _nonneg(self, "sigma_v_rad_sqrt_s")
        _nonneg(self, "sigma_u_rad_s1p5")
        _vector(self, "initial_bias_rad_s", 3)
        _nonneg(self, "initial_bias_sigma_rad_s")
        _positive(self, "max_rate_rad_s")
        _nonneg(self, "lsb_rad_s")


@dataclass(frozen=True)
class SunSensorsConfig:
    """Six coarse (cosine) sun sensors, one per body face (+x, -x, +y, -y, +z, -z).

    Output: photocurrent normalised to its value with the Sun on the normal, i.e. ``cos`` of the
    Sun's angle from the normal inside the FOV, 0 outside (or with no sunlight), saturated to
    [0, 1]. Noise 0.5 deg and FOV 60 deg: REFERENCE-PARAMETERS (MuSCAT DART file); read as a
    60 deg half-angle cone (a face-mounted cosine sensor sees a hemisphere at most). The angle
    noise is turned into output noise ``sigma_out = sin(0.5 deg)`` (the slope of cos at 90 deg,
    an upper bound on ``|d cos/d theta| sigma_theta``). A dark sensor reads 0 without noise (no
    photocurrent). Period 1 s (assumed: coarse sensors serve Sun acquisition and the power
    cross-check, which run at about 1 Hz).
    """

    period_s: float = 1.0
    latency_s: float = 0.0
    sigma_deg: float = 0.5
    fov_half_angle_deg: float = 60.0

    def __post_init__(self) -> None:
        _rate(self)
        _nonneg(self, "sigma_deg")
        _in_range(self, "fov_half_angle_deg", 0.0, 90.0, lo_open=True)

    @property
    def sigma_output(self) -> float:
        """1-sigma noise of the normalised output [-]."""
        return math.sin(math.radians(self.sigma_deg))


@dataclass(frozen=True)
class TelemetryConfig:
    """A housekeeping (power) telemetry channel, in the unit of the quantity it reads.

    ``sigma``: 1-sigma white noise; ``min_value``/``max_value``: ADC full scale (saturation);
    ``lsb``: quantisation step (0 for none). Defaults below in :class:`SensorsConfig` are
    *assumed*: typical of 12-bit housekeeping ADCs with a few LSB of noise (about 0.1-1 % of
    full scale), in line with the "1 % / 10 mV class" figures of spacecraft power telemetry.
    """

    sigma: float
    min_value: float
    max_value: float
    period_s: float = 1.0
    latency_s: float = 0.0
    lsb: float = 0.0

    def __post_init__(self) -> None:
        _rate(self)
        _nonneg(self, "sigma")
        _finite(self, "min_value")
        _finite(self, "max_value")
        if not self.max_value > self.min_value:
            raise ValueError(
                f"max_value: must be > min_value ({self.min_value}), got {self.max_value!r}"
            )
        _nonneg(self, "lsb")


@dataclass(frozen=True)
class WheelTachConfig:
    """Reaction-wheel tachometer, one per wheel, speed relative to the body [rad/s].

    Noise 0.1 rpm (assumed: Hall/encoder tachometers of small wheels resolve about 0.1 rpm).
    Saturation at the wheel's 6500 rpm (REFERENCE-PARAMETERS, MuSCAT DART file). Period 1 s
    (assumed: momentum management).
    """

    period_s: float = 1.0
    latency_s: float = 0.0
    sigma_rpm: float = 0.1
    max_speed_rpm: float = 6500.0
    lsb_rpm: float = 0.0

    def __post_init__(self) -> None:
        _rate(self)
        _nonneg(self, "sigma_rpm")
        _positive(self, "max_speed_rpm")
        _nonneg(self, "lsb_rpm")


@dataclass(frozen=True)
class RadiometricConfig:
    """Two-way range and range-rate (Doppler) from one ground station, during passes.

    1 m range and 0.1 mm/s range-rate (60 s Doppler count) are the usual DSN X-band figures
    (Thornton & Border 2003, *Radiometric Tracking Techniques for Deep-Space Navigation*, JPL
    DESCANSO Monograph 1, ch. 3-4). Station at the Earth's centre (simplification: no station
    offset, rotation or elevation mask). Passes: one per day, ``pass_duration_h`` long, starting
    ``pass_start_hour_tdb`` hours after TDB midnight (assumed: one 8 h DSN track per day).
    ``light_time``: "two_way" (light-time solution of both legs) or "none" (instantaneous
    geometric range, for quick studies).
    """

    period_s: float = 60.0
    latency_s: float = 0.0
    sigma_range_m: float = 1.0
    sigma_range_rate_m_s: float = 1e-4
    pass_start_hour_tdb: float = 0.0
    pass_duration_h: float = 8.0
    light_time: str = "two_way"

    def __post_init__(self) -> None:
        _rate(self)
        _nonneg(self, "sigma_range_m")
        _nonneg(self, "sigma_range_rate_m_s")
        _in_range(self, "pass_start_hour_tdb", 0.0, 24.0)
        _in_range(self, "pass_duration_h", 0.0, 24.0)
        if self.light_time not in ("two_way", "none"):
            raise ValueError(
                f"light_time: must be one of ['two_way', 'none'], got {self.light_time!r}"
            )

    def in_pass(self, t_s: float) -> bool:
        """True when ``t_s`` [s TDB since J2000] is inside a pass (J2000.0 is 12:00 TDB)."""
        sod = (t_s + 0.5 * DAY_S) % DAY_S  # seconds since TDB midnight
        return (sod - self.pass_start_hour_tdb * 3600.0) % DAY_S < self.pass_duration_h * 3600.0


@dataclass(frozen=True)
class NavCameraConfig:
    """Navigation camera: unit line of sight to the small body's centroid, camera axes.

    Boresight along camera +z; mount ``q_b_cam`` identity by default, so the boresight is body
    +z (the face away from the Sun-facing wings, so the body is seen lit at low phase; assumed).
    Noise 20 urad per axis (assumed: 0.1-pixel centroiding with a 200 urad pixel). FOV half-angle
    10 deg (assumed); no measurement when the body is outside it or the Sun inside it. Period
    60 s (assumed: optical-navigation images are minutes apart), latency 1 s (image processing).
    """

    period_s: float = 60.0
    latency_s: float = 1.0
    sigma_rad: float = 2e-5
    fov_half_angle_deg: float = 10.0
    q_b_cam: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        _rate(self)
        _nonneg(self, "sigma_rad")
        _in_range(self, "fov_half_angle_deg", 0.0, 90.0, lo_open=True)
        _vector(self, "q_b_cam", 4, unit_norm=True)


@dataclass(frozen=True)
class DownlinkCn0Config:
    """Received C/N0 and frame error rate of the downlink, while transmitting.

    C/N0 noise 0.3 dB (assumed: typical of DSN receiver C/N0 estimates over seconds). Frames of
    8920 bits (CCSDS TM frame matching the turbo/RS codes of sim.models.comms). The receiver
    holds lock above ``lock_threshold_dbhz`` (assumed 10 dB-Hz); below, the report is invalid.
    Period 10 s (the comms step of the default scenario).
    """

    period_s: float = 10.0
    latency_s: float = 0.0
    sigma_cn0_db: float = 0.3
    frame_bits: int = 8920
    lock_threshold_dbhz: float = 10.0
    max_cn0_dbhz: float = 120.0

    def __post_init__(self) -> None:
        _rate(self)
        _nonneg(self, "sigma_cn0_db")
        if isinstance(self.frame_bits, bool) or not isinstance(self.frame_bits, int):
            raise ValueError(f"frame_bits: must be a whole number, got {self.frame_bits!r}")
        if self.frame_bits < 1:
            raise ValueError(f"frame_bits: must be >= 1, got {self.frame_bits!r}")
        _finite(self, "lock_threshold_dbhz")
        _positive(self, "max_cn0_dbhz")


@dataclass(frozen=True)
class SensorsConfig:
    """Every sensor of the suite.

    ``array_names``: the solar arrays in the order of ``TruthState.array_*`` (the scenario's
    ``spacecraft.arrays``); ``battery_count`` and ``wheel_count`` likewise.
    Telemetry units and assumed defaults: array current A (sigma 0.02, 0..20), array voltage V
    (0.05, 0..60), bus voltage V (0.02, 0..40), battery current A (+ charging; 0.02, -20..20),
    battery voltage V (0.01, 0..40), battery temperature K (0.5, 173.15..373.15).
    """

    star_tracker_1: StarTrackerConfig = field(default_factory=StarTrackerConfig)
    star_tracker_2: StarTrackerConfig = field(
        default_factory=lambda: StarTrackerConfig(enabled=False, q_b_st=_ST2_MOUNT)
    )
    gyro: GyroConfig = field(default_factory=GyroConfig)
    sun_sensors: SunSensorsConfig = field(default_factory=SunSensorsConfig)
    array_current: TelemetryConfig = field(default_factory=lambda: TelemetryConfig(0.02, 0.0, 20.0))
    array_voltage: TelemetryConfig = field(default_factory=lambda: TelemetryConfig(0.05, 0.0, 60.0))
    bus_voltage: TelemetryConfig = field(default_factory=lambda: TelemetryConfig(0.02, 0.0, 40.0))
    battery_current: TelemetryConfig = field(
        default_factory=lambda: TelemetryConfig(0.02, -20.0, 20.0)
    )
    battery_voltage: TelemetryConfig = field(
        default_factory=lambda: TelemetryConfig(0.01, 0.0, 40.0)
    )
    battery_temperature: TelemetryConfig = field(
        default_factory=lambda: TelemetryConfig(0.5, 173.15, 373.15)
    )
    #: The mass memory's fill level [bytes], as its file system counts it: to the byte (sigma
    #: 1 B, so that its covariance is positive), every 10 s (assumed housekeeping rate).
    data_stored: TelemetryConfig = field(
        default_factory=lambda: TelemetryConfig(1.0, 0.0, 1e15, period_s=10.0)
    )
    wheel_tach: WheelTachConfig = field(default_factory=WheelTachConfig)
    radiometric: RadiometricConfig = field(default_factory=RadiometricConfig)
    nav_camera: NavCameraConfig = field(default_factory=NavCameraConfig)
    downlink_cn0: DownlinkCn0Config = field(default_factory=DownlinkCn0Config)
    array_names: tuple[str, ...] = ("body_px", "body_py", "body_mz", "wing_1", "wing_2")
    battery_count: int = 2
    wheel_count: int = 4

    def __post_init__(self) -> None:
        names = self.array_names
        if isinstance(names, str) or not all(isinstance(n, str) and n for n in names):
            raise ValueError(f"array_names: must be a list of non-empty strings, got {names!r}")
        object.__setattr__(self, "array_names", tuple(names))
        if len(set(self.array_names)) != len(self.array_names):
            raise ValueError(f"array_names: must be unique, got {list(self.array_names)}")
        for name in ("battery_count", "wheel_count"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name}: must be a whole number >= 0, got {v!r}")

    @classmethod
    def from_dict(cls, table: dict, path: str = "sensors") -> SensorsConfig:
        """Validate a ``[sensors]`` table (nested dicts); missing fields take the defaults.

        Raises ValueError naming the dotted field (``sensors.gyro.period_s: ...``).
        """
        return _build(cls, table, path)


def _build(cls: type, table: Any, path: str) -> Any:
    if not isinstance(table, dict):
        raise ValueError(f"{path}: expected a table, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ValueError(f"{path}: unknown field(s) {unknown}; allowed: {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    base = cls() if cls is not TelemetryConfig else None
    for name, value in table.items():
        p = f"{path}.{name}"
        hint = hints[name]
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            if hint is TelemetryConfig:
                # Telemetry channels have no class-level defaults: merge over the suite default.
                current = dataclasses.asdict(getattr(base, name))
                if not isinstance(value, dict):
                    raise ValueError(f"{p}: expected a table, got {value!r}")
                value = {**current, **value}
            elif isinstance(value, dict) and base is not None and name.startswith("star_tracker"):
                current = dataclasses.asdict(getattr(base, name))
                value = {**current, **value}
            kwargs[name] = _build(hint, value, p)
        else:
            kwargs[name] = _convert(hint, value, p)
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ValueError(f"{path}.{exc}") from None


def _convert(hint: Any, value: Any, p: str) -> Any:
    if hint is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{p}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{p}: expected a whole number, got {value!r}")
        if not float(value).is_integer():
            raise ValueError(f"{p}: expected a whole number, got {value!r}")
        return int(value)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{p}: expected a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ValueError(f"{p}: expected a string, got {value!r}")
        return value
    if typing.get_origin(hint) is tuple:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{p}: expected a list, got {value!r}")
        (item,) = {a for a in typing.get_args(hint) if a is not Ellipsis}
        return tuple(_convert(item, v, f"{p}[{k}]") for k, v in enumerate(value))
    raise TypeError(f"schema error: no converter for {p} ({hint!r})")  # a bug, not bad input
