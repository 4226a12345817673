"""The examples (scripts with a main()) and the command line, as a user runs them."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import matplotlib
import numpy as np
import pytest

from awareness.cli import main as cli

matplotlib.use("Agg")
ROOT = Path(__file__).resolve().parents[1]


def _example(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fault_injection_example_logs_every_fault(tmp_path):
    entries = _example("fault_injection").main(["--minutes", "21", "--out", str(tmp_path)])
    kinds = [(e.fault_id, e.event) for e in entries]
    assert ("gyro-jump", "onset") in kinds
    assert sum(1 for e in entries if e.event == "end") == 1  # the string loss ends at 20 min
    assert [e.elapsed_s for e in entries] == [300.0, 600.0, 900.0, 1200.0]
    t0 = (2462931.5 - 2451545.0) * 86400.0  # the default epoch, TDB seconds since J2000
    assert [e.t_s - t0 for e in entries] == [300.0, 600.0, 900.0, 1200.0]


@pytest.mark.slow
def test_case_study_example(tmp_path):
    summary = _example("case_study").main(["--hours", "0.5", "--out", str(tmp_path)])
    assert summary["knowledge_source"].startswith("estimated")
    assert (tmp_path / "power.png").exists() and (tmp_path / "modes.json").exists()
    assert (tmp_path / "estimation.png").exists()


def test_cli_run_truth_only_and_plot(tmp_path, capsys):
    out = tmp_path / "run"
    assert (
        cli(["run", "--duration", "2min", "--out", str(out), "--no-progress", "--truth-only"]) == 0
    )
    assert "real-time factor" in capsys.readouterr().out
    assert json.loads((out / "summary.json").read_text())["simulated_s"] == 120.0
    assert cli(["plot", str(out)]) == 0
    assert (out / "navigation.png").exists()


def test_cli_bad_fault_stops_before_anything_is_written(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[fault]]\ntarget = "wheel_9"\nkind = "wheel_failure"\nonset = "1h"\n')
    out = tmp_path / "never"
    assert cli(["run", "--faults", str(bad), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "unknown target 'wheel_9'" in err and "wheel_1" in err
    assert not out.exists()
    neg = tmp_path / "neg.toml"
    neg.write_text(
        '[[fault]]\ntarget = "gyro"\nkind = "bias"\nonset = 10\nduration = -5\nmagnitude = 1e-3\n'
    )
    assert cli(["run", "--faults", str(neg), "--out", str(out), "--no-progress"]) == 2
    assert "duration" in capsys.readouterr().err
    assert not out.exists()


def test_cli_bad_scenario_and_duration(tmp_path, capsys):
    s = tmp_path / "s.toml"
    s.write_text("[spacecraft.battery]\ncapacity_wh = -3\n")
    assert cli(["run", str(s), "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert "spacecraft.battery.capacity_wh: must be > 0" in capsys.readouterr().err
    assert cli(["run", "--duration", "soon", "--out", str(tmp_path / "x")]) == 2
    assert "--duration" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_cli_schema_lists_the_columns(capsys):
    assert cli(["schema"]) == 0
    text = capsys.readouterr().out
    assert "`battery_soc_{1,2}`" in text and "| `mode` |" in text


def test_fidelity_mismatch_example(tmp_path):
    """HF truth against the LF onboard power model: the LF model, whose e = 0.28 against the HF
    cells' eta * 0.2945 = 0.286 at 28 C, runs high because the lit cells are warmer than 28 C
    (about -0.3 %/K): a bias of a few per cent, not zero and not tens of per cent."""
    s = _example("fidelity_mismatch").main(["--hours", "0.25", "--out", str(tmp_path)])
    assert s["rows"] > 50
    assert 0.0 < s["total_bias_rel"] < 0.10
    assert (tmp_path / "fidelity_mismatch.png").stat().st_size > 20_000


@pytest.mark.slow
def test_fault_mix_example_runs_on_estimates_without_a_nan():
    """examples/fault_mix.toml, 45 min of it (five of its six faults act): sensor faults while
    the flight software flies on its estimators; the run completes, every estimate stays finite
    and the faulty samples are gated or rejected with their reasons."""
    from awareness.harness.runner import simulate
    from faults import load_faults
    from sim.scenario import default_scenario

    specs = load_faults(Path(__file__).resolve().parents[1] / "examples" / "fault_mix.toml")
    with pytest.warns(UserWarning, match="never act"):  # the loss of track, at 1 h
        rec = simulate(default_scenario(), specs, duration_s=2700.0, seed=5, allow_late_faults=True)
    assert rec.complete
    for name, col in rec.table.items():
        if "_est" in name or name.startswith("sigma_") or name == "soc_sigma":
            assert np.all(np.isfinite(col)), name
    inn = rec.innovations
    gated = set(inn["sensor_id"][inn["reason"] == "gated"].tolist())
    assert {"star_tracker_1", "radiometric"} <= gated  # stuck, and spikes of 500 m
