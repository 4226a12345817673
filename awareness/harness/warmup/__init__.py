"""A parallel warm-up of the numba cache: the first run on a machine compiles every kernel in a
few processes at once instead of one after another in one.

numba compiles while holding the GIL, so threads do not help, but processes do: the on-disk
cache (``@numba.njit(cache=True)``) is shared, and a kernel one process compiled is loaded from
it by the next. :func:`warm_up` checks whether the cache holds every kernel of the manifest
(:data:`MANIFEST`, ``awareness/harness/warmup/kernel_manifest.json``: each (module, qualname,
signature) that the truth-only, perfect-knowledge and estimated runs of the default scenario
compile, with its measured compile time); if it does not, it compiles them in ``jobs``
processes (this one and ``jobs - 1`` spawned workers), each taking a share balanced by the
recorded seconds, a module's kernels kept in one share where that balances well (a kernel and
the kernels it calls mostly share a module, and a callee compiled in two processes is compiled
twice).

Warm-up is an optimisation: a stale or unreadable manifest entry, a failing compilation or a
dying worker is a :class:`WarmupWarning`, never an error; whatever it did not compile, the run
compiles lazily as before.

A module holding a kernel with an explicit signature (compiled when it is defined, on import)
is not imported before the workers start, but in the share that compiles it.

    python -m awareness.harness.warmup [--jobs N] [--force]  # what 'awareness warmup' does
    python -m awareness.harness.warmup --write-manifest  # after a kernel or its signatures change

The modules: :mod:`~awareness.harness.warmup.manifest` (the manifest's format, its entries,
binding them to their dispatchers), :mod:`~awareness.harness.warmup.cache` (what numba's cache
holds; the marker that makes a warm check a few stat calls),
:mod:`~awareness.harness.warmup.workers` (the worker processes, the shares, Ctrl-C) and
:mod:`~awareness.harness.warmup.generate` (generating the manifest).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

from awareness.harness.warmup.cache import (
    marker_says_warm,
    missing,
    module_files,
    note_indexes,
    stat_stamp,
    write_marker,
)
from awareness.harness.warmup.generate import (
    CASE_DURATION_S,
    CASES,
    collect,
    compiled_signatures,
    run_cases,
    warm_run_signatures,
    write_manifest,
)
from awareness.harness.warmup.manifest import (
    MANIFEST,
    REGENERATE,
    bind,
    load_manifest,
    usable_entries,
)
from awareness.harness.warmup.warning import WarmupWarning, warn
from awareness.harness.warmup.workers import (
    DEFAULT_STARTUP_S,
    Workers,
    check_interrupt,
    cpus,
    deferred_sigint,
    plan,
)


def _skipped_warning(problems: list[str]) -> None:
    shown = "; ".join(problems[:3]) + (
        f"; and {len(problems) - 3} more" if len(problems) > 3 else ""
    )
    warn(
        f"{len(problems)} manifest entr{'y' if len(problems) == 1 else 'ies'} skipped ({shown}); "
        f"they compile on first use. If the kernels changed: {REGENERATE}"
    )


def warm_up(
    jobs: int | None = None,
    *,
    force: bool = False,
    manifest: str | os.PathLike | dict | None = None,
    announce: Callable[[dict], None] | None = None,
) -> dict:
    """Fill the numba cache with the manifest's kernels, in parallel, if it lacks any.

    ``jobs``: at most this many processes to compile in (this one included; None: the CPUs
    available), fewer where more would not shorten the estimated time. ``force``: compile
    every entry even if the cache has it (rewriting the cache). ``manifest``: a path or a
    loaded manifest (default :data:`MANIFEST`). ``announce(plan)`` is called before compiling,
    with ``jobs``, ``entries`` (to compile) and ``estimated_s``.

    Returns ``{"cold", "seconds", "entries", "compiled", "jobs", "skipped", "estimated_s",
    "failed_workers", "cpu_s", "shares_s"}``: ``cold`` whether anything was missing (or
    ``force``), ``entries`` the manifest's usable entries, ``compiled`` how many this call
    compiled, ``jobs`` the processes used (0 when warm), ``cpu_s`` the CPU seconds of this
    process and its workers, ``shares_s`` when (seconds since the call) this process and each
    worker finished its share (with ``workers_started_s`` and ``workers_startup_s`` when cold).
    Never raises for a problem of its own (a WarmupWarning says what was skipped); a
    KeyboardInterrupt stops the workers and propagates.
    """
    t0 = time.perf_counter()
    report = {
        "_t0": time.time(),
        "cold": False,
        "seconds": 0.0,
        "entries": 0,
        "compiled": 0,
        "jobs": 0,
        "skipped": 0,
        "estimated_s": 0.0,
        "failed_workers": 0,
        "cpu_s": 0.0,
        "shares_s": [],
    }
    try:
        with deferred_sigint():  # (a Ctrl-C is raised between kernels, never lost in one)
            _warm_up(report, jobs, force, manifest, announce)
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # a bug of ours must not stop a run
        warn(f"failed ({type(exc).__name__}: {exc}); the kernels compile on first use")
    for k in [k for k in report if k.startswith("_")]:
        del report[k]
    report["seconds"] = time.perf_counter() - t0
    return report


def _warm_up(report: dict, jobs, force: bool, manifest, announce) -> None:
    manifest_path = None
    if isinstance(manifest, dict):
        data = manifest
    else:
        manifest_path = str(Path(manifest or MANIFEST).resolve())
        if not force:
            n = marker_says_warm(manifest_path)
            if n is not None:
                report["entries"] = n
                return
        report["_stats"] = {manifest_path: stat_stamp(manifest_path)}  # before reading it
        try:
            data = load_manifest(manifest_path)
        except (OSError, ValueError) as exc:
            warn(f"no usable manifest ({exc}); run {REGENERATE}")
            return
    import numba

    if data.get("numba") != numba.__version__:
        warn(
            f"the manifest is of numba {data.get('numba')}, this is {numba.__version__}: "
            f"nothing warmed up; run {REGENERATE}"
        )
        return
    entries, problems = usable_entries(data)
    cap = max(1, jobs if jobs is not None else cpus())
    # Workers start now, so that their start-up overlaps the check; sent nothing if all is warm.
    with Workers(min(cap, len(entries)) - 1) as workers:
        _check_and_compile(report, entries, problems, workers, cap, force, data, announce)
    if report["cold"]:
        report["cpu_s"] = workers.cpu_s()
    if report.pop("_marker", False) and manifest_path is not None:
        write_marker(
            manifest_path, report["_stats"], report["entries"]
        )  # the next check: a few stat calls


def _check_and_compile(
    report: dict, entries: list[dict], problems: list[str], workers, cap: int, force, data, announce
) -> None:
    from numba.core import event

    # A module with a kernel of explicit signature compiles it on import: it is not imported
    # here before the workers start (it would compile here, alone), but in its share.
    eager = {e["module"] for e in entries if e.get("eager")} - set(sys.modules)
    stats = report.setdefault("_stats", {})
    for f in module_files(dict.fromkeys(e["module"] for e in entries)):
        stats.setdefault(f, stat_stamp(f))  # before they are imported
    bound, more = bind([e for e in entries if e["module"] not in eager])
    problems += more
    deferred = [e for e in entries if e["module"] in eager]
    note_indexes(stats, bound)
    todo = bound if force else missing(bound)
    check_interrupt()
    imported_compiles = 0
    if not todo and deferred:
        # All else is cached: import those modules here, as the run would (their kernels are
        # loaded from the cache, or compiled if it lacks them), and check the rest of them.
        rec = event.RecordingListener()
        with event.install_listener("numba:compile", rec):
            late, more = bind(deferred)
        imported_compiles = sum(1 for _, ev in rec.buffer if ev.is_start)
        problems += more
        bound += late
        deferred = []
        note_indexes(stats, late)
        todo = late if force else missing(late)
    report["entries"] = len(bound) + len(deferred)
    report["skipped"] = len(problems)
    if problems:
        _skipped_warning(problems)
    if not todo:
        if imported_compiles:
            report.update(cold=True, compiled=imported_compiles, jobs=1)
        elif not problems and not deferred:
            report["_marker"] = True
        return
    report["cold"] = True
    startup = float(data.get("worker_startup_s") or DEFAULT_STARTUP_S)
    items = {e["id"]: (e, d, sig) for e, d, sig in todo}
    items.update({e["id"]: (e, None, None) for e in deferred})
    estimated, shares = plan([it[0] for it in items.values()], cap, startup)
    report.update(jobs=len(shares), estimated_s=estimated)
    if announce is not None:
        announce({"jobs": len(shares), "entries": len(items), "estimated_s": estimated})
    out = workers.run([items[e["id"]] for e in shares[0]], shares[1:], force)
    report.update(compiled=out["compiled"], failed_workers=out["failed"])
    report["shares_s"] = [round(t - report["_t0"], 3) for t in out["finished"]]
    report["workers_started_s"] = round(workers.started - report["_t0"], 3)
    report["workers_startup_s"] = [round(t, 3) for t in out["startup"]]
    problems = out["problems"]
    if problems:
        shown = "; ".join(problems[:3])
        if len(problems) > 3:
            shown += f"; and {len(problems) - 3} more"
        warn(f"{len(problems)} kernel(s) not compiled ahead ({shown}); they compile on first use")


def describe(report: dict) -> str:
    """One line on what :func:`warm_up` did."""
    if not report["cold"]:
        return (
            f"the numba cache is warm: {report['entries']} kernel signatures cached "
            f"(checked in {report['seconds']:.2f} s)"
        )
    line = (
        f"compiled {report['compiled']} kernel signatures into the numba cache in "
        f"{report['seconds']:.1f} s with {report['jobs']} "
        f"process{'es' if report['jobs'] != 1 else ''}"
        f" (estimated {report['estimated_s']:.1f} s; {report['cpu_s']:.1f} CPU s)"
    )
    if report["failed_workers"]:
        line += f"; {report['failed_workers']} worker(s) failed"
    return line


def main(argv: list[str] | None = None) -> int:
    """``python -m awareness.harness.warmup`` (its options above); returns the exit code."""
    p = argparse.ArgumentParser(
        prog=f"python -m {__name__}",
        description="Compile the kernels into the numba cache in parallel, once per machine.",
    )
    p.add_argument("--jobs", type=int, default=None, help="at most N processes (default: the CPUs)")
    p.add_argument("--force", action="store_true", help="compile even what the cache holds")
    p.add_argument(
        "--write-manifest",
        action="store_true",
        help=f"regenerate {MANIFEST.name} (runs the three cases on an empty cache, ~20 s)",
    )
    p.add_argument("--_collect", help=argparse.SUPPRESS)
    p.add_argument("--_collect-top", help=argparse.SUPPRESS)
    p.add_argument("--_duration", type=float, default=CASE_DURATION_S, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args._collect:
        collect(args._collect, args._duration)
        return 0
    if args._collect_top:
        ids = warm_run_signatures(args._duration)
        Path(args._collect_top).write_text(json.dumps(ids), encoding="utf-8")
        return 0
    if args.jobs is not None and args.jobs < 1:
        p.error("--jobs: must be >= 1")
    try:
        if args.write_manifest:
            m = write_manifest(duration_s=args._duration)
            print(
                f"wrote {MANIFEST}: {len(m['entries'])} entries, "
                f"{m['total_compile_s']:.1f} s of compilation, worker start-up "
                f"{m['worker_startup_s']:.2f} s"
            )
            for note in m["notes"]:
                print(f"note: {note}")
            return 0
        print(describe(warm_up(args.jobs, force=args.force)))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0


__all__ = [
    "CASES",
    "MANIFEST",
    "WarmupWarning",
    "compiled_signatures",
    "describe",
    "load_manifest",
    "main",
    "missing",
    "plan",
    "run_cases",
    "warm_run_signatures",
    "warm_up",
    "write_manifest",
]
