"""What one run of a campaign contributes: a row of the runs table (awareness.campaign.store)
and its detectors' statistics for re-thresholding, both computed in the worker from the
RunRecord, so that only a few kB travel back to the campaign process.

Times in a row are seconds since the run's start (``elapsed``); the RunRecord's own are TDB
seconds since J2000 (``t_s``), converted once here.

Definitions (one fault per run at most):

* ``detected``: an alarm at or after the fault's onset (None in a fault-free run);
  ``latency_s`` = first such alarm - onset;
* ``false_alarms``: alarms before the onset, or every alarm of a fault-free run;
  ``exposure_h``: the fault-free hours observed (the onset, or the whole run);
* ``diagnosis_*``: the first diagnosis at or after the onset ("unknown" when none), and
  ``isolation_correct`` whether it names the fault's target; ``false_diagnoses``: diagnoses
  before the onset or in a fault-free run;
* ``nis_<kind>_sum``, ``_count``, ``_dof``: the accepted updates' NIS of each sensor kind,
  summed (pooled over runs, the sum is chi-square with the summed dof for a consistent filter).
"""

from __future__ import annotations

import hashlib
import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import fields, is_dataclass
from typing import Any

import numpy as np

from awareness.campaign.sampling import magnitude_of
from awareness.harness.consistency import sensor_kind
from awareness.harness.record import RunRecord
from faults.spec import FaultSpec

UNKNOWN = "unknown"


def run_row(record: RunRecord, faults: Sequence[FaultSpec]) -> dict[str, Any]:
    """The figures of one run (module docstring), JSON-able."""
    row: dict[str, Any] = {
        "complete": record.complete,
        "reason": record.reason,
        "simulated_s": record.simulated_s,
        "wall_s": round(record.wall_s, 4),
        "knowledge_source": record.knowledge,
    }
    row |= _fault_columns(record, faults)
    onset = row["fault_onset_s"]
    row |= _awareness_columns(record, onset, row["fault_target"])
    row |= _nis_columns(record)
    row["record_hash"] = record_digest(record)
    return row


def _fault_columns(record: RunRecord, faults: Sequence[FaultSpec]) -> dict[str, Any]:
    if not faults:
        return {
            "fault_kind": None, "fault_target": None, "fault_onset_s": None,
            "fault_magnitude": None, "fault_axis": None, "fault_duration_s": None,
            "fault_acted": None,
        }  # fmt: skip
    f = faults[0]
    applied = [
        e.elapsed_s for e in record.fault_log if e.fault_id == f.fault_id and e.event == "onset"
    ]
    return {
        "fault_kind": f.kind,
        "fault_target": f.target,
        "fault_onset_s": float(applied[0]) if applied else f.onset_s,
        "fault_magnitude": magnitude_of(f),
        "fault_axis": f.axis,
        "fault_duration_s": f.duration_s,
        "fault_acted": bool(applied),
    }


def _awareness_columns(
    record: RunRecord, onset: float | None, target: str | None
) -> dict[str, Any]:
    aw = record.awareness
    if aw is None:
        return {"has_awareness": False}
    t0 = record.t0_s
    alarms = sorted(aw["alarms"], key=lambda a: a["t_s"])
    after = [a for a in alarms if onset is not None and a["t_s"] - t0 >= onset]
    before = [a for a in alarms if onset is None or a["t_s"] - t0 < onset]
    diagnoses = sorted(aw["diagnoses"], key=lambda d: d["t_s"])
    d_after = [d for d in diagnoses if onset is not None and d["t_s"] - t0 >= onset]
    d_before = [d for d in diagnoses if onset is None or d["t_s"] - t0 < onset]
    first = after[0] if after else None
    diag = d_after[0] if d_after else (diagnoses[0] if onset is None and diagnoses else None)
    exposure_s = record.simulated_s if onset is None else min(onset, record.simulated_s)
    return {
        "has_awareness": True,
        "alarms": len(alarms),
        "alarms_explained": int(sum(aw.get("explained_alarms", {}).values())),
        "first_alarm_s": alarms[0]["t_s"] - t0 if alarms else None,
        "first_alarm_test": alarms[0]["test"] if alarms else None,
        "detected": None if onset is None else first is not None,
        "first_detection_s": None if first is None else first["t_s"] - t0,
        "detecting_test": None if first is None else first["test"],
        "latency_s": None if first is None else first["t_s"] - t0 - onset,
        "false_alarms": len(before),
        "exposure_h": exposure_s / 3600.0,
        "diagnosis_component": diag["component"] if diag else UNKNOWN,
        "diagnosis_class": diag["fault_class"] if diag else UNKNOWN,
        "diagnosis_s": diag["t_s"] - t0 if diag else None,
        "isolation_latency_s": diag["t_s"] - t0 - onset if diag and onset is not None else None,
        "isolation_correct": None if onset is None else bool(diag and diag["component"] == target),
        "false_diagnoses": len(d_before),
        "actions": len(aw["actions"]),
    }


