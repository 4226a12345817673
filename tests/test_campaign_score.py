"""Campaign metrics against hand-computed references, and the report written from a campaign
directory (PNG figures, one self-contained HTML page, report.json)."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from awareness.campaign import score
from awareness.campaign.outcome import _awareness_columns
from awareness.campaign.report import FIGURES, report
from awareness.campaign.store import CampaignStore
from awareness.onboard.detection.statistics import rate_interval


def test_clopper_pearson_against_textbook_values():
    # 0 of 10 at 95 %: upper 1 - 0.025**(1/10) = 0.3085 (Clopper & Pearson 1934; the "rule of
    # three" is its large-n approximation); 10 of 10: lower 0.6915; 5 of 10: [0.1871, 0.8129]
    # (Brown, Cai & DasGupta 2001, Statist. Sci. 16(2), the exact interval's example).
    assert score.clopper_pearson(0, 10) == pytest.approx((0.0, 0.3085), abs=5e-5)
    assert score.clopper_pearson(10, 10) == pytest.approx((0.6915, 1.0), abs=5e-5)
    assert score.clopper_pearson(5, 10) == pytest.approx((0.1871, 0.8129), abs=5e-5)
    assert score.clopper_pearson(0, 10)[1] == pytest.approx(1.0 - 0.025 ** (1 / 10), rel=1e-12)


def test_wilson_against_textbook_values():
    # Wilson (1927) score interval at 95 %: 5/10 -> [0.2366, 0.7634]; 0/10 -> [0, 0.2775]
    # (Newcombe 1998, Statist. Med. 17, table I, method 3).
    assert score.wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=5e-5)
    assert score.wilson(0, 10) == pytest.approx((0.0, 0.2775), abs=5e-5)
    with pytest.raises(ValueError):
        score.clopper_pearson(11, 10)


def _row(
    i,
    kind=None,
    detected=None,
    correct=None,
    fa=0,
    hours=1.0,
    mag=None,
    latency=None,
    diag=None,
    target=None,
    onset=None,
):
    return {
        "index": i, "status": "ok", "has_awareness": True, "fault_kind": kind, "fault_acted": kind is not None,
        "fault_target": target, "fault_onset_s": onset, "fault_magnitude": mag, "detected": detected,
        "isolation_correct": correct, "false_alarms": fa, "exposure_h": hours, "latency_s": latency,
        "diagnosis_component": diag or "unknown", "wall_s": 0.5, "simulated_s": 3600.0 * hours,
    }  # fmt: skip


def test_false_alarms_per_hour_reuse_garwood():
    rows = [_row(0, fa=2, hours=4.0), _row(1, fa=0, hours=6.0), {"index": 2, "status": "failed"}]
    fa = score.false_alarm_rate(rows)
    assert (fa["alarms"], fa["hours"], fa["rate_per_h"]) == (2, 10.0, 0.2)
    # Garwood's exact interval of 2 events, [0.2422, 7.2247] per unit exposure (Ulm 1990,
    # Am. J. Epidemiol. 131(2), table 1), here per 10 h.
    assert (fa["lo"], fa["hi"]) == pytest.approx((0.02422, 0.72247), abs=5e-5)
    assert (fa["lo"], fa["hi"]) == rate_interval(2, 10.0)
    assert score.false_alarm_rate([])["rate_per_h"] is None


def test_pd_and_isolation_by_kind_and_magnitude_bin():
    rows = [
        _row(0, "a", True, True, mag=1.0, latency=10.0),
        _row(1, "a", True, False, mag=2.0, latency=20.0),
        _row(2, "a", False, False, mag=10.0),
        _row(3, "a", True, True, mag=20.0, latency=40.0),
        _row(4, "b", True, True, latency=5.0),
        _row(5),  # fault-free: in no Pd
    ]
    table = score.pd_table(rows, n_bins=2)
    a = [r for r in table if r["kind"] == "a"]
    assert [r["magnitude"] for r in a] == ["[1, 6]", "[6, 20]", "all"]
    assert [(r["pd"]["k"], r["pd"]["n"]) for r in a] == [(2, 2), (1, 2), (3, 4)]
    assert [(r["isolation"]["k"], r["isolation"]["n"]) for r in a] == [(1, 2), (1, 2), (2, 4)]
    assert a[2]["pd"]["lo"] == pytest.approx(score.clopper_pearson(3, 4)[0])
    assert a[2]["latency_median_s"] == 20.0
    (b,) = [r for r in table if r["kind"] == "b"]
    assert b["magnitude"] == "-" and b["pd"]["p"] == 1.0
    over = score.overall(rows)
    assert (over["pd"]["k"], over["pd"]["n"]) == (4, 5)
    name, width = score.widest_interval(rows)
    lo, hi = score.clopper_pearson(1, 1)  # kind b, one run: the widest
    assert width == pytest.approx(hi - lo) and "of b" in name
    assert score.running(rows)["pd"] == pytest.approx(0.8)


def test_confusion_matrix_with_unknown_and_fault_free():
    rows = [
        _row(0, "k", target="wheel_1", diag="wheel_1"),
        _row(1, "k", target="wheel_1", diag="wheel_2"),
        _row(2, "k", target="wheel_2"),  # no diagnosis
        _row(3, diag="battery_1"),  # a false diagnosis in a fault-free run
        _row(4),
    ]
    trues, diag, m = score.confusion(rows)
    assert trues == ["wheel_1", "wheel_2", score.FAULT_FREE]
    assert diag == ["battery_1", "wheel_1", "wheel_2", "unknown"]
    assert m.tolist() == [[0, 1, 1, 0], [0, 0, 0, 1], [1, 0, 0, 1]]


def _stats(times, ratios, test="t:cusum:0"):
    return {
        "elapsed_s": np.asarray(times, float),
        "test": np.array([test] * len(times), dtype=object),
        "kind": np.array(["cusum"] * len(times), dtype=object),
        "max_statistic": 10.0 * np.asarray(ratios, float),
        "threshold": np.full(len(times), 10.0),
    }


def test_roc_by_rethresholding_against_a_hand_count():
    # Run 0: onset 120 s; its minute before the onset peaks at 0.5 of the threshold, after it
    # at 0.8 and 3.0 (a second test at 0.9 in the last minute: the largest per minute counts).
    # Run 1: fault-free, 4 minutes at 0.2, 1.5, 0.3, 2.5. Fault-free time 120 + 240 s = 0.1 h.
    s0 = _stats([60, 120, 180], [0.5, 0.8, 3.0])
    extra = _stats([180], [0.9], test="u:chi2")
    s0 = {k: np.concatenate([s0[k], extra[k]]) for k in s0}
    rows = [
        _row(0, "k", True, True, hours=120 / 3600, onset=120.0),
        _row(1, hours=240 / 3600),
    ]
    r = score.roc(
        rows, {0: s0, 1: _stats([60, 120, 180, 240], [0.2, 1.5, 0.3, 2.5])}, [1.0, 2.0, 4.0]
    )
    assert r["hours"] == pytest.approx(0.1)
    assert r["fa_per_h"] == pytest.approx([20.0, 10.0, 0.0])  # {1.5, 2.5}, {2.5}, {} per 0.1 h
    assert r["pd"]["k"] == [1.0, 1.0, 0.0] and r["pd"]["all"] == [1.0, 1.0, 0.0]
    # a threshold-free check after the onset (statistic +inf) detects at any scale
    check = {"elapsed_s": np.array([200.0]), "test": np.array(["silent:x"], object),
             "kind": np.array(["check"], object), "max_statistic": np.array([math.inf]),
             "threshold": np.array([1.0])}  # fmt: skip
    s0c = {k: np.concatenate([s0[k], check[k]]) for k in s0}
    assert score.roc(rows, {0: s0c}, [4.0, 100.0])["pd"]["k"] == [1.0, 1.0]


def test_nis_is_pooled_per_degree_of_freedom_with_its_band():
    rows = [
        {"status": "ok", "nis_star_tracker_sum": 290.0, "nis_star_tracker_count": 100, "nis_star_tracker_dof": 300},
        {"status": "ok", "nis_star_tracker_sum": 310.0, "nis_star_tracker_count": 100, "nis_star_tracker_dof": 300},
    ]  # fmt: skip
    (s,) = score.nis_summary(rows)
    assert s["sensor"] == "star_tracker" and s["dof"] == 600 and s["nis_per_dof"] == 1.0
    from scipy import stats

    assert s["band_lo"] == pytest.approx(stats.chi2.ppf(0.025, 600) / 600) and s["inside"]


def test_a_run_row_counts_false_alarms_before_the_onset_and_latency_after_it():
    t0 = 1000.0
    rec = SimpleNamespace(
        t0_s=t0,
        simulated_s=600.0,
        awareness={
            "alarms": [{"t_s": t0 + 50.0, "test": "a"}, {"t_s": t0 + 130.0, "test": "b"}, {"t_s": t0 + 140.0, "test": "c"}],
            "diagnoses": [{"t_s": t0 + 60.0, "component": "x", "fault_class": "bias"},
                          {"t_s": t0 + 190.0, "component": "wheel_1", "fault_class": "wheel_failure"}],
            "actions": [], "explained_alarms": {"b": 3},
        },
    )  # fmt: skip
    row = _awareness_columns(rec, 120.0, "wheel_1")
    assert (row["false_alarms"], row["detected"], row["latency_s"], row["detecting_test"]) == (
        1,
        True,
        10.0,
        "b",
    )
    assert (row["diagnosis_component"], row["isolation_latency_s"], row["isolation_correct"]) == (
        "wheel_1",
        70.0,
        True,
    )
    assert row["false_diagnoses"] == 1 and row["exposure_h"] == pytest.approx(120 / 3600)
    free = _awareness_columns(rec, None, None)
    assert (free["false_alarms"], free["detected"], free["exposure_h"]) == (
        3,
        None,
        pytest.approx(600 / 3600),
    )
    assert free["diagnosis_component"] == "x" and free["isolation_correct"] is None


def test_the_report_writes_figures_a_page_and_its_numbers(tmp_path):
    store = CampaignStore(tmp_path)
    store.stats_dir.mkdir(parents=True)
    store.open({"hashes": {"spec": "s", "scenario": "c", "code": "k"}, "spec": {"name": "synthetic", "runs": 5, "confidence": 0.9},
                "false_alarm_rate_per_h": 0.01})  # fmt: skip
    rows = [
        _row(0, "wheel_failure", True, True, hours=0.03, latency=1.0, target="wheel_1", diag="wheel_1", onset=108.0),
        _row(1, "battery_cell_short", True, True, hours=0.03, mag=2.0, latency=7.0, target="battery_1", diag="battery_1", onset=108.0),
        _row(2, "battery_cell_short", False, False, hours=0.03, mag=0.6, target="battery_2", onset=108.0),
        _row(3, fa=1, hours=0.1),
        {"index": 4, "status": "failed", "error": "Traceback ...\nRuntimeError: wheel model exploded", "wall_s": 0.1},
    ]  # fmt: skip
    rows[0] |= {
        "nis_star_tracker_sum": 880.0,
        "nis_star_tracker_count": 300,
        "nis_star_tracker_dof": 900,
    }
    with store.appender() as append:
        for r in rows:
            if r["status"] == "ok":
                store.write_stats(r["index"], _stats([60, 120, 180], [0.3, 2.0, 5.0]))
            append(r)
    paths = report(tmp_path)
    for name in FIGURES:
        assert paths[name].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    page = paths["html"].read_text()
    assert page.count("data:image/png;base64,") == len(FIGURES) and "<img" in page
    assert "wheel model exploded" in page and "src='report/" not in page  # self-contained
    numbers = json.loads(paths["json"].read_text())
    assert numbers["confidence"] == 0.9 and numbers["runs"]["failed"] == 1
    assert numbers["overall"]["pd"]["k"] == 2 and numbers["overall"]["pd"]["n"] == 3
    assert numbers["false_alarms"]["alarms"] == 1
    assert numbers["confusion"]["true"][-1] == score.FAULT_FREE
    assert numbers["nis"][0]["sensor"] == "star_tracker"
