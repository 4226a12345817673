"""Scenario files (TOML): schema, validation and loading.

A scenario is validated whole before anything runs. A malformed or out-of-range field raises
:class:`ScenarioError` whose message names the field by its dotted path
(``spacecraft.battery.capacity_wh``) and says what is allowed.

The schema is the set of frozen dataclasses below; each field's metadata gives its bounds or
choices. ``load_scenario(path)`` reads a file, ``default_scenario()`` the packaged default
(``sim/scenarios/default.toml``), ``scenario_from_dict`` a dict (notebooks, campaigns).
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
import types
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from sim.errors import InputError
from sim.models.constants import DAY_S


class ScenarioError(InputError):
    """A scenario field is missing, unknown, of the wrong type or out of range."""


def _f(
    default: Any = dataclasses.MISSING,
    *,
    lo=None,
    hi=None,
    lo_open=False,
    choices=None,
    length=None,
    doc: str = "",
) -> Any:
    meta = {
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "choices": choices,
        "length": length,
        "doc": doc,
    }
    if isinstance(default, list):
        return field(default_factory=lambda d=default: list(d), metadata=meta)
    if isinstance(default, dict):
        return field(default_factory=lambda d=default: dict(d), metadata=meta)
    if dataclasses.is_dataclass(default):
        return field(default_factory=lambda d=default: d, metadata=meta)
    return field(default=default, metadata=meta)


_DURATION = re.compile(r"^\s*([0-9]*\.?[0-9]+)\s*(s|min|m|h|d)?\s*$")
_UNIT_S = {"s": 1.0, None: 1.0, "min": 60.0, "m": 60.0, "h": 3600.0, "d": DAY_S}


def parse_duration_s(value: Any, name: str = "duration") -> float:
    """Seconds from a number of seconds or a string like "90", "30min", "2h", "3d"."""
    if isinstance(value, bool):
        raise ScenarioError(f"{name}: expected seconds or a string like '2h', got {value!r}")
    if isinstance(value, (int, float)):
        seconds = float(value)
    elif isinstance(value, str) and (m := _DURATION.match(value)):
        seconds = float(m.group(1)) * _UNIT_S[m.group(2)]
    else:
        raise ScenarioError(
            f"{name}: expected seconds or a string like '90s', '30min', '2h', '3d', got {value!r}"
        )
    if not math.isfinite(seconds) or seconds < 0.0:
        raise ScenarioError(f"{name}: must be a finite non-negative duration, got {value!r}")
    return seconds


# --- schema -------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSection:
    name: str = _f("default")
    seed: int = _f(1, lo=0)
    epoch_jd_tdb: float = _f(2462931.5, lo=2400000.5, hi=2500000.5, doc="start, JD TDB")
    duration_s: float = _f(DAY_S, lo=0.0, lo_open=True)


@dataclass(frozen=True)
class StepsSection:
    """Rates of the multi-rate loop. Every period is a whole multiple of attitude_s."""

    attitude_s: float = _f(0.1, lo=1e-3, hi=10.0)
    power_s: float = _f(1.0, lo=1e-3, hi=600.0)
    orbit_s: float = _f(10.0, lo=1e-3, hi=3600.0)
    comms_s: float = _f(10.0, lo=1e-3, hi=3600.0)
    record_s: float = _f(10.0, lo=1e-3, hi=86400.0)


@dataclass(frozen=True)
class FidelitySection:
    power: str = _f("high", choices=("low", "high"), doc="solar array and bus")
    battery: str = _f("high", choices=("low", "high"))
    srp: str = _f("nplate", choices=("cannonball", "nplate"))
    gravity_torque: str = _f("cuboid", choices=("none", "cuboid"))


@dataclass(frozen=True)
class SmallBodySection:
    name: str = _f("101955 Bennu")
    a_au: float = _f(1.1263910258948120, lo=0.0, lo_open=True)
    e: float = _f(0.2037450762416414, lo=0.0, hi=0.99)
    i_deg: float = _f(6.0349437702479403, lo=0.0, hi=180.0)
    raan_deg: float = _f(2.060866195696420, lo=-360.0, hi=360.0)
    argp_deg: float = _f(66.22306084084298, lo=-360.0, hi=360.0)
    mean_anomaly_deg: float = _f(101.7039520024729, lo=-360.0, hi=360.0)
    elements_epoch_jd_tdb: float = _f(2455562.5, lo=2400000.5, hi=2500000.5)
    gm_m3_s2: float = _f(4.892, lo=0.0, lo_open=True)
    radius_m: float = _f(245.0, lo=0.0, lo_open=True)
    source: str = _f("")
    # How well the body's orbit is known: each run's truth departs from these elements by a
    # state error drawn at the start with these 1-sigma per axis (0: the elements are the truth);
    # the onboard filters carry the same figures as their prior (assumed: km-class knowledge of
    # a target before optical navigation; Bennu's pre-arrival ephemeris was known to a few km).
    ephemeris_sigma_m: float = _f(1e3, lo=0.0, doc="1-sigma per axis, position at the start")
    ephemeris_sigma_m_s: float = _f(1e-4, lo=0.0, doc="1-sigma per axis, velocity at the start")


@dataclass(frozen=True)
class InitialSection:
    """The state at the start. The spacecraft relative to the small body is either a range,
    a direction and an approach speed (straight in), or in full: ``r_sc_sb_i_m`` and
    ``v_sc_sb_i_m_s`` (J2000 components), which, when given, replace the first three."""

    range_m: float = _f(300e3, lo=1.0, doc="distance from the small body at the start")
    direction_i: list = _f([1.0, 0.2, 0.1], length=3, doc="spacecraft from small body, any norm")
    approach_speed_m_s: float = _f(0.5, lo=0.0, hi=1e4, doc="speed towards the small body")
    r_sc_sb_i_m: list = _f([], doc="spacecraft from small body, J2000 [m] (or leave empty)")
    v_sc_sb_i_m_s: list = _f([], doc="spacecraft velocity relative to the small body [m/s]")
    q_i_b: list = _f([0.0, 0.0, 0.0, 1.0], length=4)
    omega_b_rad_s: list = _f([0.0, 0.0, 0.0], length=3)
    wheel_speeds_rpm: list = _f([0.0, 0.0, 0.0, 0.0])
    soc: float = _f(0.9, lo=0.0, hi=1.0)


@dataclass(frozen=True)
class ArraySection:
    name: str = _f()
    area_m2: float = _f(lo=0.0, lo_open=True)
    normal_b: list = _f(length=3)
    efficiency: float = _f(0.28, lo=0.0, hi=1.0, lo_open=True)
    packing_fraction: float = _f(0.74, lo=0.0, hi=1.0, lo_open=True)
    kind: str = _f("body", choices=("body", "wing"))
    gimbal_axis_b: list = _f([0.0, 1.0, 0.0], length=3)


@dataclass(frozen=True)
class WheelsSection:
    """Reaction wheels. Axes: ``axes_b`` when given (one unit vector per wheel, body axes), else
    1-3 wheels along body x, y, z, 4 in the pyramid, 5 or more on a cone about +z at
    ``pyramid_elevation_deg`` (sim.models.design.wheel_axes_b)."""

    count: int = _f(4, lo=1, hi=8)
    pyramid_elevation_deg: float = _f(35.26438968, lo=0.0, hi=90.0, lo_open=True)
    axes_b: list = _f([], doc="spin axes, [[x, y, z], ...] body axes (default: by count)")
    max_speed_rpm: float = _f(6500.0, lo=0.0, lo_open=True)
    max_torque_nm: float = _f(3.2e-3, lo=0.0, lo_open=True)
    mass_kg: float = _f(0.137, lo=0.0, lo_open=True)
    radius_m: float = _f(0.0215, lo=0.0, lo_open=True)
    viscous_friction_nm_s: float = _f(1e-8, lo=0.0, doc="N m per rad/s")
    power_w: float = _f(2.0, lo=0.0, doc="electrical draw per wheel")


@dataclass(frozen=True)
class ThrustersSection:
    count: int = _f(
        12, choices=(0, 12), doc="0, or 12 in six couples (design.couple_thruster_layout)"
    )
    max_thrust_n: float = _f(0.1, lo=0.0, lo_open=True)
    min_thrust_n: float = _f(1e-3, lo=0.0)
    isp_s: float = _f(700.0, lo=0.0, lo_open=True)
    moment_arm_m: float = _f(0.4, lo=0.0, lo_open=True)


@dataclass(frozen=True)
class SepSection:
    max_thrust_n: float = _f(0.039, lo=0.0, lo_open=True)
    isp_s: float = _f(1495.0, lo=0.0, lo_open=True)
    power_w: float = _f(600.0, lo=0.0)
    gimbal_max_deg: float = _f(5.0, lo=0.0, hi=90.0)
    thrust_axis_b: list = _f([0.0, 0.0, 1.0], length=3)
    propellant_kg: float = _f(12.0, lo=0.0)


@dataclass(frozen=True)
class BatterySection:
    """Each battery: 8s1p Li-ion, first-order Thevenin truth model (sim.models.power.BatteryParams;
    defaults = sim.models.power.PACK_* rounded to 4 digits)."""

    count: int = _f(2, lo=1, hi=16)
    capacity_wh: float = _f(40.0, lo=0.0, lo_open=True)
    eta_charge: float = _f(0.96, lo=0.0, hi=1.0, lo_open=True, doc="LF model (eq:power-charge-lf)")
    eta_discharge: float = _f(0.96, lo=0.0, hi=1.0, lo_open=True, doc="LF model")
    r0_ohm: float = _f(0.3792, lo=0.0, doc="HF: pack series resistance R0")
    r1_ohm: float = _f(0.4916, lo=0.0, doc="HF: pack polarisation resistance R1")
    c1_f: float = _f(266.5, lo=0.0, lo_open=True, doc="HF: pack polarisation capacitance C1")
    coulombic_efficiency: float = _f(
        0.99, lo=0.0, hi=1.0, lo_open=True, doc="HF: charge stored / charge in, on charge"
    )


@dataclass(frozen=True)
class LoadSection:
    name: str = _f()
    power_w: float = _f(lo=0.0)
    on: bool = _f(True)


@dataclass(frozen=True)
class SpacecraftSection:
    wet_mass_kg: float = _f(178.0, lo=0.0, lo_open=True)
    body_dims_m: list = _f([0.8, 0.8, 1.0], length=3)
    reflectivity: float = _f(0.3, lo=0.0, hi=1.0)
    wing_mass_kg: float = _f(5.0, lo=0.0, doc="each wing; the rest is the bus")
    wing_root_offset_m: float = _f(0.1, lo=0.0, doc="gap between bus side and wing edge")
    com_offset_b_m: list = _f(
        [0.0, 0.0, 0.0], length=3, doc="centre of mass from the bus box's geometric centre [m]"
    )
    cells_in_series: int = _f(12, lo=1, hi=200, doc="HF arrays: cells per string")
    srp_area_m2: float = _f(4.6, lo=0.0, doc="cannonball cross-section")
    arrays: list = _f([], doc="[[spacecraft.arrays]] tables")
    wheels: WheelsSection = _f(WheelsSection())
    thrusters: ThrustersSection = _f(ThrustersSection())
    sep: SepSection = _f(SepSection())
    battery: BatterySection = _f(BatterySection())
    loads: list = _f([], doc="[[spacecraft.loads]] tables")


@dataclass(frozen=True)
class CommsSection:
    frequency_hz: float = _f(8.45e9, lo=1e6)
    tx_power_w: float = _f(50.0, lo=0.0, lo_open=True)
    antenna_gain_dbi: float = _f(28.1, lo=0.0, hi=80.0)
    line_loss_db: float = _f(1.0, lo=0.0)
    ground_g_over_t_dbk: float = _f(54.2, lo=0.0, hi=80.0)
    code: str = _f(
        "turbo_r12_k8920",
        choices=("turbo_r12_k8920", "rs255_conv_r12"),
        doc="downlink code (sim.models.comms.NAMED_CODES): its FER curve gives the required "
        "Eb/N0 at target_fer and the frame errors",
    )
    target_fer: float = _f(
        1e-4, lo=0.0, lo_open=True, hi=0.1, doc="frame error rate the rate is planned for"
    )
    margin_db: float = _f(3.0, lo=0.0)
    max_rate_bps: float = _f(8e6, lo=10.0, doc="above LinkParams.min_rate_bps (10 bit/s)")
    antenna_boresight_b: list = _f([1.0, 0.0, 0.0], length=3)
    transmitter_power_w: float = _f(100.0, lo=0.0, doc="DC draw while transmitting")


@dataclass(frozen=True)
class DataSection:
    capacity_bytes: float = _f(1e9, lo=0.0, lo_open=True)
    instrument_rate_bps: float = _f(2.0e4, lo=0.0, doc="science + engineering data generated")
    initial_bytes: float = _f(2e8, lo=0.0)


@dataclass(frozen=True)
class OnboardSection:
    """Flight-software parameters (what operators upload; no truth in here)."""

    control_s: float = _f(1.0, lo=1e-3, hi=60.0, doc="guidance and control period")
    executive_s: float = _f(10.0, lo=1e-3, hi=3600.0)
    recharge_soc: float = _f(0.30, lo=0.0, hi=1.0, doc="paper: below 30 % recharge")
    recharge_done_soc: float = _f(0.95, lo=0.0, hi=1.0)
    tcm_times_h: list = _f([1.0, 25.0, 49.0], doc="elapsed hours at which TCMs are due")
    tcm_arrival_h: float = _f(96.0, lo=0.0, lo_open=True, doc="arrival at the aim point")
    tcm_standoff_m: float = _f(30e3, lo=0.0, doc="aim point distance from the small body")
    tcm_min_dv_m_s: float = _f(1e-3, lo=0.0)
    downlink_start_bytes: float = _f(3e8, lo=0.0)
    downlink_stop_bytes: float = _f(2e7, lo=0.0)
    charging_weight_w_per_rad: float = _f(100.0, lo=0.0, doc="power vs pointing-error trade")
    instrument_loads: list = _f(["camera", "ir_spectrometer", "xray_spectrometer"])


@dataclass(frozen=True)
class EstimationSection:
    """The onboard estimators' choice and tuning (uploaded by operators, like ``[onboard]``), and
    the uplinked initial knowledge's uncertainty. The filters' sensor noise comes from the
    sensors' specifications (the design record), not from here."""

    attitude_filter: str = _f("mekf", choices=("mekf", "ukf"), doc="MEKF or unscented (USQUE)")
    orbit_filter: str = _f(
        "ukf",
        choices=("ekf", "ukf"),
        doc="UKF: consistent at a 10x larger small-body prior, where the EKF is not",
    )
    gate_probability: float = _f(
        1.0 - 1e-6, lo=0.5, hi=1.0 - 1e-12, lo_open=True, doc="chi-square gate of every update"
    )
    star_tracker_update_s: float = _f(
        1.0, lo=0.0, hi=3600.0, doc="use a star tracker's newest sample at most this often"
    )
    sun_sensor_update_s: float = _f(
        10.0, lo=0.0, hi=3600.0, doc="use the sun sensors' newest samples at most this often"
    )
    # The initial knowledge, as the ground uplinks it (1-sigma; the harness draws the error).
    initial_attitude_sigma_deg: float = _f(0.5, lo=0.0, lo_open=True, hi=180.0)
    initial_position_sigma_m: float = _f(1e3, lo=0.0, lo_open=True, doc="ground OD at approach")
    initial_velocity_sigma_m_s: float = _f(1e-2, lo=0.0, lo_open=True)
    initial_soc_sigma: float = _f(0.02, lo=0.0, lo_open=True, hi=0.5)
    # The orbit filter's SRP and thrust errors. SRP: the Cr = 1 cannonball in the mean model and
    # its departure as a first-order Gauss-Markov state (a fraction of the cannonball's).
    srp_correlation_s: float = _f(
        14400.0,
        lo=0.0,
        lo_open=True,
        doc="correlation time of the SRP's departure from the cannonball (Gauss-Markov)",
    )
    srp_sigma_fraction: float = _f(
        0.3, lo=0.0, hi=10.0, doc="1-sigma of that departure along the Sun line (of cannonball)"
    )
    srp_cross_fraction: float = _f(
        0.02, lo=0.0, hi=1.0, doc="its variance across the Sun line, a fraction of along it"
    )
    thrust_error_fraction: float = _f(
        0.02, lo=0.0, hi=1.0, doc="1-sigma of the SEP thrust per axis, constant over a burn"
    )
    thrust_limited_fraction: float = _f(
        0.3,
        lo=0.0,
        hi=1.0,
        doc="1-sigma along the thrust while the bus cannot power the SEP (a pack at its limit)",
    )
    # The state-of-charge estimator's voltage model: the IR drops known to this fraction
    # (1-sigma; a resistance that changes with temperature and age).
    battery_resistance_rel_sigma: float = _f(0.03, lo=0.0, hi=1.0)
    suspect_after_gated: int = _f(
        10, lo=1, doc="a sensor gated this many times in a row is reported suspect"
    )