def _nis_columns(record: RunRecord) -> dict[str, Any]:
    inn = record.innovations
    if inn is None or not len(inn["nis"]):
        return {}
    ok = inn["accepted"] & (inn["dof"] > 0)
    out: dict[str, Any] = {}
    kinds = np.array([sensor_kind(str(s)) for s in inn["sensor_id"][ok]])
    nis, dof = inn["nis"][ok], inn["dof"][ok]
    for kind in sorted(set(kinds.tolist())):
        sel = kinds == kind
        out[f"nis_{kind}_sum"] = float(np.sum(nis[sel]))
        out[f"nis_{kind}_count"] = int(np.sum(sel))
        out[f"nis_{kind}_dof"] = int(np.sum(dof[sel]))
    return out


def stats_columns(record: RunRecord) -> dict[str, np.ndarray] | None:
    """The detectors' statistics for re-thresholding: per minute and test the largest
    statistic (``elapsed_s`` at the minute's end [s], ``test``, ``kind``, ``max_statistic``,
    ``threshold``), and every alarm of a threshold-free check (a sensor silent, invalid) as a
    row of statistic +inf (it alarms at any threshold). None without awareness."""
    aw = record.awareness
    if aw is None:
        return None
    table = {r["name"]: r for r in aw["thresholds"]}
    st = aw["statistics"]
    tests = [str(t) for t in st["test"].tolist()]
    checks = [a for a in aw["alarms"] if a["kind"] == "check"]
    return {
        "elapsed_s": np.concatenate(
            [st["t_s"] - record.t0_s, [a["t_s"] - record.t0_s for a in checks]]
        ),
        "test": np.array(tests + [a["test"] for a in checks], dtype=object),
        "kind": np.array(
            [table.get(t, {}).get("kind", "") for t in tests] + ["check"] * len(checks),
            dtype=object,
        ),
        "max_statistic": np.concatenate([st["max_statistic"], np.full(len(checks), math.inf)]),
        "threshold": np.array(
            [table.get(t, {}).get("threshold", math.nan) for t in tests] + [1.0] * len(checks)
        ),
    }


# --- the record's digest ------------------------------------------------------------------


def record_digest(record: RunRecord) -> str:
    """A hash of everything RunRecord.__eq__ compares (all but the wall time and the
    platform), from a canonical encoding: equal records, equal digests, in any process."""
    h = hashlib.sha256()
    for f in fields(record):
        if f.name not in ("wall_s", "platform"):
            h.update(f.name.encode())
            _feed(h, getattr(record, f.name))
    return h.hexdigest()


def _feed(h, x: Any) -> None:
    """Feed ``x`` to ``h`` in a canonical byte form (type tag, then content)."""
    if isinstance(x, np.ndarray):
        if x.dtype == object:
            _feed(h, x.tolist())
            return
        h.update(b"A" + str(x.dtype).encode() + repr(x.shape).encode())
        h.update(np.ascontiguousarray(x).tobytes())
    elif isinstance(x, Mapping):
        h.update(b"D%d" % len(x))
        for k in x:  # insertion order is part of the result (the table's columns)
            _feed(h, k)
            _feed(h, x[k])
    elif isinstance(x, (list, tuple)):
        h.update(b"L%d" % len(x))
        for v in x:
            _feed(h, v)
    elif is_dataclass(x) and not isinstance(x, type):
        h.update(b"C" + type(x).__name__.encode())
        for f in fields(x):
            _feed(h, f.name)
            _feed(h, getattr(x, f.name))
    elif isinstance(x, (bool, np.bool_)):
        h.update(b"B1" if x else b"B0")
    elif isinstance(x, (int, np.integer)):
        h.update(b"I" + str(int(x)).encode())
    elif isinstance(x, (float, np.floating)):
        h.update(b"F" + struct.pack("<d", float(x)))
    elif isinstance(x, str):
        h.update(b"S%d:" % len(x) + x.encode())
    elif x is None:
        h.update(b"N")
    else:
        h.update(b"R" + repr(x).encode())


__all__ = ["UNKNOWN", "record_digest", "run_row", "stats_columns"]
