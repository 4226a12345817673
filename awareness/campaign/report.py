"""A campaign's report, from its directory alone (so it can be drawn again at any time, also
while the campaign runs): ``report(out_dir)`` writes into ``out_dir/report/``

* ``detection.png``: Pd and correct isolation per fault kind and magnitude bin, with their
  Clopper-Pearson intervals;
* ``false_alarms.png``: false alarms per hour of fault-free time with Garwood's interval,
  beside the rate the thresholds were set for;
* ``latency.png``: the detection latency's distribution per kind (empirical CDF);
* ``confusion.png``: the isolation confusion matrix (true component by diagnosed);
* ``roc.png``: Pd against false alarms per hour as every threshold is scaled, from the
  recorded per-minute statistics (awareness.campaign.score.roc, with its caveats);
* ``nis.png``: the pooled NIS per degree of freedom of each sensor kind against its band;
* ``report.html`` (one self-contained page, the images embedded) and ``report.json`` (every
  figure's numbers).

Figures are built without pyplot (matplotlib's Agg canvas), so importing this module never
changes a notebook's backend.
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from awareness.campaign import score
from awareness.campaign.store import CampaignStore, CampaignStoreError
from awareness.harness.record import json_safe

FIGURES = ("detection", "false_alarms", "latency", "confusion", "roc", "nis")


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def _empty(fig: Figure, title: str, text: str) -> Figure:
    ax = fig.add_subplot()
    ax.set_title(title)
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])
    return fig


# --- figures ------------------------------------------------------------------------------


def figure_detection(table: Sequence[Mapping], confidence: float) -> Figure:
    """Pd and correct isolation per kind and magnitude bin, each with its interval."""
    title = (
        f"Detection and isolation by fault kind and magnitude ({confidence:.0%} Clopper-Pearson)"
    )
    rows = [r for r in table if r["runs"]]
    fig = Figure(figsize=(9.0, 1.2 + 0.38 * max(3, len(rows))), layout="constrained")
    if not rows:
        return _empty(fig, title, "no faulted run with the awareness on")
    ax = fig.add_subplot()
    y = np.arange(len(rows))[::-1]
    for key, dy, marker, label in (
        ("pd", 0.15, "o", "detected (any alarm after onset)"),
        ("isolation", -0.15, "s", "isolated to the right component"),
    ):
        p = np.array([r[key]["p"] for r in rows])
        lo = p - np.array([r[key]["lo"] for r in rows])
        hi = np.array([r[key]["hi"] for r in rows]) - p
        ax.errorbar(p, y + dy, xerr=[lo, hi], fmt=marker, capsize=3, label=label)
    labels = [f"{r['kind']}  {r['magnitude']}  (n={r['runs']})" for r in rows]
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlim(-0.02, 1.02)
    ax.set_xlabel("probability [-]")
    ax.set_title(title + "\n(magnitude bins in the kind's units)", fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    return fig


def figure_false_alarms(fa: Mapping, stated_per_h: float | None, confidence: float) -> Figure:
    """The measured false-alarm rate with its interval beside the stated one (log axis; a
    zero rate or bound drawn at the axis floor, a tenth of the smallest positive figure)."""
    title = f"False alarms per hour of fault-free time ({confidence:.0%} Garwood interval)"
    fig = Figure(figsize=(7.0, 4.0), layout="constrained")
    if fa["rate_per_h"] is None:
        return _empty(fig, title, "no fault-free time observed")
    ax = fig.add_subplot()
    rate, lo, hi = fa["rate_per_h"], fa["lo"], fa["hi"]
    floor = min(x for x in (rate, lo, hi, stated_per_h or hi) if x and x > 0) / 10.0
    r, low = max(rate, floor), max(lo, floor)
    label = f"measured: {fa['alarms']} alarms in {fa['hours']:.2f} h" + (
        " (0 at the floor)" if rate == 0 else ""
    )
    ax.errorbar([0], [r], yerr=[[r - low], [hi - r]], fmt="o", capsize=6, label=label)
    if stated_per_h:
        ax.axhline(
            stated_per_h, color="C3", ls="--", label=f"stated rate: {stated_per_h:g} per hour"
        )
    ax.set_yscale("log")
    ax.set_ylim(floor / 1.5, hi * 2.0)
    ax.set_xticks([0], ["all tests, all fault-free time"])
    ax.set_xlim(-1, 1)
    ax.set_ylabel("false alarms per hour [1/h]")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3, which="both")
    return fig


def figure_latency(lat: Mapping[str, np.ndarray]) -> Figure:
    """Empirical CDF of the detection latency per kind."""
    title = "Detection latency: first alarm after the fault's onset"
    fig = Figure(figsize=(7.5, 4.5), layout="constrained")
    if not lat:
        return _empty(fig, title, "no detected fault")
    ax = fig.add_subplot()
    for kind, v in lat.items():
        x = np.maximum(np.asarray(v), 0.1)  # log axis: an alarm at the onset's tick drawn at 0.1 s
        ax.step(
            np.concatenate([[x[0]], x]),
            np.arange(len(x) + 1) / len(x),
            where="post",
            label=f"{kind} (n={len(x)})",
        )
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("latency [s] (log; 0 drawn at 0.1 s)")
    ax.set_ylabel("fraction of detected runs [-]")
    ax.set_ylim(0, 1.02)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return fig


def figure_confusion(trues: list[str], diag: list[str], m: np.ndarray) -> Figure:
    """The confusion matrix as counts, shaded by the fraction of each true component's runs."""
    title = (
        "Isolation confusion matrix (runs):\ntrue component against the first diagnosis after onset"
    )
    fig = Figure(
        figsize=(4.0 + 0.75 * max(4, len(diag)), 2.4 + 0.45 * max(3, len(trues))),
        layout="constrained",
    )
    if not m.size or not m.sum():
        return _empty(fig, title, "no scored run")
    ax = fig.add_subplot()
    frac = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
    im = ax.imshow(frac, cmap="Blues", vmin=0, vmax=1, aspect="auto")
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            if m[i, j]:
                ax.text(
                    j,
                    i,
                    str(m[i, j]),
                    ha="center",
                    va="center",
                    color="white" if frac[i, j] > 0.6 else "black",
                    fontsize=8,
                )
    ax.set_xticks(range(len(diag)), diag, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(len(trues)), trues, fontsize=8)
    ax.set_xlabel("diagnosed component (unknown: no diagnosis)")
    ax.set_ylabel("true component (the fault's target)")
    ax.set_title(title, fontsize=10)
    fig.colorbar(im, ax=ax, label="fraction of its true\ncomponent's runs [-]")
    return fig


