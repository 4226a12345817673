"""The fault kinds: what each applies to, what its magnitude means, which declared inputs it drives.

Every kind acts only through declared inputs of a sim component (``component.inputs.set``) as
listed in the World/sensor contract (notes/ISSUE4-CONTRACT.md). At onset the injector sets the
kind's inputs to the values of :attr:`FaultKind.values`; at the end (onset + duration) it resets
those same inputs to nominal (``component.inputs.reset(name)``). A permanent fault never ends.

Magnitude convention: a magnitude at its "no effect" value is nominal: 0 for every loss (a
fraction lost, dB lost, volts lost, radians off), 1 for the factors (``noise_increase``,
``scale_factor``). Fractions lost are in [0, 1]; angles in radians; powers in dB.

Ramps: ``array_degradation_ramp`` (``ramp`` required) and ``battery_capacity_fade`` (``ramp``
optional) go linearly from nominal at onset to the full value at onset + ramp, then hold; the
injector recomputes them in ``update`` while they ramp (see :class:`faults.injector.FaultInjector`).
``drift`` needs no recomputation: the sensor itself adds ``drift_rate * (t - drift_start_s)``.

Sensor vector inputs (gyro bias, 3 axes) take the shape of the component's nominal value: a
scalar magnitude is applied to every axis, a list must have the nominal's length.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

SENSOR_ANY = "sensor:*"
STAR_TRACKER = "sensor:star_tracker"
GYRO = "sensor:gyro"

#: Extra parameters a kind may take beside the magnitude (TOML key -> FaultSpec field).
PARAMS = ("probability", "ramp", "axis")


@dataclass(frozen=True)
class MagnitudeRule:
    """What a kind's magnitude is.

    shape: "scalar" (one number), "like" (one number, or a list as long as the target input's
    nominal vector), "vector3" (exactly three numbers). Each element must lie in [lo, hi]
    (lo_open / hi_open exclude the bound); ``norm_hi`` bounds the Euclidean norm of a vector.
    """

    shape: str
    unit: str
    meaning: str
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    norm_hi: float | None = None

    def range_text(self) -> str:
        left = "(" if self.lo_open else "["
        right = ")" if self.hi_open else "]"
        text = f"{left}{self.lo:g}, {self.hi:g}{right}"
        if self.norm_hi is not None:
            text += f" with norm <= {self.norm_hi:g}"
        return text

    def check(self, value: float | tuple[float, ...], where: str, kind: str) -> None:
        """Raise ValueError naming ``where`` if ``value`` is outside the range."""
        elements = value if isinstance(value, tuple) else (value,)
        for x in elements:
            bad_lo = x < self.lo or (self.lo_open and x == self.lo)
            bad_hi = x > self.hi or (self.hi_open and x == self.hi)
            if bad_lo or bad_hi:
                raise ValueError(
                    f"{where}: must be in {self.range_text()} {self.unit} for kind {kind!r}, "
                    f"got {_show(value)}"
                )
        if self.norm_hi is not None and math.hypot(*elements) > self.norm_hi:
            raise ValueError(
                f"{where}: norm must be <= {self.norm_hi:g} {self.unit} for kind {kind!r}, "
                f"got {_show(value)}"
            )


def _show(value: Any) -> str:
    return repr(list(value)) if isinstance(value, tuple) else repr(value)


class FaultFields(Protocol):
    """What a kind's :attr:`FaultKind.values` reads of a fault (a FaultSpec has them all):
    its onset [s], its magnitude (a float, a tuple for a vector, None for kinds without one)
    and the extra parameters the kinds take (None where a kind has none)."""

    @property
    def onset_s(self) -> float: ...

    @property
    def magnitude(self) -> float | tuple[float, ...] | None: ...

    @property
    def probability(self) -> float | None: ...

    @property
    def axis(self) -> int | None: ...


ValuesFn = Callable[[FaultFields, Mapping[str, Any]], dict[str, Any]]


@dataclass(frozen=True)
class FaultKind:
    """One fault kind.

    applies_to: component-kind patterns (``fnmatch``: "sensor:*" is any sensor).
    inputs: the declared inputs it sets at onset and resets at the end.
    magnitude: its rule, or None if the kind takes no magnitude.
    required / optional: extra parameters among :data:`PARAMS`.
    values: (spec, nominal values of ``inputs``) -> the inputs' values at full effect.
    ramps: whether a ``ramp`` parameter interpolates from nominal to full effect.
    """

    name: str
    applies_to: tuple[str, ...]
    inputs: tuple[str, ...]
    magnitude: MagnitudeRule | None
    values: ValuesFn
    doc: str
    required: tuple[str, ...] = ()
    optional: tuple[str, ...] = ()

    @property
    def params(self) -> tuple[str, ...]:
        return self.required + self.optional

    @property
    def ramps(self) -> bool:
        return "ramp" in self.params


class ShapeError(ValueError):
    """A magnitude does not fit the shape of the input it drives."""


def like(nominal: Any, magnitude: float | tuple[float, ...], input_name: str) -> Any:
    """``magnitude`` in the shape of ``nominal``: a scalar fills a vector, a list must fit it."""
    if isinstance(nominal, np.ndarray) and nominal.ndim == 1:
        n = nominal.shape[0]
        if isinstance(magnitude, tuple):
            if len(magnitude) != n:
                raise ShapeError(
                    f"expected one number or {n} numbers (input {input_name!r} has {n} "
                    f"components), got {len(magnitude)}"
                )
            return np.array(magnitude, dtype=float)
        return np.full(n, float(magnitude))
    if isinstance(magnitude, tuple):
        raise ShapeError(
            f"expected a single number (input {input_name!r} is a scalar), "
            f"got {len(magnitude)} numbers"
        )
    return float(magnitude)


def _set(name: str, value: Any) -> ValuesFn:
    return lambda spec, nominal: {name: value}


def _like_magnitude(name: str) -> ValuesFn:
    return lambda spec, nominal: {name: like(nominal[name], spec.magnitude, name)}


def _one_minus(name: str) -> ValuesFn:
    return lambda spec, nominal: {name: 1.0 - float(spec.magnitude)}


def _magnitude(name: str) -> ValuesFn:
    return lambda spec, nominal: {name: float(spec.magnitude)}


FRACTION = {"lo": 0.0, "hi": 1.0}

_KINDS = [
    # --- any sensor ------------------------------------------------------------------------
    FaultKind(
        "bias",
        (SENSOR_ANY,),
        ("bias",),
        MagnitudeRule("like", "sensor units", "bias step added to the value"),
        _like_magnitude("bias"),
        "bias step",
    ),
    FaultKind(
        "drift",
        (SENSOR_ANY,),
        ("drift_rate", "drift_start_s"),
        MagnitudeRule("like", "sensor units/s", "drift rate; offset rate*(t - onset)"),
        lambda spec, nominal: {
            "drift_rate": like(nominal["drift_rate"], spec.magnitude, "drift_rate"),
            "drift_start_s": float(spec.onset_s),
        },
        "drift (ramp) from the onset",
    ),
    FaultKind("stuck", (SENSOR_ANY,), ("stuck",), None, _set("stuck", True), "stuck at last value"),
    FaultKind(
        "noise_increase",
        (SENSOR_ANY,),
        ("noise_scale",),
        MagnitudeRule("like", "(factor)", "multiplies the noise sigma", lo=1.0, hi=1e6),
        _like_magnitude("noise_scale"),
        "noise increase",
    ),
    FaultKind(
        "scale_factor",
        (SENSOR_ANY,),
        ("scale_factor",),
        MagnitudeRule("like", "(factor)", "multiplies the true value", lo=-100.0, hi=100.0),
        _like_magnitude("scale_factor"),
        "scale-factor error",
    ),
    FaultKind(
        "dropout",
        (SENSOR_ANY,),
        ("dropout_prob",),
        MagnitudeRule("scalar", "(probability)", "probability a due sample is lost", **FRACTION),
        _magnitude("dropout_prob"),
        "intermittent dropout",
    ),
    FaultKind(
        "spikes",
        (SENSOR_ANY,),
        ("spike_prob", "spike_magnitude"),
        MagnitudeRule("like", "sensor units", "spike size, added with random sign", lo=0.0),
        lambda spec, nominal: {
            "spike_prob": float(spec.probability),
            "spike_magnitude": like(nominal["spike_magnitude"], spec.magnitude, "spike_magnitude"),
        },
        "spikes with probability `probability` per sample",
        required=("probability",),
    ),
    # --- star tracker, gyro ----------------------------------------------------------------
    FaultKind(
        "misalignment",
        (STAR_TRACKER,),
        ("misalignment_rotvec",),
        MagnitudeRule("vector3", "rad", "extra mounting rotation vector", norm_hi=math.pi),
        lambda spec, nominal: {"misalignment_rotvec": np.array(spec.magnitude, dtype=float)},
        "misalignment step",
    ),
    FaultKind(
        "loss_of_track",
        (STAR_TRACKER,),
        ("loss_of_track",),
        None,
        _set("loss_of_track", True),
        "loss of track",
    ),
    FaultKind(
        "gyro_bias_jump",
        (GYRO,),
        ("bias",),
        MagnitudeRule("like", "rad/s", "rate bias jump (scalar: every axis)", lo=-1.0, hi=1.0),
        _like_magnitude("bias"),
        "gyro bias jump",
    ),
    FaultKind(
        "gyro_axis_failure",
        (GYRO,),
        ("failed_axis",),
        None,
        lambda spec, nominal: {"failed_axis": int(spec.axis)},
        "gyro axis `axis` (0, 1, 2) fails",
        required=("axis",),
    ),
    # --- actuators -------------------------------------------------------------------------
    FaultKind(
        "wheel_friction",
        ("wheel",),
        ("friction_extra_nm_s",),
        MagnitudeRule("scalar", "N m s/rad", "extra viscous friction", lo=0.0, hi=1e-2),
        _magnitude("friction_extra_nm_s"),
        "wheel friction increase",
    ),
    FaultKind("wheel_failure", ("wheel",), ("failed",), None, _set("failed", True), "no torque"),
    FaultKind(
        "wheel_torque_limit",
        ("wheel",),
        ("torque_limit_scale",),
        MagnitudeRule("scalar", "(fraction)", "fraction of the torque limit lost", **FRACTION),
        _one_minus("torque_limit_scale"),
        "reduced wheel torque limit",
    ),
    FaultKind(
        "thruster_stuck_off",
        ("thruster",),
        ("stuck",),
        None,
        _set("stuck", "off"),
        "thruster stuck off",
    ),
    FaultKind(
        "thruster_stuck_on", ("thruster",), ("stuck",), None, _set("stuck", "on"), "stuck on"
    ),
    FaultKind(
        "sep_thrust_shortfall",
        ("sep",),
        ("thrust_scale",),
        MagnitudeRule("scalar", "(fraction)", "fraction of the commanded thrust lost", **FRACTION),
        _one_minus("thrust_scale"),
        "SEP thrust shortfall",
    ),
    # --- power -----------------------------------------------------------------------------
    FaultKind(
        "array_string_loss",
        ("array",),
        ("string_loss_fraction",),
        MagnitudeRule("scalar", "(fraction)", "fraction of the array's output lost", **FRACTION),
        _magnitude("string_loss_fraction"),
        "array string loss (fractional drop)",
    ),
    FaultKind(
        "array_degradation_ramp",
        ("array",),
        ("degradation_fraction",),
        MagnitudeRule("scalar", "(fraction)", "degradation reached at onset + ramp", **FRACTION),
        _magnitude("degradation_fraction"),
        "array degradation, linear over `ramp` then held",
        required=("ramp",),
    ),
    FaultKind(
        "array_shading",
        ("array",),
        ("shading_fraction",),
        MagnitudeRule("scalar", "(fraction)", "fraction of the array shaded", **FRACTION),
        _magnitude("shading_fraction"),
        "unexpected shading",
    ),
    FaultKind(
        "battery_capacity_fade",
        ("battery",),
        ("capacity_scale",),
        MagnitudeRule(
            "scalar", "(fraction)", "fraction of capacity lost", lo=0.0, hi=1.0, hi_open=True
        ),
        _one_minus("capacity_scale"),
        "battery capacity fade (step, or linear over `ramp`)",
        optional=("ramp",),
    ),
    FaultKind(
        "battery_cell_short",
        ("battery",),
        ("voltage_offset_v",),
        MagnitudeRule("scalar", "V", "terminal voltage drop", lo=0.0, hi=50.0),
        lambda spec, nominal: {"voltage_offset_v": -float(spec.magnitude)},
        "battery cell short (voltage step down)",
    ),
    # --- communications --------------------------------------------------------------------
    FaultKind(
        "antenna_mispointing",
        ("transmitter",),
        ("mispointing_rad",),
        MagnitudeRule("scalar", "rad", "extra antenna pointing error", lo=0.0, hi=math.pi),
        _magnitude("mispointing_rad"),
        "antenna mispointing",
    ),
    FaultKind(
        "transmitter_power_drop",
        ("transmitter",),
        ("tx_power_scale",),
        MagnitudeRule("scalar", "dB", "transmitted power lost", lo=0.0, hi=100.0),
        lambda spec, nominal: {"tx_power_scale": 10.0 ** (-float(spec.magnitude) / 10.0)},
        "transmitter power drop",
    ),
    FaultKind(
        "receiver_noise_increase",
        ("ground_station",),
        ("g_over_t_loss_db",),
        MagnitudeRule("scalar", "dB", "ground G/T lost (noisier receiver)", lo=0.0, hi=100.0),
        _magnitude("g_over_t_loss_db"),
        "noisier ground receiver",
    ),
]

KINDS: dict[str, FaultKind] = {k.name: k for k in _KINDS}


def get_kind(name: str) -> FaultKind:
    """The kind called ``name``; KeyError listing the known kinds otherwise."""
    try:
        return KINDS[name]
    except KeyError:
        raise KeyError(f"unknown fault kind {name!r}; known kinds: {sorted(KINDS)}") from None


def kinds_table() -> list[dict[str, Any]]:
    """One row per kind (kind, applies_to, inputs, magnitude meaning and range, parameters)."""
    rows = []
    for k in _KINDS:
        m = k.magnitude
        rows.append(
            {
                "kind": k.name,
                "applies_to": list(k.applies_to),
                "inputs": list(k.inputs),
                "magnitude": None if m is None else f"{m.meaning} {m.range_text()} {m.unit}",
                "required": list(k.required),
                "optional": list(k.optional),
                "doc": k.doc,
            }
        )
    return rows