@dataclass(frozen=True)
class AwarenessSection:
    """The onboard fault detection, isolation and response (awareness.onboard.aware): uploaded
    by operators like ``[estimation]``. Every detector's threshold comes from the one system
    false-alarm rate below, shared among the tests (awareness.onboard.detection.statistics);
    none is a hand-tuned constant."""

    enabled: bool = _f(True, doc="false: the estimators alone, no detection (for comparison)")
    false_alarm_rate_per_h: float = _f(
        0.01, lo=0.0, lo_open=True, hi=10.0, doc="system false alarms per hour, all tests"
    )
    transient_s: float = _f(
        120.0, lo=0.0, hi=3600.0, doc="after a commanded change: an expected transient"
    )
    respond: bool = _f(True, doc="false: detect and isolate, but the executive does not act")


@dataclass(frozen=True)
class Scenario:
    run: RunSection = _f(RunSection())
    steps: StepsSection = _f(StepsSection())
    fidelity: FidelitySection = _f(FidelitySection())
    small_body: SmallBodySection = _f(SmallBodySection())
    initial: InitialSection = _f(InitialSection())
    spacecraft: SpacecraftSection = _f(SpacecraftSection())
    comms: CommsSection = _f(CommsSection())
    data: DataSection = _f(DataSection())
    onboard: OnboardSection = _f(OnboardSection())
    estimation: EstimationSection = _f(EstimationSection())
    awareness: AwarenessSection = _f(AwarenessSection())
    faults: list = _f([], doc="[[faults]] tables, validated by the faults package")
    sensors: dict = _f({}, doc="[sensors] table, validated by sim.sensors.config.SensorsConfig")


