"""Power telemetry: per-array current and voltage, bus voltage, battery current/voltage/temperature.

Each channel reads one ``TruthState`` field (an element of it for per-array and per-battery
channels), which the World fills from the power model (paper eq:power-solar-lf and
eq:power-solar-mppt for the arrays, eq:power-charge-hf for the batteries), and adds white noise,
then quantises and saturates to the ADC full scale (:class:`sim.sensors.config.TelemetryConfig`).

Timing: the World updates the power system at the start of each power tick, for the step that
follows, so a channel sampled at a power tick t_k reads the currents and voltages of the step
[t_k-1, t_k] just flown (the SoC is that at t_k): an averaging ADC channel, whose sample is the
mean over its period up to its time tag (the onboard SoC estimator is told so).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.sensors.base import Sensor
from sim.sensors.config import TelemetryConfig

__all__ = ["TELEMETRY_FIELDS", "TelemetrySensor"]

#: Sensor type -> (TruthState field, unit).
TELEMETRY_FIELDS: dict[str, tuple[str, str]] = {
    "array_current": ("array_current_a", "A"),
    "array_voltage": ("array_voltage_v", "V"),
    "bus_voltage": ("bus_voltage_v", "V"),
    "battery_current": ("battery_current_a", "A"),
    "battery_voltage": ("battery_voltage_v", "V"),
    "battery_temperature": ("battery_temperature_k", "K"),
    "data_stored": ("data_stored_bytes", "B"),  # the mass memory's fill (its own bookkeeping)
}


class TelemetrySensor(Sensor):
    """One housekeeping channel of type ``sensor_type`` (a key of :data:`TELEMETRY_FIELDS`).

    ``index``: element of the TruthState array field (array or battery number, 0-based), or None
    for a scalar field (bus voltage). kind = ``"sensor:<sensor_type>"``.
    """

    #: Sampled in a suite with its neighbours (sim.sensors.groups): ``field[index]`` plus noise.
    group_truth = "element"

    def __init__(
        self,
        name: str,
        sensor_type: str,
        config: TelemetryConfig,
        rng: np.random.Generator,
        index: int | None = None,
    ) -> None:
        if sensor_type not in TELEMETRY_FIELDS:
            raise ValueError(
                f"sensor_type: must be one of {sorted(TELEMETRY_FIELDS)}, got {sensor_type!r}"
            )
        sig = config.sigma
        super().__init__(
            name,
            rng,
            period_s=config.period_s,
            latency_s=config.latency_s,
            size=1,
            n_normals=1,
            cov=np.array([[sig * sig]]),
            lo=config.min_value,
            hi=config.max_value,
            lsb=config.lsb,
        )
        self.kind = f"sensor:{sensor_type}"
        self.sensor_type = sensor_type
        self.field, self.unit = TELEMETRY_FIELDS[sensor_type]
        self.index = index
        self.config = config
        self._sigma = sig

    def _truth(self, state: Any, t_s: float, gap: int, normals: np.ndarray, ns: float):
        v = getattr(state, self.field)
        x = float(v if self.index is None else v[self.index])
        return x, ns * self._sigma * normals[0], True