def figure_roc(r: Mapping, stated_per_h: float | None) -> Figure:
    """Pd against false alarm-minutes per hour as the thresholds are scaled."""
    title = "ROC by re-thresholding the recorded statistics (every threshold x a common scale)"
    fig = Figure(figsize=(7.5, 5.0), layout="constrained")
    if not r["pd"] or r["fa_per_h"] is None:
        return _empty(fig, title, "no statistics recorded (runs without the awareness)")
    ax = fig.add_subplot()
    scales = np.asarray(r["scales"])
    fa = np.maximum(np.asarray(r["fa_per_h"]), 1e-4)
    at1 = int(np.argmin(np.abs(np.log(scales))))
    for kind, pd in r["pd"].items():
        style = {"color": "k", "lw": 2.0} if kind == "all" else {"lw": 1.0}
        line = ax.plot(fa, pd, label=kind, **style)[0]
        ax.plot(fa[at1], pd[at1], "o", color=line.get_color())
    if stated_per_h:
        ax.axvline(stated_per_h, color="C3", ls="--", label=f"stated rate {stated_per_h:g}/h")
    ax.plot([], [], "ko", label="thresholds as flown (scale 1)")
    ax.set_xscale("log")
    ax.set_xlabel(
        f"false alarm-minutes per hour of fault-free time [1/h] ({r['hours']:.1f} h; 0 at 1e-4)"
    )
    ax.set_ylabel("probability of detection [-]")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="lower right")
    return fig


