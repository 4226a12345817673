"""Run directories that lose nothing, through the real command: ``awareness run`` in-process
(``main([...])``) and, for Ctrl-C and the console script, as a subprocess.

What is checked: --out is checked before simulating and replaced whole (never mixed with an
older run); Ctrl-C and errors mid-run write what was computed; --duration is bounded by the
record's size; late faults; --record-measurements; the record's types and units; the help and
``awareness faults``.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import sim.world
from awareness.cli import main
from sim.scenario import default_scenario

RUN_FILES = {"record.parquet", "summary.json", "scenario.json"}
STEPS = default_scenario().steps
FULL_DAY_ROWS = int(86400.0 // STEPS.record_s) + 1  # both ends included


def run(*args: str) -> int:
    """``awareness run ARGS --no-progress --no-plots`` in-process; its exit code."""
    return main(["run", *args, "--no-progress", "--no-plots"])


def fault_file(tmp_path: Path, *faults: dict, name: str = "faults.toml") -> Path:
    """A file of [[fault]] tables."""
    lines = []
    for f in faults:
        lines.append("[[fault]]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in f.items()]
        lines.append("")
    path = tmp_path / name
    path.write_text("\n".join(lines))
    return path


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def snapshot(d: Path) -> dict[str, tuple[bytes, int]]:
    """Every file under ``d`` with its content and mtime (to show nothing changed)."""
    return {
        str(p.relative_to(d)): (p.read_bytes(), p.stat().st_mtime_ns)
        for p in sorted(d.rglob("*"))
        if p.is_file()
    }


def leftovers(parent: Path) -> list[str]:
    """Temporary, probe or old directories a write may have left beside the run."""
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


WHEEL_FAULT = {"target": "wheel_3", "kind": "wheel_friction", "onset": "30s", "magnitude": 1e-4}
LATE_FAULT = {"target": "wheel_2", "kind": "wheel_friction", "onset": "2h", "magnitude": 1e-4}


# --- 1. --out: checked first, replaced whole, clear errors ----------------------------------------


def test_non_empty_out_is_refused_and_overwrite_replaces_it_whole(tmp_path, capsys):
    out = tmp_path / "run"
    assert run("--duration", "1min", "--truth-only", "--out", str(out)) == 0
    assert RUN_FILES <= {p.name for p in out.iterdir()}
    (out / "old.txt").write_text("a file of an older run")
    before = snapshot(out)
    capsys.readouterr()

    assert run("--duration", "1min", "--truth-only", "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "--overwrite" in err and "not empty" in err
    assert "Traceback" not in err
    assert snapshot(out) == before  # nothing changed

    assert run("--duration", "1min", "--truth-only", "--out", str(out), "--overwrite") == 0
    names = {p.name for p in out.iterdir()}
    assert "old.txt" not in names  # the older run's files do not sit beside the new ones
    assert RUN_FILES <= names
    assert summary(out)["complete"] is True
    assert leftovers(tmp_path) == []  # no temporary or old directory left behind


def test_out_that_is_a_file_or_under_a_file_is_a_clear_error(tmp_path, capsys):
    somefile = tmp_path / "somefile"
    somefile.write_text("not a directory")
    for out in (somefile, somefile / "sub", somefile / "sub" / "deeper"):
        assert run("--duration", "1min", "--truth-only", "--out", str(out)) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"error: --out {out}"), err
        assert "not a directory" in err and "Traceback" not in err
    assert somefile.read_text() == "not a directory"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["somefile"]


@pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root writes read-only directories"
)
def test_out_under_a_read_only_directory_is_a_clear_error(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert run("--duration", "1min", "--truth-only", "--out", str(ro / "run")) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"error: --out {ro / 'run'}: cannot be written"), err
        assert "Traceback" not in err
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


def test_overwrite_replaces_only_a_run_directory(tmp_path, capsys):
    """--overwrite on a directory that holds no run (a home directory, say) is refused."""
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work")
    before = snapshot(precious)
    assert run("--duration", "1min", "--truth-only", "--out", str(precious), "--overwrite") == 2
    err = capsys.readouterr().err
    assert "--out" in err and "not a run directory" in err
    assert snapshot(precious) == before


def test_bad_input_writes_nothing_not_even_the_parents(tmp_path, capsys):
    faults = fault_file(tmp_path, LATE_FAULT)
    out = tmp_path / "new" / "a" / "b"
    assert (
        run("--duration", "1min", "--truth-only", "--faults", str(faults), "--out", str(out)) == 2
    )
    assert "after the end" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


def test_run_directory_has_ordinary_permissions(tmp_path):
    """Renamed from a temporary directory, but with the permissions mkdir gives (not 0700)."""
    mask = os.umask(0o022)
    os.umask(mask)
    out = tmp_path / "run"
    assert run("--duration", "1min", "--truth-only", "--out", str(out)) == 0
    assert out.stat().st_mode & 0o777 == 0o777 & ~mask


def test_a_directory_filled_during_the_run_keeps_the_run_beside_it(tmp_path, capsys, monkeypatch):
    """If --out gets files while simulating (another run, say), the computed run is not lost."""
    out = tmp_path / "run"
    run_ticks = sim.world.World._after_ticks  # every stretch of ticks of the World ends in it

    def intruding(self, m, *rest):
        if self.clock.elapsed_s >= 10.0 and not out.exists():
            out.mkdir()
            (out / "intruder.txt").write_text("someone else's")
        return run_ticks(self, m, *rest)

    monkeypatch.setattr(sim.world.World, "_after_ticks", intruding)
    assert run("--duration", "1min", "--truth-only", "--out", str(out)) == 1
    err = capsys.readouterr().err
    assert "--out" in err and "written to" in err and "Traceback" not in err
    assert [p.name for p in out.iterdir()] == ["intruder.txt"]
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("run-")]
    assert len(kept) == 1 and str(kept[0]) in err
    assert RUN_FILES <= {p.name for p in kept[0].iterdir()}
    assert summary(kept[0])["complete"] is True
    assert leftovers(tmp_path) == []


# --- 2. Ctrl-C and errors mid-run write what was computed ----------------------------------------


@pytest.mark.skipif(os.name != "posix", reason="SIGINT to a child process is POSIX")
def test_ctrl_c_mid_run_writes_what_was_computed(tmp_path):
    """A real process, a real SIGINT: exit 130, summary.json says incomplete and why."""
    err_path = tmp_path / "stderr.txt"
    cmd = [sys.executable, "-m", "awareness.cli", "run", "--duration", "1d", "--no-plots"]
    cmd += ["--truth-only", "--out", "run"]
    with err_path.open("w") as err_file:
        # SIGINT as a terminal delivers it, even if this test runs where it is ignored (a
        # background job inherits SIG_IGN, and Python then never raises KeyboardInterrupt)
        proc = subprocess.Popen(
            cmd,
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=err_file,
            text=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        try:
            deadline = time.monotonic() + 20.0
            while "simulating" not in err_path.read_text() and time.monotonic() < deadline:
                assert proc.poll() is None, err_path.read_text()
                time.sleep(0.1)
            assert "simulating" in err_path.read_text(), "the run never started"
            time.sleep(1.5)  # some rows computed
            assert proc.poll() is None, "the run ended before Ctrl-C"
            proc.send_signal(signal.SIGINT)
            stdout, _ = proc.communicate(timeout=20.0)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    err = err_path.read_text()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    out = tmp_path / "run"
    s = summary(out)
    assert s["complete"] is False
    assert "interrupted" in s["reason"] and "Ctrl-C" in s["reason"]
    rows = pq.read_metadata(out / "record.parquet").num_rows
    assert 1 < rows < FULL_DAY_ROWS
    assert rows == s["rows"]
    assert 0.0 < s["simulated_s"] < s["requested_s"] == 86400.0
    assert "record in run" in stdout


def test_an_error_mid_run_writes_what_was_computed(tmp_path, capsys, monkeypatch):
    run_ticks = sim.world.World._after_ticks  # every stretch of ticks of the World ends in it

    def failing(self, m, *rest):
        if self.clock.tick >= round(30.0 / self.clock.dt_s):  # 30 s in
            raise RuntimeError("reaction wheel model diverged")
        return run_ticks(self, m, *rest)

    monkeypatch.setattr(sim.world.World, "_after_ticks", failing)
    out = tmp_path / "run"
    assert run("--duration", "2min", "--out", str(out)) == 1
    err = capsys.readouterr().err
    assert "reaction wheel model diverged" in err and "Traceback" not in err
    s = summary(out)
    assert s["complete"] is False
    assert "RuntimeError" in s["reason"] and "reaction wheel model diverged" in s["reason"]
    rows = pq.read_metadata(out / "record.parquet").num_rows
    assert rows == s["rows"] == int(30.0 // STEPS.record_s) + 1  # t = 0 .. 30 s
    assert s["simulated_s"] == pytest.approx(30.0 // STEPS.record_s * STEPS.record_s)
    assert s["requested_s"] == 120.0


def test_ctrl_c_in_process_writes_the_run_and_skips_the_figures(tmp_path, capsys, monkeypatch):
    run_ticks = sim.world.World._after_ticks

    def interrupted(self, m, *rest):
        if self.clock.tick >= round(30.0 / self.clock.dt_s):
            raise KeyboardInterrupt
        return run_ticks(self, m, *rest)

    monkeypatch.setattr(sim.world.World, "_after_ticks", interrupted)
    out = tmp_path / "run"
    assert main(["run", "--duration", "2min", "--no-progress", "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and f"awareness plot {out}" in err and "Traceback" not in err
    s = summary(out)
    assert s["complete"] is False and "interrupted" in s["reason"]
    assert s["rows"] == int(30.0 // STEPS.record_s) + 1
    assert not list(out.glob("*.png"))  # Ctrl-C means leave now: no figures drawn


# --- 3. --duration bounded by what the record can hold -------------------------------------------


def test_a_duration_the_record_cannot_hold_is_refused_at_once(tmp_path, capsys, monkeypatch):
    import awareness.harness.runner as runner

    def no_allocation(*args, **kwargs):
        raise AssertionError("the record was allocated")

    monkeypatch.setattr(runner, "Recorder", no_allocation)
    out = tmp_path / "run"
    t0 = time.perf_counter()
    assert run("--duration", "100000d", "--out", str(out)) == 2
    assert time.perf_counter() - t0 < 10.0
    err = capsys.readouterr().err
    # (on a machine's first run the warm-up's announcement comes first: the error is the last
    # line)
    assert err.splitlines()[-1].startswith("error: --duration") and "GiB" in err
    assert re.search(r"\d+(\.\d+)? GiB", err)
    assert not out.exists()


# --- 4. faults: late, counted, validated on --truth-only -----------------------------------------


def test_a_fault_after_the_end_is_an_error(tmp_path, capsys):
    faults = fault_file(tmp_path, WHEEL_FAULT, LATE_FAULT)
    out = tmp_path / "run"
    assert run("--duration", "2min", "--faults", str(faults), "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert "'f2'" in err and "after the end" in err and "--allow-late-faults" in err
    assert "'f1'" not in err
    assert not out.exists()


def test_a_late_fault_is_a_warning_with_allow_late_faults(tmp_path, capsys):
    faults = fault_file(tmp_path, WHEEL_FAULT, LATE_FAULT)
    out = tmp_path / "run"
    args = ["--duration", "2min", "--faults", str(faults), "--out", str(out)]
    assert run(*args, "--allow-late-faults") == 0
    err = capsys.readouterr().err
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    late = [w for w in warnings if "'f2'" in w]
    assert len(late) == 1 and "after the end" in late[0], err  # once, not once per step
    assert len(set(warnings)) == len(warnings), err  # no warning repeated
    assert "'f1'" not in err
    s = summary(out)
    assert s["faults_specified"] == 2
    assert s["faults_injected"] == 1  # the faults that acted
    log = json.loads((out / "faults.json").read_text())
    assert [e["fault_id"] for e in log["entries"] if e["event"] == "onset"] == ["f1"]


def test_faults_are_validated_on_the_truth_only_path(tmp_path, capsys):
    out = tmp_path / "run"
    bad = fault_file(tmp_path, {**WHEEL_FAULT, "target": "wheel_9"}, name="bad.toml")
    assert run("--duration", "1min", "--truth-only", "--faults", str(bad), "--out", str(out)) == 2
    err = capsys.readouterr().err
    last = err.splitlines()[-1]  # after the warm-up's announcement on a machine's first run
    assert last.startswith("error:") and "wheel_9" in last and "Traceback" not in err
    gyro = {"target": "gyro", "kind": "bias", "onset": "30s", "magnitude": 0.1}
    sensor = fault_file(tmp_path, gyro, name="sensor.toml")
    assert (
        run("--duration", "1min", "--truth-only", "--faults", str(sensor), "--out", str(out)) == 2
    )
    err = capsys.readouterr().err
    assert "'gyro'" in err and "no sensors" in err and "Traceback" not in err
    assert not out.exists()


# --- 5. --record-measurements ---------------------------------------------------------------------

GYRO_BIAS = {"target": "gyro", "kind": "bias", "onset": "60s", "magnitude": 0.5}


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    """Three 2-min closed-loop runs with measurements: seed 1, seed 2, seed 1 + a gyro bias."""
    d = tmp_path_factory.mktemp("measured")
    faults = fault_file(d, GYRO_BIAS)
    # On perfect knowledge, and the small body on its elements in every run: the seed then
    # changes the sensor noise only (on the estimators, or with the per-run ephemeris
    # dispersion, it changes the truth too).
    scenario = d / "undispersed.toml"
    scenario.write_text("[small_body]\nephemeris_sigma_m = 0.0\nephemeris_sigma_m_s = 0.0\n")
    runs = {
        "seed1": ["--seed", "1"],
        "seed2": ["--seed", "2"],
        "bias": ["--seed", "1", "--faults", str(faults)],
    }
    for name, extra in runs.items():
        code = run(
            str(scenario),
            "--knowledge",
            "perfect",
            "--duration",
            "2min",
            "--record-measurements",
            "--out",
            str(d / name),
            *extra,
        )
        assert code == 0
    return d


def _sensor(out: Path, sensor_id: str) -> tuple[np.ndarray, np.ndarray]:
    """(elapsed_s, values) of one sensor in measurements.parquet."""
    tbl = pq.read_table(out / "measurements.parquet")
    rows = np.array(tbl.column("sensor_id").to_pylist()) == sensor_id
    values = tbl.column("value").to_pylist()
    return (
        tbl.column("elapsed_s").to_numpy()[rows],
        np.array([values[k] for k in np.flatnonzero(rows)]),
    )


def test_measurements_parquet_has_its_columns_and_units(measured):
    out = measured / "seed1"
    schema = pq.read_schema(out / "measurements.parquet")
    assert schema.names == ["t_s", "elapsed_s", "t_avail_s", "sensor_id", "valid", "value"]
    for f in schema:
        assert f.metadata and f.metadata.get(b"unit"), f.name
    assert schema.field("t_s").metadata[b"unit"].startswith(b"s")
    assert schema.field("elapsed_s").metadata[b"unit"] == b"s"
    assert str(schema.field("valid").type) == "bool"
    tbl = pq.read_table(out / "measurements.parquet")
    assert tbl.num_rows > 100
    ids = set(tbl.column("sensor_id").to_pylist())
    assert {"gyro", "star_tracker_1"} <= ids
    assert ids <= set(summary(out)["measurements"])  # the counts name the same sensors
    elapsed = tbl.column("elapsed_s").to_numpy()
    assert elapsed.min() >= 0.0 and elapsed.max() <= 120.0
    t_s, t_avail = tbl.column("t_s").to_numpy(), tbl.column("t_avail_s").to_numpy()
    assert np.all(t_avail >= t_s)


def test_a_different_seed_changes_the_measurements_not_the_truth(measured):
    """In closed loop on perfect knowledge the flight software does not read measurements, so
    the seed changes the sensor noise (and the gyro's own random bias) and nothing else."""
    a = pq.read_table(measured / "seed1" / "record.parquet")
    b = pq.read_table(measured / "seed2" / "record.parquet")
    assert a.column_names == b.column_names
    bias = [n for n in a.column_names if n.startswith("gyro_bias_b_")]
    assert len(bias) == 3 and not np.array_equal(a.column(bias[0]), b.column(bias[0]))
    for name in sorted(set(a.column_names) - set(bias)):
        x, y = a.column(name).to_numpy(), b.column(name).to_numpy()
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name
    assert summary(measured / "seed1")["seed"] == 1 and summary(measured / "seed2")["seed"] == 2
    t1, g1 = _sensor(measured / "seed1", "gyro")
    t2, g2 = _sensor(measured / "seed2", "gyro")
    assert np.array_equal(t1, t2)
    assert not np.array_equal(g1, g2)
    s1, s2 = (
        _sensor(measured / "seed1", "star_tracker_1")[1],
        _sensor(measured / "seed2", "star_tracker_1")[1],
    )
    assert not np.array_equal(s1, s2)


def test_a_sensor_fault_changes_the_measurements_after_its_onset_only(measured):
    t, clean = _sensor(measured / "seed1", "gyro")
    tf, biased = _sensor(measured / "bias", "gyro")
    assert np.array_equal(t, tf) and len(t) > 5
    before, after = t < 60.0, t >= 60.0
    assert before.sum() >= 3 and after.sum() >= 3
    np.testing.assert_array_equal(biased[before], clean[before])
    np.testing.assert_allclose(biased[after] - clean[after], 0.5, rtol=1e-9)
    assert summary(measured / "bias")["faults_injected"] == 1


def test_record_measurements_needs_sensors(tmp_path, capsys):
    out = tmp_path / "run"
    assert (
        run("--duration", "1min", "--truth-only", "--record-measurements", "--out", str(out)) == 2
    )
    err = capsys.readouterr().err
    assert "--record-measurements" in err and "no sensors" in err
    assert not out.exists()


# --- 6. record types and units --------------------------------------------------------------------


@pytest.fixture(scope="module")
def columns():
    from awareness.harness.runner import build

    return build(default_scenario(), knowledge="perfect").columns()


def test_record_types_and_units(measured, columns):
    schema = pq.read_schema(measured / "seed1" / "record.parquet")
    types = {f.name: str(f.type) for f in schema}
    for name in ("mode", "tcm_count"):
        assert types[name] == "int64", name
    for name in ("transmitting", "burning", "desat_active", "transmit_cmd", "center_is_small_body"):
        assert types[name] == "bool", name
    for f in schema:
        assert f.metadata and f.metadata.get(b"unit"), f"{f.name} has no unit"
    # the file holds exactly the declared columns, with their declared units and types
    parquet_type = {"float": "double", "int": "int64", "bool": "bool"}
    declared = {n: c for c in columns for n in c.names()}
    assert set(declared) == set(schema.names)
    for name, c in declared.items():
        assert schema.field(name).metadata[b"unit"].decode() == c.unit, name
        assert types[name] == parquet_type[c.dtype], name


#: Name suffix -> unit, compound suffixes first (``dv_commanded_m_s`` is m/s, not s).
SUFFIX_UNITS = [
    ("_w_m2", "W/m^2"),
    ("_rad_s", "rad/s"),
    ("_m_s", "m/s"),
    ("_dbhz", "dB-Hz"),
    ("_db", "dB"),
    ("_bps", "bit/s"),
    ("_bytes", "B"),
    ("_wh", "Wh"),
    ("_deg", "deg"),
    ("_rad", "rad"),
    ("_kg", "kg"),
    ("_nm", "N m"),
    ("_n", "N"),
    ("_w", "W"),
    ("_v", "V"),
    ("_a", "A"),
    ("_k", "K"),
    ("_m", "m"),
    ("_s", "s"),
]
#: Units a reader would not assume: a column in one of these says so in its name.
NON_SI = {"Wh": "_wh", "deg": "_deg", "dB-Hz": "_dbhz", "dB": "_db", "B": "_bytes"}


def test_unit_suffixes_of_column_names_match_their_units(columns):
    problems = []
    for c in columns:
        base = c.name  # a vector column's suffix is on its base name (before _x, _1, ...)
        suffix = next((s for s, _ in SUFFIX_UNITS if base.endswith(s)), None)
        if suffix is not None:
            unit = dict(SUFFIX_UNITS)[suffix]
            ok = c.unit.startswith("s ") if base == "t_s" else c.unit == unit
            if not ok:
                problems.append(f"{base}: name says {unit!r}, unit is {c.unit!r}")
        if c.unit in NON_SI and not base.endswith(NON_SI[c.unit]):
            problems.append(f"{base}: unit {c.unit!r} but no {NON_SI[c.unit]} in the name")
    assert not problems, "\n".join(problems)
    assert len(columns) > 40  # the check saw the record, not an empty list


# --- 7. help and `awareness faults` ---------------------------------------------------------------


def test_run_help_shows_examples(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["run", "--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    assert "examples:" in text and "awareness run --duration" in text
    assert "--overwrite" in text and "--record-measurements" in text and "exit codes" in text


def test_console_script_help():
    script = Path(sys.executable).with_name("awareness")
    if not script.exists():
        pytest.skip("the awareness console script is not installed beside this Python")
    done = subprocess.run(
        [str(script), "run", "--help"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert "examples:" in done.stdout


def test_faults_lists_every_kind_with_all_its_targets(capsys):
    from faults import kinds_table
    from sim.scenario import sensors_config
    from sim.sensors import sensor_names

    assert main(["faults"]) == 0
    text = capsys.readouterr().out
    rows = {}
    for line in text.splitlines():
        m = re.match(r"\| `(\w+)` \|.*\| ([^|]*) \|$", line)
        if m:
            rows[m.group(1)] = [t.strip() for t in m.group(2).split(",")]
    assert set(rows) == {r["kind"] for r in kinds_table()}
    assert "..." not in text.split("a fault file holds")[0]  # no target left out
    assert rows["wheel_friction"] == ["wheel_1", "wheel_2", "wheel_3", "wheel_4"]
    assert {"gyro", "star_tracker_1"} <= set(rows["bias"])
    sensors = set(sensor_names(sensors_config(default_scenario())))
    assert {"wheel_tach_4", "sun_sensor_mz"} <= set(rows["bias"]) <= sensors
    world = sim.world.World(default_scenario())
    known = set(world.components) | sensors
    for kind, targets in rows.items():
        assert set(targets) <= known, kind
    assert "[[fault]]" in text  # the example of a fault file
