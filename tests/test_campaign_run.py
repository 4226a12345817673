"""Running campaigns: the same runs table in this process, on a pool of worker processes and
on Dask; a campaign killed with SIGKILL resumes without losing or repeating a run; a failing
run is recorded with its traceback and the campaign goes on; a changed spec or code is
refused unless forced; Ctrl-C stops cleanly; the stopping rule; forked prefixes equal runs
from the start, bit for bit.

Runs are short (150 s of the default scenario with its awareness on, about 0.3 s each) so
that the file takes well under a minute on two cores.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

import awareness.campaign.engine as engine
import awareness.campaign.store as store_mod
from awareness.campaign import CampaignInterrupted, CampaignStoreError, run_campaign
from awareness.campaign.engine import simulate_forked
from awareness.campaign.spec import spec_from_dict
from awareness.campaign.store import CampaignStore, read_table
from awareness.harness.runner import simulate
from faults.spec import FaultSpec
from sim.scenario import default_scenario, with_overrides

ROOT = Path(__file__).resolve().parents[1]

SPEC_TOML = """
[campaign]
name = "t"
runs = 6
seed = 11
duration = 150

[dispersions]
initial_soc = { dist = "uniform", low = 0.8, high = 0.95 }

[faults]
fault_free_fraction = 0.3
onset = { dist = "uniform", low = 40, high = 80 }

[[faults.kinds]]
kind = "wheel_failure"

[[faults.kinds]]
kind = "battery_cell_short"
magnitude = { dist = "loguniform", low = 0.5, high = 5.0 }
"""
TABLE = tomllib.loads(SPEC_TOML)


def _spec(**campaign):
    t = json.loads(json.dumps(TABLE))
    t["campaign"].update(campaign)
    return spec_from_dict(t)


@pytest.fixture(autouse=True, scope="module")
def _fixed_code_hash():
    """Other work may change the source tree while these tests run; the code hash is pinned
    here (its refusal is tested with another value below)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(store_mod, "code_hash", lambda: "code-under-test")
        yield


def _table(out) -> dict:
    """The runs table (summaries.parquet, rebuilt from the manifest), less the wall times."""
    t = read_table(out)
    t.pop("wall_s")
    return t


def _same_tables(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        x, y = a[k], b[k]
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), k
        else:
            assert [np.asarray(v).tolist() for v in x] == [np.asarray(v).tolist() for v in y], k


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    result = run_campaign(_spec(), out, workers=0, progress=False)
    assert result.ran == 6 and result.failed == 0 and result.finished == 6
    return out


def test_the_reference_campaign_has_its_files_and_figures(reference):
    store = CampaignStore(reference)
    header = store.read_header()
    assert set(header["hashes"]) == {"spec", "scenario", "code"}
    entries = store.entries()
    assert [e["index"] for e in entries] == list(range(6))
    t = read_table(reference)
    for col in ("p_initial_soc", "fault_kind", "fault_target", "fault_onset_s", "fault_magnitude",
                "alarms", "first_detection_s", "latency_s", "diagnosis_component",
                "isolation_correct", "false_alarms", "wall_s", "record_hash"):  # fmt: skip
        assert col in t, col
    faulted = [e for e in entries if e["fault_kind"]]
    assert faulted and any(not e["fault_kind"] for e in entries)
    for e in faulted:  # the claims of tests/test_awareness_faults.py, at these magnitudes
        assert e["detected"] and e["isolation_correct"], e
        assert e["latency_s"] >= 0.0
    for e in entries:
        st = store.read_stats(e["index"])
        assert st is not None and len(st["test"]) > 0 and np.isfinite(st["threshold"]).all()


def test_a_pool_of_workers_gives_the_same_table(reference, tmp_path):
    result = run_campaign(_spec(), tmp_path / "pool", workers=2, progress=False)
    assert result.ran == 6
    _same_tables(_table(tmp_path / "pool"), _table(reference))


def test_dask_gives_the_same_table(reference, tmp_path):
    from distributed import LocalCluster

    # a scheduler's address, as for a cluster (here an in-process one, for speed)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:  # fmt: skip
        run_campaign(
            _spec(), tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False
        )
    _same_tables(_table(tmp_path / "dask"), _table(reference))


