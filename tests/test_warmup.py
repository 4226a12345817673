"""The parallel warm-up of the numba cache (awareness.harness.warmup): its manifest is complete and not
stale, a warm cache costs nothing, a bad manifest entry is a warning, and a cold warm-up really
fills the cache, from worker processes too."""

from __future__ import annotations

import base64
import json
import os
import pickle
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from numba import types

from awareness.harness import warmup
from awareness.harness.warmup import WarmupWarning, load_manifest, warm_up, workers
from awareness.harness.warmup.manifest import encode_signature

ROOT = Path(__file__).resolve().parents[1]
REGENERATE = "run `python -m awareness.harness.warmup --write-manifest`"
#: Cheap entries of two modules (none with a kernel compiled on import).
CHEAP = ("sim.models.summation:two_sum", "sim.models.srp:plate_arms")


def _python(code: str, env: dict | None = None, timeout: float = 300.0):
    p = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        cwd=ROOT,
        timeout=timeout,
        check=False,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1]), p.stderr


@pytest.fixture(scope="module")
def warm_cache():
    """The ordinary cache, warmed up (a no-op when it is warm: some 0.5 s)."""
    p = subprocess.run(
        [sys.executable, "-m", "awareness.harness.warmup"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
        check=False,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return p.stdout


def _cheap_entries() -> list[dict]:
    entries = [e for e in load_manifest()["entries"] if e["id"].startswith(CHEAP)]
    assert {e["module"] for e in entries} >= {"sim.models.summation", "sim.models.srp"}, (
        f"cheap test entries are gone from the manifest; {REGENERATE} or update CHEAP"
    )
    return entries


def test_manifest_is_complete_and_not_stale(warm_cache):
    """A fresh interpreter runs the manifest's three cases; what its dispatchers then hold
    (loaded from the cache, or compiled here) must be what the manifest lists: a warm process
    holds the kernels called from Python (``top``; their callees are linked into them), and
    whatever it had to compile is in the manifest too."""
    m = load_manifest()
    assert m["numba"] == __import__("numba").__version__, f"numba changed; {REGENERATE}"
    durations = {c["duration_s"] for c in m["cases"].values()}
    assert len(durations) == 1 and set(m["cases"]) == set(warmup.CASES)
    held, _ = _python(
        f"""
        import json
        from numba.core import event
        from awareness.harness.warmup import generate, manifest
        rec = event.RecordingListener()
        with event.install_listener("numba:compile", rec):
            generate.run_cases({durations.pop()!r})
        compiled = set()
        for _, ev in rec.buffer:
            f = ev.data["dispatcher"].py_func
            if ev.is_start and f.__module__.split(".")[0] in manifest.PROJECT_PACKAGES:
                compiled.add(manifest.entry_id(f.__module__, f.__qualname__,
                                               manifest.signature_repr(ev.data["args"])))
        entries, problems = manifest.usable_entries(manifest.load_manifest())
        bound, more = manifest.bind(entries)
        print(json.dumps({{"held": sorted(generate.compiled_signatures()),
                          "compiled": sorted(compiled), "unbound": problems + more}}))
        """
    )
    listed = {e["id"] for e in m["entries"]}
    top = {e["id"] for e in m["entries"] if e["top"]}
    s, compiled = set(held["held"]), set(held["compiled"])
    assert not held["unbound"], f"manifest entries that no longer bind; {REGENERATE}"
    lacks = sorted(s - listed)
    assert not lacks, f"kernels the runs use that the manifest lacks: {lacks}; {REGENERATE}"
    if compiled:  # a cold run (its sources just changed?): everything it compiled is listed
        assert compiled <= listed, f"not in the manifest: {sorted(compiled - listed)}; {REGENERATE}"
    assert not top - s, f"manifest entries the runs no longer call: {sorted(top - s)}; {REGENERATE}"
    loaded = s - compiled
    assert loaded <= top, (
        f"called from Python but not marked top: {sorted(loaded - top)}; {REGENERATE}"
    )


def test_warm_up_on_a_warm_cache_compiles_nothing_and_then_imports_nothing(warm_cache, tmp_path):
    """On a warm cache (a private copy of the ordinary one, so that no other test's compiling
    changes it meanwhile) the check compiles nothing and leaves its marker; with the marker,
    the next process's check imports no kernel module at all (its cost: a few stat calls)."""
    import shutil

    from sim import jit

    base = tmp_path / "cache"
    shutil.copytree(jit.cache_dir(), base / jit.cache_dir().name)
    code = """
        import json, sys
        from awareness.harness.warmup import warm_up
        r = warm_up()
        kernels = sorted(m for m in sys.modules if m in ("sim.models.power", "sim.world"))
        print(json.dumps({**r, "kernel_modules": kernels}))
        """
    first, _ = _python(code, env={"NUMBA_CACHE_DIR": str(base)})
    assert first["cold"] is False and first["jobs"] == 0 and first["compiled"] == 0
    assert first["entries"] > 0
    again, _ = _python(code, env={"NUMBA_CACHE_DIR": str(base)})
    assert again["cold"] is False and again["compiled"] == 0
    assert again["kernel_modules"] == [], "the marker's check imported kernel modules"


def test_a_bogus_manifest_entry_warns_and_does_not_raise():
    good = _cheap_entries()[:1]
    bad = [
        {**good[0], "id": "nowhere:f()", "module": "sim.no_such_module"},
        {**good[0], "id": "sim.models.srp:gone()", "qualname": "no_such_kernel"},
        {**good[0], "id": "sim.models.srp:NPLATE_DOC()", "qualname": "__doc__"},
        {**good[0], "id": "bad pickle", "signature_b64": "bm90IGEgcGlja2xl"},
        {"module": 3},
    ]
    manifest = {**load_manifest(), "entries": good + bad}
    with pytest.warns(WarmupWarning, match="5 manifest entries skipped"):
        r = warm_up(1, manifest=manifest)
    assert r["skipped"] == 5 and r["entries"] == 1 and r["failed_workers"] == 0
    with pytest.warns(WarmupWarning, match="numba"):
        r = warm_up(1, manifest={**manifest, "numba": "0.0.1"})
    assert r["entries"] == 0 and not r["cold"]
    with pytest.warns(WarmupWarning, match="no usable manifest"):
        warm_up(manifest=Path("/nonexistent/manifest.json"))


def test_a_signature_that_no_longer_compiles_warns(tmp_path):
    """A stale signature (the kernel's arguments changed): compile fails, a warning, no raise;
    in an empty cache, so that it is really compiled."""
    e = _cheap_entries()[0]
    sig = encode_signature((types.unicode_type,))  # a kernel of one str: typing fails
    assert pickle.loads(base64.b64decode(sig)) == (types.unicode_type,)
    entry = {**e, "id": f"{e['module']}:{e['qualname']}(unicode_type,)", "signature_b64": sig}
    path = tmp_path / "m.json"
    path.write_text(json.dumps({**load_manifest(), "entries": [entry]}))
    out, err = _python(
        f"""
        import json
        from awareness.harness.warmup import warm_up
        print(json.dumps(warm_up(1, manifest={str(path)!r})))
        """,
        env={"NUMBA_CACHE_DIR": str(tmp_path / "cache")},
    )
    assert out["cold"] and out["compiled"] == 0
    assert f"1 kernel(s) not compiled ahead ({entry['id']}" in err


def test_cold_warm_up_fills_an_empty_cache_from_two_processes(tmp_path):
    # Recorded as slow to compile, so that a worker pays for its start-up.
    entries = [{**e, "compile_s": 5.0} for e in _cheap_entries()]
    path = tmp_path / "m.json"
    path.write_text(json.dumps({**load_manifest(), "entries": entries}))
    cache = tmp_path / "cache"
    code = f"""
        import json
        from awareness.harness.warmup import warm_up
        print(json.dumps(warm_up(2, manifest={str(path)!r})))
        """
    first, err = _python(code, env={"NUMBA_CACHE_DIR": str(cache)})
    assert first["cold"] and first["jobs"] == 2 and first["failed_workers"] == 0, (first, err)
    assert first["compiled"] == len(entries) and "warning" not in err.lower(), err
    names = {p.name.split("-")[0] for p in cache.rglob("*.nbi")}
    want = {f"{e['module'].rsplit('.', 1)[1]}.{e['qualname']}" for e in entries}
    assert want <= names, (want, names)
    again, _ = _python(code, env={"NUMBA_CACHE_DIR": str(cache)})
    assert not again["cold"] and again["entries"] == len(entries)


def test_plan_keeps_modules_whole_and_balances():
    m = load_manifest()
    startup = m["worker_startup_s"]
    est, shares = warmup.plan(m["entries"], 2, startup)
    assert len(shares) == 2 and sum(map(len, shares)) == len(m["entries"])
    whole, _ = workers._lpt(workers._units(m["entries"], True, True), 2, startup)
    if est >= (1.0 - workers.MODULE_SLACK) * whole:  # splitting a module would not pay
        modules = [{e["module"] for e in s} for s in shares]
        assert not modules[0] & modules[1], "a module split across the processes"
    total = sum(e["compile_s"] for e in m["entries"])
    assert est < 0.7 * total  # about half, plus a worker's start-up
    est1, shares1 = warmup.plan(m["entries"], 1, m["worker_startup_s"])
    assert len(shares1) == 1 and est1 == pytest.approx(total)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["warmup", "run"])
def test_ctrl_c_during_the_warm_up_exits_130_and_leaves_no_worker(tmp_path, command):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) while `awareness warmup`,
    or the warm-up of `awareness run`, compiles into an empty cache: exit 130, no worker left
    running, and (for the run) nothing written."""
    if command == "run" and workers.cpus() < 2:
        pytest.skip("one CPU: 'awareness run' warms up in this process alone, with no worker")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    out = tmp_path / "run"
    args = ["warmup", "--jobs", "2"]
    if command == "run":
        args = ["run", "--truth-only", "--duration", "60", "--out", str(out), "--no-progress"]
    p = subprocess.Popen(
        [sys.executable, "-m", "awareness.cli", *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        # SIGINT as a terminal delivers it, even where this test runs with it ignored (a
        # background job of a non-interactive shell)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    lines: list[str] = []  # stderr as it comes (read by a thread: the pipe must not fill)
    reader = threading.Thread(target=lambda: lines.extend(p.stderr), daemon=True)
    reader.start()
    announced = "first run on this machine: compiling the numba kernels"
    children: set[int] = set()
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and p.poll() is None:
        children |= _children(p.pid)
        worker = any("spawn_main" in _cmdline(c) for c in children)
        # a worker is up and (for the run) the compile announced: the workers are compiling
        if worker and (command == "warmup" or any(announced in s for s in lines)):
            time.sleep(1.0)
            children |= _children(p.pid)
            break
        time.sleep(0.05)
    if p.poll() is not None:
        reader.join(timeout=5)
        pytest.fail(f"the warm-up ended before it could be interrupted: {''.join(lines)}")
    assert any("spawn_main" in _cmdline(c) for c in children), "no worker was started"
    os.killpg(p.pid, signal.SIGINT)
    p.wait(timeout=30)
    reader.join(timeout=10)
    err = "".join(lines)
    assert p.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err, err
    if command == "run":
        assert "first run on this machine: compiling the numba kernels in 2 processes" in err
        assert not out.exists()
    time.sleep(0.5)
    alive = [c for c in children if _alive(c)]
    assert not alive, f"left running: {[_cmdline(c) for c in alive]}"


@pytest.mark.slow
def test_a_worker_that_dies_is_a_warning(tmp_path):
    """A worker killed while it compiles: the warm-up warns, returns, and says so. (The
    recorded seconds are set so that this process takes the cheap kernels and the worker the
    flight software's, which it compiles for seconds.)"""
    m = load_manifest()
    cheap = [{**e, "compile_s": 10.0} for e in _cheap_entries() if e["module"] == "sim.models.srp"]
    fsw = [
        {**e, "compile_s": 0.1} for e in m["entries"] if e["module"] == "awareness.onboard.kernels"
    ]
    assert fsw, f"no flight-software kernels in the manifest? {REGENERATE}"
    path = tmp_path / "m.json"
    path.write_text(json.dumps({**m, "entries": cheap + fsw}))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    code = (
        "import json; from awareness.harness.warmup import warm_up; "
        f"print(json.dumps(warm_up(2, manifest={str(path)!r})))"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60.0
    workers: list[int] = []
    while time.monotonic() < deadline and p.poll() is None and not workers:
        workers = [c for c in _children(p.pid) if "spawn_main" in _cmdline(c)]
        time.sleep(0.05)
    assert workers, "no worker was started"
    time.sleep(1.0)
    os.kill(workers[0], signal.SIGKILL)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    report = json.loads(out.strip().splitlines()[-1])
    assert report["cold"] and report["jobs"] == 2 and report["failed_workers"] == 1, report
    # before its share was sent (this process still checking) or while compiling it
    assert "warm-up: a worker died before its share" in err or "died (exit code -9)" in err, err


def _children(pid: int) -> set[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        pytest.skip("needs /proc/<pid>/task/<pid>/children (Linux)")
    return {int(x) for x in text.split()}


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " ")
    except OSError:
        return ""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def test_a_share_compiles_callees_before_their_callers():
    """So that each compile is the kernel's own and a Ctrl-C is not held up by a whole tree."""
    m = load_manifest()
    _, shares = warmup.plan(m["entries"], 2, m["worker_startup_s"])
    for share in shares:
        here = {f"{e['module']}:{e['qualname']}" for e in share}
        seen: set[str] = set()
        for e in share:
            assert all(c in seen for c in e.get("calls", ()) if c in here), e["id"]
            seen.add(f"{e['module']}:{e['qualname']}")


@pytest.fixture()
def python_sigint():
    """Python's own SIGINT handler, even where the tests run with SIGINT ignored (a background
    job of a non-interactive shell)."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_a_ctrl_c_during_the_warm_up_is_held_to_a_safe_point_never_lost(python_sigint):
    """Inside numba a KeyboardInterrupt would reach Python in an LLVM callback and be
    swallowed: the warm-up notes a Ctrl-C and raises it between kernels (or on leaving)."""
    with pytest.raises(KeyboardInterrupt):
        with workers.deferred_sigint():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # (delivered: noted, not raised)
            with workers.deferred_sigint():  # nested: the outer one holds it
                pass
            with pytest.raises(KeyboardInterrupt):
                workers.check_interrupt()
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with workers.deferred_sigint():
        workers.check_interrupt()  # nothing noted: nothing raised