def figure_nis(rows: Sequence[Mapping], confidence: float) -> Figure:
    """Pooled NIS per dof per sensor kind, its chi-square band beside it."""
    title = (
        f"Filter consistency: pooled NIS per degree of freedom ({confidence:.0%} chi-square band)"
    )
    fig = Figure(figsize=(7.5, 4.0), layout="constrained")
    if not rows:
        return _empty(fig, title, "no innovations recorded (perfect knowledge)")
    ax = fig.add_subplot()
    x = np.arange(len(rows))
    v = np.array([r["nis_per_dof"] for r in rows])
    ax.bar(x, np.array([r["band_hi"] - r["band_lo"] for r in rows]), bottom=[r["band_lo"] for r in rows],
           width=0.5, color="0.85", label="band of a consistent filter")  # fmt: skip
    ax.plot(x, v, "o", color="C0", label="measured")
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.set_xlim(-0.75, len(rows) - 0.25)
    ax.set_xticks(x, [f"{r['sensor']}\n({r['updates']} updates)" for r in rows], fontsize=8)
    ax.set_ylabel("NIS / dof [-] (1: consistent)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    return fig


# --- the report ---------------------------------------------------------------------------


def _statistics(store: CampaignStore, rows: Sequence[Mapping]) -> dict[int, dict]:
    out = {}
    for r in score.scored(rows):
        st = store.read_stats(int(r["index"]))
        if st is not None:
            out[int(r["index"])] = st
    return out


def compute(
    out_dir: str | Path, confidence: float | None = None, magnitude_bins: int | None = None
) -> dict[str, Any]:
    """Every number of the report (what report.json holds)."""
    store = CampaignStore(out_dir)
    header = store.read_header()
    if header is None:
        raise CampaignStoreError(f"{store.dir}: no campaign.json (not a campaign directory)")
    spec = header.get("spec", {})
    confidence = spec.get("confidence", 0.95) if confidence is None else confidence
    magnitude_bins = spec.get("magnitude_bins", 3) if magnitude_bins is None else magnitude_bins
    rows = sorted(store.finished().values(), key=lambda e: e["index"])
    trues, diag, m = score.confusion(rows)
    lat = score.latencies(rows)
    failed = [r for r in rows if r.get("status") == "failed"]
    return {
        "campaign": spec.get("name"),
        "header": {k: header.get(k) for k in ("created", "hashes", "version", "git", "bits_key")},
        "confidence": confidence,
        "runs": {
            "planned": spec.get("runs"),
            "finished": len(rows),
            "failed": len(failed),
            "scored": len(score.scored(rows)),
            "faulted": len(score.faulted(rows)),
            "fault_free": sum(1 for r in score.scored(rows) if not r.get("fault_kind")),
            "wall_s_median": float(np.median([r["wall_s"] for r in rows])) if rows else None,
            "simulated_h": float(sum(r.get("simulated_s") or 0.0 for r in rows)) / 3600.0,
        },
        "stated_false_alarm_rate_per_h": header.get("false_alarm_rate_per_h"),
        "overall": score.overall(rows, confidence),
        "by_kind": score.pd_table(rows, magnitude_bins, confidence),
        "false_alarms": score.false_alarm_rate(rows, confidence),
        "latency": {
            k: {
                "n": len(v),
                "median_s": float(np.median(v)),
                "p90_s": float(np.quantile(v, 0.9)),
                "max_s": float(v[-1]),
            }
            for k, v in lat.items()
        },
        "confusion": {"true": trues, "diagnosed": diag, "counts": m.tolist()},
        "roc": score.roc(rows, _statistics(store, rows)),
        "nis": score.nis_summary(rows, confidence),
        "failed_runs": [
            {"index": r["index"], "error": (r.get("error") or "").splitlines()[-1:]} for r in failed
        ],
        "_latencies": lat,
    }


def report(
    out_dir: str | Path, confidence: float | None = None, magnitude_bins: int | None = None
) -> dict[str, Path]:
    """Write the figures, report.html and report.json into ``out_dir/report`` (module
    docstring); returns name -> path."""
    numbers = compute(out_dir, confidence, magnitude_bins)
    lat = numbers.pop("_latencies")
    conf = numbers["confidence"]
    stated = numbers["stated_false_alarm_rate_per_h"]
    c = numbers["confusion"]
    figures = {
        "detection": figure_detection(numbers["by_kind"], conf),
        "false_alarms": figure_false_alarms(numbers["false_alarms"], stated, conf),
        "latency": figure_latency(lat),
        "confusion": figure_confusion(
            c["true"],
            c["diagnosed"],
            np.array(c["counts"], dtype=int).reshape(len(c["true"]), len(c["diagnosed"])),
        ),
        "roc": figure_roc(numbers["roc"], stated),
        "nis": figure_nis(numbers["nis"], conf),
    }
    out = Path(out_dir) / "report"
    out.mkdir(parents=True, exist_ok=True)
    paths = {name: _save(fig, out / f"{name}.png") for name, fig in figures.items()}
    paths["json"] = out / "report.json"
    paths["json"].write_text(json.dumps(json_safe(numbers), indent=2) + "\n")
    paths["html"] = out / "report.html"
    paths["html"].write_text(_html(numbers, paths))
    return paths


# --- the page -----------------------------------------------------------------------------

CAPTIONS = {
    "detection": "Probability of detection (an alarm at or after the onset) and of isolation to the right component, per fault kind and magnitude bin (quantiles of the sampled magnitudes).",
    "false_alarms": "Alarms before the onset and in fault-free runs, per hour of that time, against the system rate every threshold was derived from.",
    "latency": "Time from the onset to the first alarm, per kind, over the detected runs.",
    "confusion": "Each run once: its fault's target (or fault-free) against the first diagnosis after the onset (any diagnosis, for a fault-free run).",
    "roc": "Every threshold scaled by one factor; the recorded per-minute largest statistics re-thresholded (minutes over threshold count as alarms; approximate where a detector's reset after a real alarm matters).",
    "nis": "Accepted updates' normalised innovation squared, pooled over runs per sensor kind, per degree of freedom.",
}


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return html.escape(str(x))


def _p(p: Mapping) -> str:
    if not p["n"]:
        return "-"
    return f"{p['k']}/{p['n']} = {p['p']:.2f} [{p['lo']:.2f}, {p['hi']:.2f}]"


def _table(head: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    trs = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in body)
    return f"<table><tr>{th}</tr>{trs}</table>"


def _html(n: Mapping, paths: Mapping[str, Path]) -> str:
    conf = f"{n['confidence']:.0%}"
    runs, fa = n["runs"], n["false_alarms"]
    kinds = _table(
        ["kind", "magnitude bin", "runs", f"Pd [{conf} CI]", f"correct isolation [{conf} CI]", "latency median [s]", "latency p90 [s]"],
        [[_fmt(r["kind"]), _fmt(r["magnitude"]), str(r["runs"]), _p(r["pd"]), _p(r["isolation"]),
          _fmt(r["latency_median_s"]), _fmt(r["latency_p90_s"])] for r in n["by_kind"]],
    )  # fmt: skip
    nis = _table(
        ["sensor kind", "updates", "NIS/dof", f"{conf} band", "inside"],
        [[_fmt(r["sensor"]), str(r["updates"]), _fmt(r["nis_per_dof"], 4), f"[{r['band_lo']:.4f}, {r['band_hi']:.4f}]", str(r["inside"])] for r in n["nis"]],
    )  # fmt: skip
    failed = _table(
        ["run", "error (last line)"],
        [[str(f["index"]), _fmt(" ".join(f["error"]))] for f in n["failed_runs"]],
    )
    imgs = "".join(
        f"<figure><img alt='{name}' src='data:image/png;base64,{base64.b64encode(paths[name].read_bytes()).decode()}'>"
        f"<figcaption>{html.escape(CAPTIONS[name])}</figcaption></figure>"
        for name in FIGURES
    )
    h = n["header"]
    hashes = ", ".join(f"{k} {v[:12]}" for k, v in (h.get("hashes") or {}).items())
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>Campaign {_fmt(n["campaign"])}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}}
table{{border-collapse:collapse;margin:1em 0;font-size:0.9em}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:left}}
th{{background:#f0f0f0}}figure{{margin:1.5em 0}}img{{max-width:100%}}figcaption{{color:#555;font-size:0.9em}}</style></head>
<body><h1>Campaign {_fmt(n["campaign"])}</h1>
<p>{runs["finished"]} of {_fmt(runs["planned"])} runs finished ({runs["failed"]} failed); {runs["scored"]} scored with the awareness
({runs["faulted"]} with a fault that acted, {runs["fault_free"]} fault-free); {runs["simulated_h"]:.1f} simulated hours,
median wall time per run {_fmt(runs["wall_s_median"])} s. Code {_fmt(h.get("version"))} ({_fmt(h.get("git"))}); hashes: {html.escape(hashes)}.</p>
<h2>Summary</h2>
<p>All kinds: Pd {_p(n["overall"]["pd"])}; correct isolation {_p(n["overall"]["isolation"])}.
False alarms: {fa["alarms"]} in {fa["hours"]:.2f} fault-free hours = {_fmt(fa["rate_per_h"])} per hour, {conf} interval
[{_fmt(fa["lo"])}, {_fmt(fa["hi"])}] (Garwood); stated rate {_fmt(n["stated_false_alarm_rate_per_h"])} per hour.</p>
<h2>By fault kind and magnitude</h2>{kinds}
<h2>Figures</h2>{imgs}
<h2>Consistency</h2>{nis}
<h2>Failed runs</h2>{failed if n["failed_runs"] else "<p>none</p>"}
</body></html>
"""


__all__ = ["FIGURES", "compute", "report"]
