"""The data that cross the boundary between the world and the onboard software.

``Measurement`` goes from sim's sensors to the onboard side; ``Command`` goes from the onboard side
to the world's actuators. Both live in sim.models because the onboard software may import
sim.models and nothing else of sim.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True, slots=True)
class Measurement:
    """One sensor report.

    t_s: time of validity [s TDB since J2000] (the instant the sensor sampled the world).
    t_avail_s: time the report reaches the onboard software (t_s plus the sensor's latency).
    sensor_id: e.g. "star_tracker_1", "gyro", "sun_sensor_px", "array_current_wing_1".
    value: the reading, a 1-D float array in the sensor's units (stated by the sensor).
    cov: nominal noise covariance of ``value`` (what the datasheet promises, not the truth of a
        faulty sensor), square, matching ``value``; for a quaternion reading (value of size 4,
        scalar-last, see sim.models.quaternion) cov is 3x3, the covariance of the small rotation
        error in the sensor's axes.
    valid: False when the sensor reports itself invalid (loss of track, Sun in the exclusion
        cone); the value is then not to be used.
    """

    t_s: float
    sensor_id: str
    value: np.ndarray
    cov: np.ndarray
    t_avail_s: float = -np.inf
    valid: bool = True

    def __post_init__(self) -> None:
        value = np.atleast_1d(np.asarray(self.value, dtype=float))
        cov = np.atleast_2d(np.asarray(self.cov, dtype=float))
        if value.ndim != 1:
            raise ValueError(
                f"measurement {self.sensor_id!r}: value must be 1-D, got {value.shape}"
            )
        n = 3 if value.size == 4 and cov.shape == (3, 3) else value.size
        if cov.shape != (n, n):
            raise ValueError(
                f"measurement {self.sensor_id!r}: cov shape {cov.shape} does not match value size "
                f"{value.size}"
            )
        object.__setattr__(self, "value", value)
        object.__setattr__(self, "cov", cov)
        if self.t_avail_s == -np.inf:
            object.__setattr__(self, "t_avail_s", self.t_s)

    @classmethod
    def trusted(
        cls,
        t_s: float,
        sensor_id: str,
        value: np.ndarray,
        cov: np.ndarray,
        t_avail_s: float,
        valid: bool,
    ) -> Measurement:
        """A Measurement from arrays the caller guarantees are float, 1-D and of matching
        shapes (sim's sensors, whose shapes are fixed at construction and pinned by their
        tests): skips the checks of ``__post_init__``, which cost ~10 us and run ~10^6 times a
        simulated day."""
        m = object.__new__(cls)
        _SET_T(m, t_s)  # the slots' own setters: a frozen dataclass's __setattr__ refuses
        _SET_ID(m, sensor_id)
        _SET_VALUE(m, value)
        _SET_COV(m, cov)
        _SET_AVAIL(m, t_avail_s)
        _SET_VALID(m, valid)
        return m


# Slot setters of Measurement, for ``trusted`` (0.6 us a report instead of 1.6 us through
# object.__setattr__; ~2.5 million reports a simulated day).
_SET_T, _SET_ID, _SET_VALUE, _SET_COV, _SET_AVAIL, _SET_VALID = (
    Measurement.__dict__[n].__set__
    for n in ("t_s", "sensor_id", "value", "cov", "t_avail_s", "valid")
)


class MeasurementBlock(Sequence):
    """Reports taken together (a sensor group at one time, a fast sensor over a stretch of
    ticks), held as columns: a Sequence of :class:`Measurement` made one by one only when read.

    Most reports of a run are never read one by one (on perfect knowledge nothing reads them;
    the record keeps one in ``steps.record_s``), and a Python object per report costs more than
    the sensor's arithmetic: ~50 reports a simulated second. Row ``i`` is
    ``Measurement(t_s[i], sensor_ids[i], values[i, :sizes...], covs[i], t_avail_s[i], valid[i])``;
    ``values`` is read-only (each Measurement's value is a view of its row).
    """

    __slots__ = ("_span", "covs", "sensor_ids", "t_avail_s", "t_s", "valid", "values")

    def __init__(
        self,
        t_s: np.ndarray,
        sensor_ids: Sequence[str],
        values: np.ndarray,
        covs: Sequence[np.ndarray],
        t_avail_s: np.ndarray,
        valid: np.ndarray,
        span: tuple[float, float] | None = None,
    ) -> None:
        """``span``: ``(min, max)`` of ``t_avail_s`` if the maker knows it (else computed when
        first asked: :meth:`avail_span`)."""
        self.t_s = t_s
        self.sensor_ids = sensor_ids
        self.values = values
        self.covs = covs
        self.t_avail_s = t_avail_s
        self.valid = valid
        self._span = span

    def avail_span(self) -> tuple[float, float]:
        """The earliest and the latest time a report of the block is available [s] (the
        runner asks every block at every control step: numpy's min and max on a few numbers
        cost ~1 us each)."""
        if self._span is None:
            a = self.t_avail_s.tolist()
            self._span = (min(a), max(a)) if a else (math.inf, -math.inf)
        return self._span

    def __len__(self) -> int:
        return len(self.sensor_ids)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        return Measurement.trusted(
            float(self.t_s[i]),
            self.sensor_ids[i],
            self.values[i],
            self.covs[i],
            float(self.t_avail_s[i]),
            bool(self.valid[i]),
        )

    def __iter__(self) -> Iterator[Measurement]:
        return (self[i] for i in range(len(self)))

    def __repr__(self) -> str:
        return f"MeasurementBlock({len(self)} reports of {sorted(set(self.sensor_ids))})"


class Reports(Sequence):
    """The reports handed to the onboard software at one step: Measurements and
    MeasurementBlocks side by side, read as one flat Sequence of Measurements (``len`` counts
    reports; a block's Measurements are made as they are read)."""

    __slots__ = ("_items", "_n")

    def __init__(self, items: Sequence) -> None:
        self._items = items
        self._n = sum(len(x) if type(x) is MeasurementBlock else 1 for x in items)

    def __len__(self) -> int:
        return self._n

    def __iter__(self) -> Iterator[Measurement]:
        for x in self._items:
            if type(x) is MeasurementBlock:
                yield from x
            else:
                yield x

    def __getitem__(self, i):
        return list(self)[i]

    @property
    def parts(self) -> Sequence:
        """The Measurements and MeasurementBlocks as handed over (a reader that can use a
        block's columns skips making a Measurement of each row)."""
        return self._items


@dataclass(frozen=True, slots=True)
class Command:
    """One actuator or configuration command from the onboard software.

    target: actuator or device name ("wheels", "thrusters", "sep", "wing_gimbals", "load:camera",
        "transmitter").
    value: the commanded quantity in the target's units (wheel motor torques [N m], thruster
        on-times or thrust [N], SEP thrust vector in body axes [N], on/off).
    """

    t_s: float
    target: str
    value: Any
    meta: dict = field(default_factory=dict)

    @classmethod
    def trusted(cls, t_s: float, target: str, value: Any) -> Command:
        """``Command(t_s, target, value)`` through the slots' own setters (the flight
        software sends three every control step; the generated ``__init__`` costs twice as
        much)."""
        c = object.__new__(cls)
        _SET_CT(c, t_s)
        _SET_CTARGET(c, target)
        _SET_CVALUE(c, value)
        _SET_CMETA(c, {})
        return c


_SET_CT, _SET_CTARGET, _SET_CVALUE, _SET_CMETA = (
    Command.__dict__[n].__set__ for n in ("t_s", "target", "value", "meta")
)