@pytest.mark.slow
def test_a_local_dask_cluster_of_processes_gives_the_same_table(reference, tmp_path):
    run_campaign(_spec(), tmp_path / "local", scheduler="local", workers=2, progress=False)
    _same_tables(_table(tmp_path / "local"), _table(reference))


def test_only_runs_one_alone_with_the_same_bits(reference, tmp_path):
    result = run_campaign(_spec(), reference, only=4, progress=False)
    assert result.identical is True and result.ran == 0
    assert (reference / "runs" / "run_000004" / "summary.json").exists()
    fresh = run_campaign(_spec(), tmp_path / "fresh", only=4, progress=False)
    assert fresh.ran == 1 and fresh.identical is None
    rest = run_campaign(_spec(), tmp_path / "fresh", workers=0, progress=False)
    assert rest.skipped == 1 and rest.ran == 5
    _same_tables(_table(tmp_path / "fresh"), _table(reference))


def test_a_campaign_grows_with_more_runs_and_resumes(reference, tmp_path):
    out = tmp_path / "grow"
    assert run_campaign(_spec(), out, runs=3, workers=0, progress=False).ran == 3
    again = run_campaign(_spec(), out, workers=0, progress=False)
    assert (again.skipped, again.ran) == (3, 3)
    assert run_campaign(_spec(), out, workers=0, progress=False).ran == 0
    _same_tables(_table(out), _table(reference))


def _lines(path: Path) -> int:
    return path.read_bytes().count(b"\n") if path.exists() else 0


