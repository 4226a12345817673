"""What a run leaves behind: :class:`RunRecord`, plain data that pickles with the standard
library and is equal, bit for bit, for the same inputs on any worker.

A record holds the scenario (validated), the seed, the truth-and-commands table (one row per
``steps.record_s``), each column's unit and type, the fault specifications and the ground-truth
fault log, the executive's mode changes, optionally the measurements, and a summary. No World,
no lambdas, no open files: a campaign worker returns it, a notebook keeps it.

One time base: ``t_s``, TDB seconds since J2000, in the table, the fault log, the mode changes
and the measurements; ``elapsed_s`` (since the run's start) is derived and kept beside it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

#: Types a record column may have (Parquet: double, int64, bool).
DTYPES = {"float": np.float64, "int": np.int64, "bool": np.bool_}


def _write_documented(path: str | Path, docs: dict[str, tuple[str, str]], arrays: list) -> Path:
    """A Parquet table of ``arrays``, one column per ``docs`` key in order, each field carrying
    its unit and meaning (``docs[name] = (unit, doc)``) in its metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema(
        [
            pa.field(k, a.type, metadata={b"unit": u.encode(), b"doc": d.encode()})
            for (k, (u, d)), a in zip(docs.items(), arrays, strict=True)
        ]
    )
    pq.write_table(pa.Table.from_arrays(arrays, schema=schema), path)
    return Path(path)


