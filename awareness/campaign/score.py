"""Campaign metrics, each with its confidence interval, from the runs table (rows as the
manifest holds them: awareness.campaign.outcome) and the per-run detector statistics.

* :func:`clopper_pearson` (exact) and :func:`wilson` intervals of a binomial proportion;
  false alarms per hour with Garwood's exact Poisson interval
  (awareness.onboard.detection.statistics.rate_interval);
* :func:`pd_table`: per fault kind and magnitude bin, the probability of detection and of a
  correct isolation, with the detection latency's median and 90th percentile;
* :func:`false_alarm_rate`, :func:`confusion`, :func:`latencies`, :func:`nis_summary`;
* :func:`roc`: detection probability against false alarms per hour as every threshold is
  scaled by a common factor, from the recorded per-minute largest statistics (no
  re-simulation). Approximate where the detectors' resets matter: a CUSUM restarts after each
  alarm at its real threshold, so below it the minutes counted are those the statistic
  crossed (a lower bound of the alarms that lower threshold would raise), and above it a
  crossing reset early may hide a later, higher value (detection at scale > 1 is a lower
  bound). Threshold-free checks (a sensor silent) count at every scale.

Only runs that finished (status "ok") and carry the awareness enter the rates.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

from awareness.harness.consistency import anees_band
from awareness.onboard.detection.statistics import rate_interval

FAULT_FREE = "none (fault-free)"
UNKNOWN = "unknown"


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson 1934) two-sided interval of a proportion, ``k`` of ``n``:
    the ``(1 - c)/2`` and ``(1 + c)/2`` quantiles of Beta(k, n - k + 1) and Beta(k + 1, n - k).
    0 of 10 at 95 %: [0, 0.3085]."""
    _check(k, n, confidence)
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2.0, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1.0 - a / 2.0, k + 1, n - k))
    return lo, hi


def wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson's (1927) score interval of a proportion ``k`` of ``n``."""
    _check(k, n, confidence)
    z = float(stats.norm.ppf(0.5 + confidence / 2.0))
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def _check(k: int, n: int, confidence: float) -> None:
    if not (isinstance(n, (int, np.integer)) and n >= 1 and 0 <= k <= n):
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k={k!r}, n={n!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: in (0, 1), got {confidence!r}")


def proportion(k: int, n: int, confidence: float = 0.95) -> dict[str, Any]:
    """``k`` of ``n`` with its Clopper-Pearson interval (None where ``n`` is 0)."""
    if n == 0:
        return {"k": 0, "n": 0, "p": None, "lo": None, "hi": None}
    lo, hi = clopper_pearson(int(k), int(n), confidence)
    return {"k": int(k), "n": int(n), "p": k / n, "lo": lo, "hi": hi}


# --- which runs count ---------------------------------------------------------------------


def scored(rows: Sequence[Mapping]) -> list[Mapping]:
    """The runs that finished with the awareness on."""
    return [r for r in rows if r.get("status") == "ok" and r.get("has_awareness")]


def faulted(rows: Sequence[Mapping]) -> list[Mapping]:
    """Scored runs whose fault acted."""
    return [r for r in scored(rows) if r.get("fault_kind") and r.get("fault_acted")]


def false_alarm_rate(rows: Sequence[Mapping], confidence: float = 0.95) -> dict[str, Any]:
    """False alarms per hour of fault-free time (before onsets, and fault-free runs) with
    Garwood's exact interval; None figures when no time was observed."""
    runs = scored(rows)
    count = int(sum(r["false_alarms"] for r in runs))
    hours = float(sum(r["exposure_h"] for r in runs))
    if hours <= 0.0:
        return {"alarms": count, "hours": hours, "rate_per_h": None, "lo": None, "hi": None}
    lo, hi = rate_interval(count, hours, confidence)
    return {"alarms": count, "hours": hours, "rate_per_h": count / hours, "lo": lo, "hi": hi}


def running(rows: Sequence[Mapping]) -> dict[str, Any]:
    """The progress bar's figures: Pd so far, false alarms per hour so far, failed runs."""
    f = faulted(rows)
    fa = false_alarm_rate(rows)
    return {
        "pd": sum(bool(r["detected"]) for r in f) / len(f) if f else None,
        "fa_per_h": fa["rate_per_h"],
        "failed": sum(r.get("status") == "failed" for r in rows),
    }


# --- detection by kind and magnitude ------------------------------------------------------


def magnitude_edges(values: Sequence[float], n_bins: int) -> list[float]:
    """Bin edges at the quantiles of ``values`` (fewer bins where the values are fewer)."""
    v = np.sort(np.asarray(values, dtype=float))
    n = max(1, min(n_bins, len(np.unique(v))))
    return [float(x) for x in np.quantile(v, np.linspace(0.0, 1.0, n + 1))]


def _bin_of(x: float, edges: list[float]) -> int:
    return int(min(len(edges) - 2, max(0, np.searchsorted(edges, x, side="right") - 1)))


def _label(lo: float, hi: float) -> str:
    return f"{lo:.3g}" if lo == hi else f"[{lo:.3g}, {hi:.3g}]"


def binned(rows: Sequence[Mapping], n_bins: int) -> dict[tuple[str, str], list[Mapping]]:
    """(kind, magnitude bin label) -> faulted runs, each kind's bins at its quantiles ("-"
    for a kind without a magnitude), in kind order."""
    out: dict[tuple[str, str], list[Mapping]] = {}
    by_kind: dict[str, list[Mapping]] = {}
    for r in faulted(rows):
        by_kind.setdefault(r["fault_kind"], []).append(r)
    for kind in sorted(by_kind):
        runs = by_kind[kind]
        mags = [r["fault_magnitude"] for r in runs if r.get("fault_magnitude") is not None]
        if not mags:
            out[(kind, "-")] = runs
            continue
        edges = magnitude_edges(mags, n_bins)
        groups: dict[int, list[Mapping]] = {}
        for r in runs:
            groups.setdefault(_bin_of(r["fault_magnitude"], edges), []).append(r)
        for b in sorted(groups):
            out[(kind, _label(edges[b], edges[b + 1]))] = groups[b]
    return out


def _quantile(values: list[float], q: float) -> float | None:
    return float(np.quantile(values, q)) if values else None


def pd_table(rows: Sequence[Mapping], n_bins: int = 3, confidence: float = 0.95) -> list[dict]:
    """Per kind and magnitude bin: runs, Pd and correct isolation (Clopper-Pearson), the
    detection latency's median and 90th percentile [s]; and an "all" row per kind."""
    out = []
    cells = binned(rows, n_bins)
    kinds = sorted({k for k, _ in cells})
    for kind in kinds:
        parts = [(b, runs) for (k, b), runs in cells.items() if k == kind]
        if len(parts) > 1:
            parts.append(("all", [r for _, runs in parts for r in runs]))
        for b, runs in parts:
            lat = [r["latency_s"] for r in runs if r.get("latency_s") is not None]
            out.append(
                {
                    "kind": kind,
                    "magnitude": b,
                    "runs": len(runs),
                    "pd": proportion(sum(bool(r["detected"]) for r in runs), len(runs), confidence),
                    "isolation": proportion(
                        sum(bool(r["isolation_correct"]) for r in runs), len(runs), confidence
                    ),
                    "latency_median_s": _quantile(lat, 0.5),
                    "latency_p90_s": _quantile(lat, 0.9),
                }
            )
    return out


def overall(rows: Sequence[Mapping], confidence: float = 0.95) -> dict[str, Any]:
    """Pd and correct isolation over every faulted run."""
    f = faulted(rows)
    return {
        "pd": proportion(sum(bool(r["detected"]) for r in f), len(f), confidence),
        "isolation": proportion(sum(bool(r["isolation_correct"]) for r in f), len(f), confidence),
    }


def widest_interval(rows: Sequence[Mapping], confidence: float = 0.95) -> tuple[str, float] | None:
    """The widest interval among the reported probabilities (Pd and correct isolation,
    overall and per kind), as (name, width); None when there is none yet."""
    widths: list[tuple[str, float]] = []
    for name, p in overall(rows, confidence).items():
        if p["n"]:
            widths.append((f"{name} (all kinds)", p["hi"] - p["lo"]))
    by_kind: dict[str, list[Mapping]] = {}
    for r in faulted(rows):
        by_kind.setdefault(r["fault_kind"], []).append(r)
    for kind, runs in sorted(by_kind.items()):
        for name, p in overall(runs, confidence).items():
            widths.append((f"{name} of {kind}", p["hi"] - p["lo"]))
    return max(widths, key=lambda w: w[1]) if widths else None


def latencies(rows: Sequence[Mapping]) -> dict[str, np.ndarray]:
    """Kind -> the detection latencies [s] of its detected runs, sorted."""
    out: dict[str, list[float]] = {}
    for r in faulted(rows):
        if r.get("latency_s") is not None:
            out.setdefault(r["fault_kind"], []).append(float(r["latency_s"]))
    return {k: np.sort(v) for k, v in sorted(out.items())}


def confusion(rows: Sequence[Mapping]) -> tuple[list[str], list[str], np.ndarray]:
    """Isolation confusion matrix: true component (the fault's target, or
    :data:`FAULT_FREE`) by diagnosed component (the first diagnosis after the onset, any
    diagnosis in a fault-free run; ``unknown`` for none). Returns (true labels, diagnosed
    labels, counts)."""
    pairs = []
    for r in scored(rows):
        if r.get("fault_kind") and not r.get("fault_acted"):
            continue
        true = r["fault_target"] if r.get("fault_kind") else FAULT_FREE
        pairs.append((true, r.get("diagnosis_component") or UNKNOWN))
    trues = sorted({t for t, _ in pairs} - {FAULT_FREE}) + (
        [FAULT_FREE] if any(t == FAULT_FREE for t, _ in pairs) else []
    )
    diag = [*sorted({d for _, d in pairs} - {UNKNOWN}), UNKNOWN]
    m = np.zeros((len(trues), len(diag)), dtype=int)
    for t, d in pairs:
        m[trues.index(t), diag.index(d)] += 1
    return trues, diag, m


# --- ROC by re-thresholding ---------------------------------------------------------------


def minute_ratios(st: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per minute of a run's statistics: its end [s since start] and the largest statistic
    over threshold of any test (+inf for a threshold-free check), sorted by time."""
    t = np.asarray(st["elapsed_s"], dtype=float)
    thr = np.asarray(st["threshold"], dtype=float)
    stat = np.asarray(st["max_statistic"], dtype=float)
    ok = np.isfinite(thr) & (thr > 0)
    ratio = stat[ok] / thr[ok]
    times, inv = np.unique(t[ok], return_inverse=True)
    best = np.full(len(times), -np.inf)
    np.maximum.at(best, inv, ratio)
    return times, best


def roc(
    rows: Sequence[Mapping],
    statistics: Mapping[int, Mapping[str, np.ndarray]],
    scales: Sequence[float] | None = None,
) -> dict[str, Any]:
    """Pd (per kind and all) and false alarm-minutes per hour against a common threshold
    scale (1: the thresholds flown), from the per-minute statistics (module docstring)."""
    scales = np.geomspace(0.25, 16.0, 41) if scales is None else np.asarray(scales, dtype=float)
    pre: list[np.ndarray] = []
    post: dict[str, list[float]] = {}
    hours = 0.0
    for r in scored(rows):
        st = statistics.get(int(r["index"]))
        if st is None:
            continue
        times, best = minute_ratios(st)
        onset = r.get("fault_onset_s") if r.get("fault_kind") and r.get("fault_acted") else None
        before = times < onset if onset is not None else np.ones(len(times), bool)
        pre.append(best[before])
        hours += float(r["exposure_h"])
        if onset is not None:
            post.setdefault(r["fault_kind"], []).append(float(best[~before].max(initial=-np.inf)))
    pre_all = np.sort(np.concatenate(pre)) if pre else np.zeros(0)
    fa = (len(pre_all) - np.searchsorted(pre_all, scales, side="right")) / hours if hours else None
    out: dict[str, Any] = {
        "scales": scales.tolist(),
        "hours": hours,
        "fa_per_h": None if fa is None else fa.tolist(),
        "pd": {},
    }
    everything = [x for v in post.values() for x in v]
    for kind, values in [*sorted(post.items()), ("all", everything)]:
        v = np.asarray(values)
        if v.size:
            out["pd"][kind] = [(v > s).mean() for s in scales]
            out["pd"][kind] = [float(x) for x in out["pd"][kind]]
    return out


# --- consistency --------------------------------------------------------------------------


def nis_summary(rows: Sequence[Mapping], confidence: float = 0.95) -> list[dict]:
    """Per sensor kind, the pooled NIS per degree of freedom of the accepted updates over the
    finished runs, with its chi-square band (consistency.anees_band of the summed dof)."""
    runs = [r for r in rows if r.get("status") == "ok"]
    kinds = sorted(
        {k[4:-4] for r in runs for k in r if k.startswith("nis_") and k.endswith("_sum")}
    )
    out = []
    for kind in kinds:
        s = sum(r.get(f"nis_{kind}_sum") or 0.0 for r in runs)
        dof = int(sum(r.get(f"nis_{kind}_dof") or 0 for r in runs))
        count = int(sum(r.get(f"nis_{kind}_count") or 0 for r in runs))
        if dof == 0:
            continue
        band = anees_band(dof, 1, confidence)
        out.append(
            {"sensor": kind, "updates": count, "dof": dof, "nis_per_dof": s / dof,
             "band_lo": band.lo, "band_hi": band.hi, "inside": band.contains(s / dof)}
        )  # fmt: skip
    return out


__all__ = [
    "FAULT_FREE",
    "UNKNOWN",
    "binned",
    "clopper_pearson",
    "confusion",
    "false_alarm_rate",
    "latencies",
    "magnitude_edges",
    "nis_summary",
    "overall",
    "pd_table",
    "proportion",
    "roc",
    "running",
    "scored",
    "widest_interval",
    "wilson",
]