def _campaign_until(spec_path: Path, out: Path, workers: int, finished: int):
    """The test campaign started as ``awareness campaign`` in a subprocess, returned (with its
    manifest's path) once ``finished`` runs are in the manifest."""
    spec_path.write_text(SPEC_TOML)
    cmd = [sys.executable, "-m", "awareness.campaign", str(spec_path), "--out", str(out),
           "--workers", str(workers), "--no-progress", "--no-report"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    manifest = out / "manifest.jsonl"
    deadline = time.monotonic() + 120.0
    while _lines(manifest) < finished:
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "no run finished in 2 min"
        time.sleep(0.01)
    return proc, manifest


def test_a_campaign_killed_with_sigkill_resumes_without_loss_or_repeat(reference, tmp_path):
    import psutil

    spec_path, out = tmp_path / "c.toml", tmp_path / "killed"
    proc, manifest = _campaign_until(spec_path, out, workers=1, finished=2)
    workers = psutil.Process(proc.pid).children(recursive=True)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    proc.stderr.close()
    k = _lines(manifest)
    assert 2 <= k < 6, f"killed too late ({k} runs finished)"
    _, alive = psutil.wait_procs(workers, timeout=10)
    assert not alive, "pool workers outlived the killed campaign"
    # The code may change under a shared tree between the two processes; the refusal of a
    # changed code hash is tested on its own, so the resume is forced here.
    result = run_campaign(spec_path, out, workers=0, progress=False, force=True)
    assert result.skipped == k and result.ran == 6 - k
    indices = [e["index"] for e in CampaignStore(out).entries()]
    assert sorted(indices) == list(range(6)), indices  # none lost, none twice
    _same_tables(_table(out), _table(reference))


def test_a_campaign_whose_worker_is_killed_resumes_without_loss_or_repeat(reference, tmp_path):
    """One of the pool's worker processes killed with SIGKILL mid-campaign: the campaign stops
    (exit 1, saying how to resume) with what finished recorded; the same command resumes and
    the final table equals the uninterrupted one, no run lost or repeated."""
    import psutil

    spec_path, out = tmp_path / "c.toml", tmp_path / "worker-killed"
    proc, manifest = _campaign_until(spec_path, out, workers=2, finished=1)
    workers = [c for c in psutil.Process(proc.pid).children(recursive=True) if c.is_running()]
    assert workers, "no worker process to kill"
    os.kill(workers[-1].pid, signal.SIGKILL)
    try:
        code = proc.wait(120)
    finally:
        err = proc.stderr.read().decode()
        proc.stderr.close()
    k = _lines(manifest)
    if code == 0:  # the worker had nothing left to do: nothing lost either
        assert k == 6, err
    else:
        assert code == 1 and "resume" in err, err
    result = run_campaign(spec_path, out, workers=0, progress=False, force=True)
    assert result.skipped == k and result.ran == 6 - k
    indices = [e["index"] for e in CampaignStore(out).entries()]
    assert sorted(indices) == list(range(6)), indices  # none lost, none twice
    _same_tables(_table(out), _table(reference))


def test_a_cut_manifest_line_is_dropped_and_overwritten(tmp_path):
    store = CampaignStore(tmp_path)
    store.stats_dir.mkdir(parents=True)
    with store.appender() as append:
        append({"index": 0, "status": "ok"})
    with open(store.manifest_path, "a") as f:
        f.write('{"index": 1, "sta')  # a kill mid-write
    assert [e["index"] for e in store.entries()] == [0]
    with store.appender() as append:
        append({"index": 1, "status": "ok"})
    assert [e["index"] for e in store.entries()] == [0, 1]


def _failing_for(index: int, error: BaseException):
    """A simulate that fails run ``index`` mid-run (as tests/test_simulate.py's exploding wheel
    model), or raises ``error`` at its start if it is a KeyboardInterrupt."""
    from sim.world import World

    real, after = engine.simulate, World._after_ticks

    def failing(self, *rest):
        if self.clock.tick >= 500:  # 50 s in
            raise error
        return after(self, *rest)

    def simulate_(scenario, faults, **kw):
        if kw["seed"].spawn_key[0] != index:
            return real(scenario, faults, **kw)
        if isinstance(error, KeyboardInterrupt):
            raise error
        with mock.patch.object(World, "_after_ticks", failing):
            return real(scenario, faults, **kw)

    return simulate_


def test_a_failing_run_is_recorded_with_its_traceback_and_the_campaign_goes_on(
    tmp_path, monkeypatch
):
    monkeypatch.setattr(engine, "simulate", _failing_for(2, RuntimeError("wheel model exploded")))
    result = run_campaign(_spec(), tmp_path, workers=0, progress=False)
    assert (result.ran, result.failed) == (6, 1)
    entries = {e["index"]: e for e in CampaignStore(tmp_path).entries()}
    bad = entries[2]
    assert bad["status"] == "failed" and bad["complete"] is False
    assert "Traceback" in bad["error"] and "RuntimeError: wheel model exploded" in bad["error"]
    assert bad["simulated_s"] == pytest.approx(50.0, abs=10.0)  # the partial record's row
    assert all(e["status"] == "ok" for i, e in entries.items() if i != 2)
    monkeypatch.undo()
    assert run_campaign(_spec(), tmp_path, workers=0, progress=False).ran == 0  # recorded: done


def test_ctrl_c_stops_cleanly_and_the_same_call_resumes(reference, tmp_path, monkeypatch):
    monkeypatch.setattr(engine, "simulate", _failing_for(3, KeyboardInterrupt()))
    with pytest.raises(CampaignInterrupted) as info:
        run_campaign(_spec(), tmp_path, workers=0, progress=False)
    assert "3 of 6 runs finished" in info.value.message and "resumes" in info.value.message
    assert [e["index"] for e in CampaignStore(tmp_path).entries()] == [0, 1, 2]
    monkeypatch.undo()
    assert run_campaign(_spec(), tmp_path, workers=0, progress=False).ran == 3
    _same_tables(_table(tmp_path), _table(reference))


def test_a_changed_spec_or_code_is_refused_unless_forced(tmp_path, monkeypatch):
    run_campaign(_spec(runs=1, duration=100), tmp_path, workers=0, progress=False)
    with pytest.raises(CampaignStoreError, match="the spec changed since this campaign started"):
        run_campaign(_spec(runs=1, duration=120), tmp_path, workers=0, progress=False)
    forced = run_campaign(
        _spec(runs=1, duration=120), tmp_path, workers=0, progress=False, force=True
    )
    assert forced.changed == ["spec"] and forced.ran == 0
    assert len(CampaignStore(tmp_path).read_header()["history"]) == 1
    monkeypatch.setattr(store_mod, "code_hash", lambda: "other code")
    with pytest.raises(CampaignStoreError, match="the code changed"):
        run_campaign(_spec(runs=1, duration=120), tmp_path, workers=0, progress=False)
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "notes.txt").write_text("mine")
    with pytest.raises(CampaignStoreError, match="is not empty .notes.txt. and is not a campaign"):
        run_campaign(_spec(runs=1), tmp_path / "elsewhere", workers=0, progress=False)
    with pytest.raises(CampaignStoreError, match="another campaign process"):
        with CampaignStore(tmp_path).lock():
            run_campaign(
                _spec(runs=1, duration=120), tmp_path, workers=0, progress=False, force=True
            )