_LIST_ITEMS = {
    ("spacecraft", "arrays"): ArraySection,
    ("spacecraft", "loads"): LoadSection,
}


# --- validation ---------------------------------------------------------------------------


def _check_number(value: Any, path: str, meta: dict, want_int: bool) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(
            f"{path}: expected a {'whole ' if want_int else ''}number, got {value!r}"
        )
    if want_int and not float(value).is_integer():
        raise ScenarioError(f"{path}: expected a whole number, got {value!r}")
    if not math.isfinite(value):
        raise ScenarioError(f"{path}: must be finite, got {value!r}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value < lo or (meta.get("lo_open") and value == lo)):
        op = ">" if meta.get("lo_open") else ">="
        bound = f"{op} {lo}" + (f" and <= {hi}" if hi is not None else "")
        raise ScenarioError(f"{path}: must be {bound}, got {value!r}")
    if hi is not None and value > hi:
        raise ScenarioError(f"{path}: must be <= {hi}, got {value!r}")
    return int(value) if want_int else float(value)


def _build(cls: type, table: Any, path: str) -> Any:
    if not isinstance(table, dict):
        raise ScenarioError(f"{path or 'scenario'}: expected a table, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        where = path or "scenario"
        raise ScenarioError(f"{where}: unknown field(s) {unknown}; allowed: {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, f in fields.items():
        p = f"{path}.{name}" if path else name
        if name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ScenarioError(f"{p}: required field is missing")
            continue
        kwargs[name] = _convert(hints[name], table[name], p, dict(f.metadata), path, name)
    return cls(**kwargs)


def _convert(hint: Any, value: Any, p: str, meta: dict, parent: str, name: str) -> Any:
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return _build(hint, value, p)
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{p}: expected true or false, got {value!r}")
        return value
    if hint is int:
        n = _check_number(value, p, meta, want_int=True)
        choices = meta.get("choices")
        if choices and n not in choices:
            raise ScenarioError(f"{p}: must be one of {list(choices)}, got {value!r}")
        return n
    if hint is float:
        if name == "duration_s" and isinstance(value, str):
            value = parse_duration_s(value, p)
        return _check_number(value, p, meta, want_int=False)
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{p}: expected a string, got {value!r}")
        choices = meta.get("choices")
        if choices and value not in choices:
            raise ScenarioError(f"{p}: must be one of {list(choices)}, got {value!r}")
        return value
    if hint is dict:
        if not isinstance(value, dict):
            raise ScenarioError(f"{p}: expected a table, got {value!r}")
        return dict(value)
    if hint is list or typing.get_origin(hint) is list or isinstance(hint, types.GenericAlias):
        if not isinstance(value, list):
            raise ScenarioError(f"{p}: expected a list, got {value!r}")
        key = (parent.split(".")[-1] if parent else "", name)
        item_cls = _LIST_ITEMS.get(key)
        if item_cls is not None:
            return [_build(item_cls, v, f"{p}[{k}]") for k, v in enumerate(value)]
        if name == "faults":  # validated by faults.spec, which sim must not import
            for k, v in enumerate(value):
                if not isinstance(v, dict):
                    raise ScenarioError(f"{p}[{k}]: expected a table, got {v!r}")
            return [dict(v) for v in value]
        if name == "axes_b":
            out = []
            for k, v in enumerate(value):
                if not isinstance(v, list) or len(v) != 3:
                    raise ScenarioError(f"{p}[{k}]: expected 3 numbers, got {v!r}")
                out.append([_check_number(x, f"{p}[{k}][{j}]", {}, False) for j, x in enumerate(v)])
            return out
        if name in ("r_sc_sb_i_m", "v_sc_sb_i_m_s") and value and len(value) != 3:
            raise ScenarioError(f"{p}: expected 3 numbers or an empty list, got {len(value)}")
        if name == "instrument_loads":
            for k, v in enumerate(value):
                if not isinstance(v, str):
                    raise ScenarioError(f"{p}[{k}]: expected a load name, got {v!r}")
            return list(value)
        length = meta.get("length")
        if length is not None and len(value) != length:
            raise ScenarioError(f"{p}: expected {length} numbers, got {len(value)}")
        return [_check_number(v, f"{p}[{k}]", {}, want_int=False) for k, v in enumerate(value)]
    raise TypeError(f"schema error: no converter for {p} ({hint!r})")  # a bug, not bad input


def _cross_checks(s: Scenario) -> None:
    """Constraints between fields."""
    steps = s.steps
    for name in ("power_s", "orbit_s", "comms_s", "record_s"):
        period = getattr(steps, name)
        k = round(period / steps.attitude_s)
        if k < 1 or abs(k * steps.attitude_s - period) > 1e-9 * period:
            raise ScenarioError(
                f"steps.{name}: must be a whole multiple of steps.attitude_s "
                f"({steps.attitude_s} s), got {period}"
            )
    n = s.spacecraft.wheels.count
    if len(s.initial.wheel_speeds_rpm) != n:
        raise ScenarioError(
            f"initial.wheel_speeds_rpm: expected {n} values (spacecraft.wheels.count), "
            f"got {len(s.initial.wheel_speeds_rpm)}"
        )
    for vec, p in (
        (s.initial.direction_i, "initial.direction_i"),
        (s.initial.q_i_b, "initial.q_i_b"),
        (s.comms.antenna_boresight_b, "comms.antenna_boresight_b"),
        (s.spacecraft.sep.thrust_axis_b, "spacecraft.sep.thrust_axis_b"),
    ):
        if math.hypot(*vec) < 1e-9:
            raise ScenarioError(f"{p}: must not be the zero vector")
    for k, a in enumerate(s.spacecraft.arrays):
        if math.hypot(*a.normal_b) < 1e-9:
            raise ScenarioError(f"spacecraft.arrays[{k}].normal_b: must not be the zero vector")
    names = [a.name for a in s.spacecraft.arrays]
    if len(set(names)) != len(names):
        raise ScenarioError(f"spacecraft.arrays: names must be unique, got {names}")
    if not s.spacecraft.arrays:
        raise ScenarioError("spacecraft.arrays: at least one solar array is required")
    ob = s.onboard
    for name in ("control_s", "executive_s"):
        period = getattr(ob, name)
        k = round(period / steps.attitude_s)
        if k < 1 or abs(k * steps.attitude_s - period) > 1e-9 * period:
            raise ScenarioError(
                f"onboard.{name}: must be a whole multiple of steps.attitude_s "
                f"({steps.attitude_s} s), got {period}"
            )
    if not ob.recharge_soc < ob.recharge_done_soc:
        raise ScenarioError("onboard.recharge_done_soc: must be above onboard.recharge_soc")
    if not ob.downlink_stop_bytes < ob.downlink_start_bytes:
        raise ScenarioError(
            "onboard.downlink_stop_bytes: must be below onboard.downlink_start_bytes"
        )
    loads = {ld.name for ld in s.spacecraft.loads}
    for k, name in enumerate(ob.instrument_loads):
        if name not in loads:
            raise ScenarioError(
                f"onboard.instrument_loads[{k}]: no load {name!r} in spacecraft.loads {sorted(loads)}"
            )
    if any(t < 0 for t in ob.tcm_times_h):
        raise ScenarioError(f"onboard.tcm_times_h: must be >= 0, got {ob.tcm_times_h}")
    if s.data.initial_bytes > s.data.capacity_bytes:
        raise ScenarioError(
            f"data.initial_bytes: must be <= data.capacity_bytes ({s.data.capacity_bytes}), "
            f"got {s.data.initial_bytes}"
        )
    try:
        sensors_config(s)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from exc
    if s.spacecraft.sep.propellant_kg >= s.spacecraft.wet_mass_kg:
        raise ScenarioError(
            "spacecraft.sep.propellant_kg: must be less than spacecraft.wet_mass_kg"
        )
    axes = s.spacecraft.wheels.axes_b
    if axes and len(axes) != n:
        raise ScenarioError(
            f"spacecraft.wheels.axes_b: expected {n} axes (spacecraft.wheels.count), got {len(axes)}"
        )
    for k, a in enumerate(axes):
        if math.hypot(*a) < 1e-9:
            raise ScenarioError(f"spacecraft.wheels.axes_b[{k}]: must not be the zero vector")
    ini = s.initial
    if bool(ini.r_sc_sb_i_m) != bool(ini.v_sc_sb_i_m_s):
        raise ScenarioError(
            "initial.v_sc_sb_i_m_s: give both initial.r_sc_sb_i_m and initial.v_sc_sb_i_m_s, "
            "or neither"
        )
    r0 = math.hypot(*ini.r_sc_sb_i_m) if ini.r_sc_sb_i_m else ini.range_m
    if r0 <= s.small_body.radius_m:
        field_name = "initial.r_sc_sb_i_m" if ini.r_sc_sb_i_m else "initial.range_m"
        raise ScenarioError(
            f"{field_name}: the spacecraft starts inside the small body "
            f"({r0:g} m from its centre, radius {s.small_body.radius_m:g} m)"
        )
    _check_sun_distance(s)
    try:  # the spacecraft the figures describe: nothing validates and then fails in the World
        design_of(s)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from exc


#: Heliocentric distances the models hold at [au]: the array cell model is linear in temperature
#: and the array temperature follows the Sun's flux (sim.electrical); inside 0.3 au the cells
#: pass 450 K, outside 30 au the flux is 1/900 of 1 au.
SUN_DISTANCE_RANGE_AU = (0.3, 30.0)


def _check_sun_distance(s: Scenario) -> None:
    from sim.models.constants import AU_M, DAY_S, J2000_JD
    from sim.models.environment import KeplerElements, state_at

    sb = s.small_body
    el = KeplerElements.from_ecliptic_deg(
        sb.a_au, sb.e, sb.i_deg, sb.raan_deg, sb.argp_deg, sb.mean_anomaly_deg,
        sb.elements_epoch_jd_tdb,
    )  # fmt: skip
    r, _ = state_at(el, (s.run.epoch_jd_tdb - J2000_JD) * DAY_S)
    d_au = float(math.sqrt(sum(float(x) ** 2 for x in r))) / AU_M
    lo, hi = SUN_DISTANCE_RANGE_AU
    if not lo <= d_au <= hi:
        raise ScenarioError(
            f"small_body.a_au: the small body is {d_au:.3g} au from the Sun at run.epoch_jd_tdb; "
            f"the models hold from {lo} to {hi} au"
        )


def design_of(s: Scenario):
    """The spacecraft as designed (sim.models.design.SpacecraftDesign) of a scenario: shared by
    the World, the sensors and the flight software."""
    from sim.models.design import build_design

    return build_design(s, sensors_config(s))


def sensors_config(s: Scenario):
    """The validated sensor suite configuration of a scenario (its ``[sensors]`` table over the
    defaults, with the arrays, batteries and wheels of the scenario's spacecraft)."""
    from sim.sensors.config import SensorsConfig

    sc = s.spacecraft
    table = dict(s.sensors)
    for key in ("array_names", "battery_count", "wheel_count"):
        if key in table:
            raise ValueError(f"sensors.{key}: set by the spacecraft section, not here")
    wheel_tach = {"max_speed_rpm": sc.wheels.max_speed_rpm, **table.get("wheel_tach", {})}
    table.update(
        array_names=tuple(a.name for a in sc.arrays),
        battery_count=sc.battery.count,
        wheel_count=sc.wheels.count,
        wheel_tach=wheel_tach,
    )
    return SensorsConfig.from_dict(table, "sensors")


def _deep_merge(base: dict, top: dict) -> dict:
    out = dict(base)
    for k, v in top.items():
        out[k] = (
            _deep_merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
        )
    return out


def scenario_from_dict(table: dict, base: Scenario | None = None) -> Scenario:
    """Validate a scenario given as nested dicts (as tomllib returns).

    With ``base``, ``table`` states only what differs from it: tables merge field by field, a
    list (arrays, loads, faults) replaces the base's list whole.
    """
    if base is not None:
        if not isinstance(table, dict):
            raise ScenarioError(f"scenario: expected a table, got {table!r}")
        table = _deep_merge(dataclasses.asdict(base), table)
    s = _build(Scenario, table, "")
    _cross_checks(s)
    return s


def load_scenario(path: str | Path, base: Scenario | None = None) -> Scenario:
    """Read and validate a TOML scenario file.

    A file states what differs from ``base`` (the packaged default unless given), so a scenario
    can be a few lines. The packaged default itself is complete.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {path}: {exc}") from exc
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from exc
    if base is None and path.resolve() != default_scenario_path().resolve():
        base = default_scenario()
    return scenario_from_dict(table, base)


def default_scenario_path() -> Path:
    return Path(str(resources.files("sim") / "scenarios" / "default.toml"))


def default_scenario() -> Scenario:
    """The packaged default: the paper's 178 kg SmallSat approaching Bennu."""
    path = default_scenario_path()
    return scenario_from_dict(tomllib.loads(path.read_text()))


def undispersed(s: Scenario) -> Scenario:
    """``s`` with its small body exactly on its elements (``small_body.ephemeris_sigma_*`` 0):
    the truth then depends on the seed only through the sensors' noise and the uplinked
    initial error."""
    return with_overrides(s, small_body={"ephemeris_sigma_m": 0.0, "ephemeris_sigma_m_s": 0.0})


def with_overrides(s: Scenario, **sections: dict) -> Scenario:
    """A copy of ``s`` with some fields replaced (tables merge field by field, at any depth),
    validated again.

    ``with_overrides(s, run={"duration_s": 3600}, spacecraft={"sep": {"power_w": 0.0}})``
    """
    allowed = {f.name for f in dataclasses.fields(Scenario)}
    for section, values in sections.items():
        if section not in allowed:
            raise ScenarioError(f"unknown section {section!r}; allowed: {sorted(allowed)}")
        if not isinstance(values, dict):
            raise ScenarioError(f"{section}: expected a table of overrides, got {values!r}")
    return scenario_from_dict(dict(sections), base=s)