def _equal(a: Any, b: Any) -> bool:
    """Equality through numpy arrays (NaN equal to NaN), dicts, lists and tuples."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape or a.dtype != b.dtype:
            return False
        return bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


@dataclass(frozen=True, eq=False)
class MeasurementLog:
    """Measurements of a run, column-wise.

    ``sensor_ids``: the names; ``sensor`` (n,) index into them; ``t_s`` time of validity and
    ``t_avail_s`` time of arrival onboard [s TDB]; ``valid`` (n,); ``values`` (n, w) the readings,
    NaN-padded to the widest sensor, ``size`` (n,) how many entries of a row are the reading.
    Sensors faster than the record step are decimated to the record step (see simulate()).
    """

    sensor_ids: tuple[str, ...]
    sensor: np.ndarray
    t_s: np.ndarray
    t_avail_s: np.ndarray
    valid: np.ndarray
    values: np.ndarray
    size: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MeasurementLog):
            return NotImplemented
        return all(_equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    __hash__ = None  # type: ignore[assignment]

    def of(self, sensor_id: str) -> tuple[np.ndarray, np.ndarray]:
        """``(t_s, values)`` of one sensor (values trimmed to its reading's size)."""
        if sensor_id not in self.sensor_ids:
            raise KeyError(f"no sensor {sensor_id!r} in this record; sensors: {self.sensor_ids}")
        k = self.sensor_ids.index(sensor_id)
        rows = self.sensor == k
        width = int(self.size[rows].max()) if rows.any() else 0
        return self.t_s[rows], self.values[rows, :width]


class MeasurementRecorder:
    """Collects measurements into a :class:`MeasurementLog` (amortised growth, no per-row
    objects kept). The log is in a canonical order, whatever order the samples came in (the
    runner batches some sensors' samples): by time of validity, and at one time in ``order``
    (the suite's sensor order; sensors not in it after, by first appearance); ``sensor_ids``
    lists the sensors that reported, in that order too."""

    def __init__(self, width: int = 4, order: Sequence[str] = ()) -> None:
        self._ids: dict[str, int] = {}
        self._rows: list[tuple[int, float, float, bool, int]] = []
        self._values: list[np.ndarray] = []
        self._width = width
        self._order = {name: k for k, name in enumerate(order)}

    def append(self, m) -> None:
        k = self._ids.setdefault(m.sensor_id, len(self._ids))
        v = m.value
        self._width = max(self._width, v.size)
        self._rows.append((k, m.t_s, m.t_avail_s, bool(m.valid), v.size))
        self._values.append(np.array(v))  # a copy: a block row's value is a view of its block

    def log(self) -> MeasurementLog:
        n = len(self._rows)
        first = list(self._ids)  # by first appearance
        names = sorted(first, key=lambda s: (self._order.get(s, len(self._order)), first.index(s)))
        remap = np.array([names.index(s) for s in first], dtype=np.int32)
        cols = list(zip(*self._rows, strict=True)) if n else [(), (), (), (), ()]
        sensor = remap[np.array(cols[0], dtype=np.int64)] if n else np.zeros(0, np.int32)
        t_s = np.array(cols[1], dtype=float)
        order = np.lexsort((sensor, t_s))  # by time, then sensor (stable)
        values = np.full((n, self._width), np.nan)
        for j, v in enumerate(self._values):
            values[j, : v.size] = v
        return MeasurementLog(
            sensor_ids=tuple(names),
            sensor=sensor[order].astype(np.int32),
            t_s=t_s[order],
            t_avail_s=np.array(cols[2], dtype=float)[order],
            valid=np.array(cols[3], dtype=bool)[order],
            values=values[order],
            size=np.array(cols[4], dtype=np.int32)[order],
        )


@dataclass(frozen=True, eq=False)
class RunRecord:
    """The result of :func:`awareness.harness.runner.simulate` (see the module docstring).

    ``table``: column name -> 1-D array (its dtype one of :data:`DTYPES`); ``units`` and
    ``docs``: per column; ``fault_log``: FaultLogEntry objects (``t_s`` TDB); ``modes``: the
    executive's mode changes; ``complete``: False when the run stopped early, ``reason`` why.
    """

    scenario: Any  # sim.scenario.Scenario
    seed_entropy: int
    seed_spawn_key: tuple[int, ...]
    knowledge: str
    t0_s: float
    requested_s: float
    table: dict[str, np.ndarray]
    units: dict[str, str]
    docs: dict[str, str]
    fault_specs: tuple = ()
    fault_log: tuple = ()
    modes: tuple = ()
    measurements: MeasurementLog | None = None
    measurement_counts: dict[str, int] = field(default_factory=dict)
    #: The onboard filters' innovation records, columnar (t_s, sensor_id, estimator, accepted,
    #: reason, nis (-1: none), dof); None on perfect knowledge or without flight software.
    innovations: dict[str, np.ndarray] | None = None
    onboard_summary: dict[str, Any] = field(default_factory=dict)
    #: The onboard awareness (awareness.onboard.aware.AwareKnowledge.awareness_record):
    #: ``alarms`` (rows: t_s, test, stream, kind, statistic, threshold, component, detail;
    #: the after-effects of a diagnosis counted by test in ``explained_alarms`` instead),
    #: ``diagnoses``, ``actions``, ``thresholds`` (every test's share of the false-alarm rate
    #: and threshold) and ``statistics`` (per minute and test the largest statistic, columnar:
    #: a campaign re-thresholds from it); None without awareness.
    awareness: dict[str, Any] | None = None
    complete: bool = True
    reason: str = ""
    wall_s: float = 0.0
    #: What the run was computed on (awareness.harness.platform.platform_info): CPU, library
    #: versions, numpy's dispatch level, OpenBLAS's kernels, numba's target, and ``bits_key``
    #: (records with equal keys may be compared bit for bit).
    platform: dict[str, Any] = field(default_factory=dict)

    def __eq__(self, other: object) -> bool:
        """Equal inputs, equal results (the wall time and the platform are not results)."""
        if not isinstance(other, RunRecord):
            return NotImplemented
        return all(
            _equal(getattr(self, f.name), getattr(other, f.name))
            for f in fields(self)
            if f.name not in ("wall_s", "platform")
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def rows(self) -> int:
        return len(self.table["t_s"]) if self.table else 0

    @property
    def simulated_s(self) -> float:
        return float(self.table["elapsed_s"][-1]) if self.rows else 0.0

    @property
    def faults_acted(self) -> tuple[str, ...]:
        """Ids of the faults whose onset was applied during the run."""
        seen: dict[str, None] = {}
        for e in self.fault_log:
            if e.event == "onset":
                seen.setdefault(e.fault_id, None)
        return tuple(seen)

    def summary(self) -> dict[str, Any]:
        """The figures of the run a person reads first (``summary.json``)."""
        tbl = self.table
        out: dict[str, Any] = {
            "scenario": self.scenario.run.name,
            "seed": self.seed_entropy,
            "seed_spawn_key": list(self.seed_spawn_key),
            "knowledge_source": self.knowledge,
            "complete": self.complete,
            "reason": self.reason,
            "t0_s": self.t0_s,
            "simulated_s": self.simulated_s,
            "requested_s": self.requested_s,
            "wall_s": round(self.wall_s, 3),
            "real_time_factor": round(self.simulated_s / self.wall_s, 1) if self.wall_s else None,
            "rows": self.rows,
            "faults_specified": len(self.fault_specs),
            "faults_injected": len(self.faults_acted),
            "measurements": dict(sorted(self.measurement_counts.items())),
            "platform": dict(self.platform),
        }
        if self.rows:
            soc = np.column_stack([v for k, v in tbl.items() if k.startswith("battery_soc_")])
            speeds = np.column_stack([v for k, v in tbl.items() if k.startswith("wheel_speed_")])
            out |= {
                "range_sb_start_m": float(tbl["range_sb_m"][0]),
                "range_sb_end_m": float(tbl["range_sb_m"][-1]),
                "soc_min": float(soc.min()),
                "soc_end": float(soc[-1].mean()),
                "data_stored_end_bytes": float(tbl["data_stored_bytes"][-1]),
                "data_downlinked_bytes": float(tbl["data_downlinked_bytes"][-1]),
                "data_lost_bytes": float(tbl["data_lost_bytes"][-1]),
                "sep_propellant_used_kg": float(
                    tbl["sep_propellant_kg"][0] - tbl["sep_propellant_kg"][-1]
                ),
                "max_wheel_speed_rpm": float(np.max(np.abs(speeds)) * 60.0 / (2.0 * np.pi)),
                "power_shortfall_max_w": float(np.max(tbl["power_shortfall_w"])),
                "max_srp_torque_nm": float(
                    np.max(
                        np.linalg.norm(
                            np.column_stack([tbl[f"srp_torque_b_{a}"] for a in "xyz"]), axis=1
                        )
                    )
                )
                if "srp_torque_b_x" in tbl
                else None,
            }
        out |= self.onboard_summary
        if self.awareness is not None:
            out |= self._awareness_summary()
        return out

    def _awareness_summary(self) -> dict[str, Any]:
        """``alarms`` (how many), ``diagnoses`` (each: ``t_s``, ``component``, ``fault_class``,
        ``detected_after_s`` since the latest fault onset before it and that fault's id and
        target, when the fault log has one; the ranked alternatives) and ``actions``."""
        aw = self.awareness
        onsets = sorted(
            (e.t_s, e.fault_id, e.target, e.kind) for e in self.fault_log if e.event == "onset"
        )
        diagnoses = []
        for d in aw["diagnoses"]:
            before = [o for o in onsets if o[0] <= d["t_s"]]
            same = [o for o in before if o[2] == d["component"]]
            cause = (same or before or [None])[-1]
            diagnoses.append(
                {
                    "t_s": d["t_s"],
                    "component": d["component"],
                    "fault_class": d["fault_class"],
                    "detected_after_s": None if cause is None else d["t_s"] - cause[0],
                    "fault_id": None if cause is None else cause[1],
                    "fault_target": None if cause is None else cause[2],
                    "fault_kind": None if cause is None else cause[3],
                    "alternatives": d["alternatives"],
                }
            )
        return {
            "alarms": len(aw["alarms"]),
            "alarms_explained": sum(aw.get("explained_alarms", {}).values()),
            "diagnoses": diagnoses,
            "actions": list(aw["actions"]),
            "false_alarm_rate_per_h": getattr(
                self.scenario.awareness, "false_alarm_rate_per_h", None
            ),
        }

    # --- files --------------------------------------------------------------------------------

    def write_parquet(self, path: str | Path) -> Path:
        """The table as Parquet, each field with its unit and meaning in its metadata."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        arrays, schema_fields = [], []
        for name, col in self.table.items():
            meta = {b"unit": self.units.get(name, "").encode()}
            if self.docs.get(name):
                meta[b"doc"] = self.docs[name].encode()
            arr = pa.array(col)
            arrays.append(arr)
            schema_fields.append(pa.field(name, arr.type, metadata=meta))
        meta = {
            b"units": json.dumps(self.units).encode(),
            b"run": json.dumps(json_safe(self.summary())).encode(),
        }
        tbl = pa.Table.from_arrays(arrays, schema=pa.schema(schema_fields, metadata=meta))
        pq.write_table(tbl, path)
        return Path(path)

    def write_alarms_parquet(self, path: str | Path) -> Path:
        """The awareness's alarms as Parquet (one row per threshold crossing; none: an empty
        table with the columns)."""
        import pyarrow as pa

        if self.awareness is None:
            raise ValueError("this record has no awareness (a run with [awareness] enabled has)")
        docs = {
            "t_s": ("s TDB since J2000", "time of the crossing"),
            "test": ("-", "the test (stream:kind[:component]) in the false-alarm budget"),
            "stream": ("-", "what it watches"),
            "kind": ("-", "cusum, window_chi2, marginal or check"),
            "statistic": ("-", "the test's statistic at the crossing"),
            "threshold": ("-", "its threshold, from the system false-alarm rate"),
            "component": ("-", "the component the stream belongs to (suspected before isolation)"),
            "detail": ("-", "what the test saw (direction, step or ramp, ...)"),
        }
        rows = self.awareness["alarms"]
        types = {"t_s": pa.float64(), "statistic": pa.float64(), "threshold": pa.float64()}
        arrays = [pa.array([r[k] for r in rows], type=types.get(k, pa.string())) for k in docs]
        return _write_documented(path, docs, arrays)

    def write_statistics_parquet(self, path: str | Path) -> Path:
        """Per minute and test, the largest statistic, with each test's threshold: what a
        campaign reads to re-threshold the detectors without re-simulating."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        stats = self.awareness["statistics"]
        thr = {r["name"]: r["threshold"] for r in self.awareness["thresholds"]}
        test = stats["test"].tolist()
        tbl = pa.table(
            {
                "t_s": pa.array(stats["t_s"], pa.float64()),
                "test": pa.array(test, pa.string()),
                "max_statistic": pa.array(stats["max_statistic"], pa.float64()),
                "threshold": pa.array([thr.get(t, float("nan")) for t in test], pa.float64()),
            }
        )
        pq.write_table(tbl, path)
        return Path(path)

    def write_innovations_parquet(self, path: str | Path) -> Path:
        """The innovation records as Parquet (one row per measurement a filter saw)."""
        import pyarrow as pa

        inn = self.innovations
        if inn is None:
            raise ValueError("this record has no innovations (a run on estimated knowledge has)")
        docs = {
            "t_s": ("s TDB since J2000", "time of validity of the measurement"),
            "sensor_id": ("-", ""),
            "estimator": ("-", "the filter that saw it"),
            "accepted": ("bool", "used (True) or rejected (False)"),
            "reason": ("-", "why rejected (awareness.onboard.estimation.core.REJECT_REASONS)"),
            "nis": ("-", "normalised innovation squared; -1 when not computed"),
            "dof": ("-", "dimension of the innovation"),
        }
        arrays = [pa.array(inn[k].tolist() if inn[k].dtype.kind == "U" else inn[k]) for k in docs]
        return _write_documented(path, docs, arrays)

    def write_measurements_parquet(self, path: str | Path) -> Path:
        """The measurements as Parquet: one row per measurement, the reading as a list."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        m = self.measurements
        if m is None:
            raise ValueError("this record has no measurements (simulate(record_measurements=True))")
        values = [row[:n].tolist() for row, n in zip(m.values, m.size, strict=True)]
        ids = np.array(m.sensor_ids, dtype=object)[m.sensor] if len(m) else np.array([], object)
        cols = {
            "t_s": (pa.array(m.t_s), "s TDB since J2000", "time of validity"),
            "elapsed_s": (pa.array(m.t_s - self.t0_s), "s", "time since the start of the run"),
            "t_avail_s": (pa.array(m.t_avail_s), "s TDB since J2000", "arrival onboard"),
            "sensor_id": (pa.array(ids.tolist(), pa.string()), "-", ""),
            "valid": (pa.array(m.valid), "bool", "the sensor's own validity flag"),
            "value": (pa.array(values, pa.list_(pa.float64())), "sensor units", "the reading"),
        }
        schema = pa.schema(
            [
                pa.field(k, a.type, metadata={b"unit": u.encode(), b"doc": d.encode()})
                for k, (a, u, d) in cols.items()
            ]
        )
        pq.write_table(pa.Table.from_arrays([a for a, _, _ in cols.values()], schema=schema), path)
        return Path(path)


def json_safe(value: Any) -> Any:
    """``value`` in plain JSON types: tables and sequences as dicts (string keys) and lists,
    numpy arrays and scalars as Python numbers, a non-finite float as None (JSON has none)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


__all__ = ["DTYPES", "MeasurementLog", "MeasurementRecorder", "RunRecord", "json_safe"]