def test_the_stopping_rule_stops_the_campaign(tmp_path):
    t = json.loads(json.dumps(TABLE))
    t["campaign"]["runs"] = 20
    t["stop"] = {"ci_width": 0.99, "min_runs": 3}
    result = run_campaign(spec_from_dict(t), tmp_path, workers=0, progress=False)
    assert result.stopped.startswith("stopping rule") and 3 <= result.finished < 20


def test_a_forked_run_equals_the_run_from_the_start():
    seed = np.random.SeedSequence(5, spawn_key=(3, 2))
    variants = [
        (FaultSpec("f1", "wheel_2", "wheel_failure", 73.3),),
        (),
        (FaultSpec("f1", "gyro", "gyro_bias_jump", 41.0, magnitude=5e-5),),
        (FaultSpec("f1", "star_tracker_1", "misalignment", 15.0, magnitude=(0.003, 0.0, 0.0)),),
    ]
    for scenario, knowledge, cases in (
        (default_scenario(), "perfect", variants),
        (
            with_overrides(default_scenario(), awareness={"enabled": False}),
            "estimated",
            variants[:2],
        ),
    ):
        forked = simulate_forked(scenario, cases, seed, knowledge, 120.0)
        for f, v in zip(forked, cases, strict=True):
            whole = simulate(scenario, v, seed=seed, knowledge=knowledge, duration_s=120.0)
            assert f == whole, (knowledge, v)  # RunRecord.__eq__: every bit but the wall time
    with pytest.raises(ValueError, match="awareness cannot be forked"):
        simulate_forked(default_scenario(), variants, seed, "estimated", 120.0)


def test_a_campaign_forks_its_prefix_groups_with_the_same_results(tmp_path):
    spec = _spec(share_prefix=3, knowledge="perfect")
    a = run_campaign(spec, tmp_path / "fork", workers=0, progress=False)
    b = run_campaign(spec, tmp_path / "whole", workers=0, progress=False, fork=False)
    assert a.ran == b.ran == 6
    ha = {e["index"]: e["record_hash"] for e in CampaignStore(tmp_path / "fork").entries()}
    hb = {e["index"]: e["record_hash"] for e in CampaignStore(tmp_path / "whole").entries()}
    assert ha == hb
    groups = {e["group"] for e in CampaignStore(tmp_path / "fork").entries()}
    assert groups == {0, 3}


def test_the_command_line(tmp_path, capsys):
    import argparse

    from awareness.campaign.cli import add_arguments, main

    parser = argparse.ArgumentParser(prog="awareness")
    add_arguments(
        parser.add_subparsers(dest="command").add_parser("campaign")
    )  # as awareness/cli.py
    spec = tmp_path / "c.toml"
    spec.write_text(SPEC_TOML.replace("runs = 6", "runs = 2"))
    out = tmp_path / "out"

    def cli(*extra):
        return main(
            parser.parse_args(
                [
                    "campaign",
                    str(spec),
                    "--out",
                    str(out),
                    "--workers",
                    "0",
                    "--no-progress",
                    *extra,
                ]
            )
        )

    assert cli("--duration", "100") == 0
    printed = capsys.readouterr().out
    assert "2 of 2 runs" in printed and f"report: {out}/report/report.html" in printed
    assert (out / "report" / "detection.png").exists()
    assert cli("--duration", "120") == 2  # a changed spec: refused, nothing run
    assert "the spec changed" in capsys.readouterr().err
    assert cli("--duration", "100", "--only", "1") == 0
    assert "bits identical" in capsys.readouterr().out
    assert cli("--duration", "30") == 2  # onsets after the end: named as --duration
    assert "faults.onset: every onset must be in [0, 30) s (--duration)" in capsys.readouterr().err
    assert cli("--workers", "-1") == 2
