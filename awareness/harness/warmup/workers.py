"""Compiling in processes: the spawned workers, the shares they are sent, and Ctrl-C.

numba compiles while holding the GIL, so threads do not help, but processes do: the on-disk
cache is shared, and a kernel one process compiled is loaded from it by the next. The workers
are started before the cache is checked (their start-up overlaps the check); each share is
balanced by the recorded seconds (longest processing time first), a module's kernels kept in
one share where that balances well (a kernel and the kernels it calls mostly share a module,
and a callee compiled in two processes is compiled twice). A Ctrl-C is held to a safe point
between kernels (inside numba it would be swallowed) and stops every worker.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from typing import Any

from awareness.harness.warmup.manifest import bind, project_dispatchers
from awareness.harness.warmup.warning import warn

#: A worker's start-up [s] (interpreter, numba, the kernel modules) when the manifest has none.
DEFAULT_STARTUP_S = 1.2
#: Module-sized shares are kept unless splitting modules shortens the estimate by this fraction.
MODULE_SLACK = 0.10
#: A further process is used only if it shortens the estimated wall time by this fraction.
MIN_GAIN = 0.05


# --- compiling ------------------------------------------------------------------------------------


#: The Ctrl-Cs noted while a warm-up defers them (:func:`deferred_sigint`), else None.
_SIGINT: list[int] | None = None


@contextlib.contextmanager
def deferred_sigint():
    """While it is entered (in the main thread, SIGINT not ignored): a Ctrl-C is noted, not
    raised where it lands, and :func:`check_interrupt` raises it at the next safe point.
    Inside a compilation, or a load from numba's cache, it would reach Python in an LLVM
    callback, which swallows the KeyboardInterrupt (the warm-up, and then the run, would go
    on as if nothing had been pressed). Nested entries do nothing; on leaving, a Ctrl-C noted
    and not yet raised is raised."""
    global _SIGINT
    active = (
        _SIGINT is None
        and threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN  # (a worker: the parent's)
    )
    if not active:
        yield
        return
    _SIGINT = noted = []
    old = signal.signal(signal.SIGINT, lambda *_: noted.append(1))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        _SIGINT = None
    if noted:
        raise KeyboardInterrupt


def check_interrupt() -> None:
    """Raise the Ctrl-C noted while deferred (:class:`deferred_sigint`), if any."""
    if _SIGINT:
        _SIGINT.clear()
        raise KeyboardInterrupt


def _compile(items: list[tuple[dict, Any, Any]], force: bool) -> tuple[int, list[str]]:
    """Compile each (entry, dispatcher, sig) in order, the dispatcher None for an entry still
    to be bound (its module imported here: a kernel with an explicit signature compiles then);
    with ``force`` ignoring what the cache holds (and rewriting it). Returns (number compiled
    or found compiled, problems)."""
    n, problems = 0, []
    patched: list = []
    bypassed: set[int] = set()
    redone: set[int] = set()
    with deferred_sigint():
        try:
            for e, d, sig in items:
                check_interrupt()
                if d is None:
                    got, more = bind([e])
                    problems += more
                    if not got:
                        continue
                    _, d, sig = got[0]
                if force and id(d) not in bypassed:
                    patched += _bypass_cache_loads(bypassed)
                try:
                    if not d._can_compile:  # compiled at its definition, on import
                        if force and id(d) not in redone:
                            redone.add(id(d))
                            d.recompile()
                        if tuple(sig) not in d.overloads:
                            raise LookupError("not among its explicit signatures")
                    else:
                        d.compile(sig)
                    n += 1
                except Exception as exc:
                    msg = str(exc).strip().splitlines()
                    problems.append(f"{e['id']}: {type(exc).__name__}: {msg[0] if msg else ''}")
            check_interrupt()
        finally:
            for d in patched:
                d._cache.__dict__.pop("load_overload", None)
    return n, problems


def _bypass_cache_loads(done: set[int]) -> list:
    """(For ``force``.) Make every imported project dispatcher not in ``done`` (ids, updated)
    ignore its on-disk cache when it compiles (callees compiled inside a caller included);
    returns them, to undo it."""
    patched = []
    for d in project_dispatchers().values():
        if id(d) not in done and getattr(d._cache, "_cache_file", None) is not None:
            d._cache.load_overload = _no_load
            patched.append(d)
        done.add(id(d))
    return patched


def _no_load(sig, target_context):
    return None


# --- the worker processes -------------------------------------------------------------------------


def _watch_parent(ppid: int) -> None:
    """(In a worker.) Exit when the parent is gone, so that no worker outlives it."""
    while True:
        time.sleep(0.25)
        if os.getppid() != ppid:
            os._exit(3)


def _worker(conn, ppid: int) -> None:
    """(In a spawned process.) Get numba ready while the parent checks the cache, then compile
    the share it sends (None: nothing to do) and send a report back."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides (and terminates us)
    if hasattr(signal, "pthread_sigmask"):  # (blocked as we were started: see start_process)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    threading.Thread(target=_watch_parent, args=(ppid,), daemon=True).start()
    try:
        from numba.core.registry import cpu_target

        cpu_target.target_context.refresh()  # a first compile's set-up, some 0.25 s
        cpu_target.typing_context.refresh()
    except Exception:
        pass
    try:
        msg = conn.recv()
    except (EOFError, OSError):
        os._exit(0)
    if msg is None:
        os._exit(0)
    entries, force = msg
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        n, problems = _compile([(e, None, None) for e in entries], force)
        out = {"compiled": n, "problems": problems}
    except BaseException as exc:  # report, do not die silently
        out = {"compiled": 0, "problems": [f"worker: {type(exc).__name__}: {exc}"]}
    out.update(
        seconds=time.perf_counter() - t0, cpu_s=time.process_time() - c0, finished_at=time.time()
    )
    try:
        conn.send(out)
        conn.close()
    except OSError:
        pass
    os._exit(0)  # the cache is written; skip tearing numba down


class Workers:
    """Spawned worker processes, started before the cache is checked (their start-up overlaps
    the check), each then sent a share or None; on leaving (Ctrl-C included) none outlives
    this."""

    def __init__(self, n: int) -> None:
        import resource

        self.procs: list = []
        self.c0 = time.process_time()
        self.r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        self.started = time.time()
        if n <= 0:
            return
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        try:
            for _ in range(n):
                mine, theirs = ctx.Pipe(duplex=True)
                p = ctx.Process(
                    target=_worker, args=(theirs, os.getpid()), name="awareness-warmup", daemon=True
                )
                start_process(p)
                theirs.close()
                self.procs.append((p, mine))
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self, own: list, others: list[list[dict]], force: bool) -> dict:
        """Send ``others`` to the workers (None to the rest), compile ``own`` here, collect."""
        shares = list(others) + [None] * (len(self.procs) - len(others))
        out = {"compiled": 0, "problems": [], "failed": 0, "finished": [], "startup": []}
        live = []
        for (p, conn), share in zip(self.procs, shares, strict=True):
            try:
                conn.send(None if share is None else (_payload(share), force))
            except OSError:  # it died already
                if share is not None:
                    out["failed"] += 1
                    warn(
                        f"a worker died before its share ({len(share)} kernels); "
                        "they compile on first use"
                    )
                continue
            if share is not None:
                live.append((p, conn, share))
        sent = time.time()
        n, more = _compile(own, force)
        out["finished"].append(time.time())
        out["compiled"] += n
        out["problems"] += more
        for p, conn, share in live:
            expected = sum(float(e.get("inclusive_s", 0.0) or 0.0) for e in share)
            got = None
            try:
                deadline = time.monotonic() + max(120.0, 10.0 * expected)
                while not conn.poll(0.1):  # (in slices: a Ctrl-C noted meanwhile is raised)
                    check_interrupt()
                    if time.monotonic() > deadline:
                        break
                else:
                    got = conn.recv()
            except (EOFError, OSError):
                got = None
            if got is None:
                out["failed"] += 1
                p.join(0.5)
                why = f"died (exit code {p.exitcode})" if p.exitcode else "gave no answer"
                warn(f"a worker ({len(share)} kernels) {why}; they compile on first use")
                continue
            out["compiled"] += int(got.get("compiled", 0))
            out["problems"] += list(got.get("problems", ()))
            out["finished"].append(float(got.get("finished_at", time.time())))
            if "seconds" in got:  # from the share sent to the compiling
                out["startup"].append(out["finished"][-1] - float(got["seconds"]) - sent)
        return out

    def close(self) -> None:
        for p, _ in self.procs:
            if p.is_alive():
                p.terminate()
        for p, conn in self.procs:
            p.join(5.0)
            if p.is_alive():
                p.kill()
                p.join(1.0)
            conn.close()
        self.procs = []

    def cpu_s(self) -> float:
        """CPU seconds of this process and its (ended) workers since they were started."""
        import resource

        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        children = (r1.ru_utime - self.r0.ru_utime) + (r1.ru_stime - self.r0.ru_stime)
        return time.process_time() - self.c0 + children


def _payload(share: list[dict]) -> list[dict]:
    return [
        {k: e[k] for k in ("id", "module", "qualname", "signature_b64") if k in e} for e in share
    ]


def start_process(p) -> None:
    """Start the spawned process ``p`` so that it runs our target alone: with SIGINT ignored
    (inherited across exec, and Python then installs no KeyboardInterrupt handler), so that
    Ctrl-C reaches this process, which stops the workers; and with no ``__main__`` to re-run
    (spawn otherwise imports the parent's main script or module in the child, which without an
    ``if __name__ == "__main__"`` guard would run it again; our target needs none of it)."""
    import types

    main = sys.modules.get("__main__")
    in_main_thread = threading.current_thread() is threading.main_thread()
    # A Ctrl-C while the disposition is SIG_IGN would be lost here: SIGINT is blocked meanwhile
    # (Linux keeps a blocked signal pending even while ignored), and arrives once restored.
    block = in_main_thread and hasattr(signal, "pthread_sigmask")
    if block:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if in_main_thread else None
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        p.start()
    finally:
        if main is not None:
            sys.modules["__main__"] = main
        if in_main_thread:
            signal.signal(signal.SIGINT, old)
        if block:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


# --- balancing ------------------------------------------------------------------------------


def _units(
    entries: list[dict], by_module: bool, cross_calls: bool
) -> list[tuple[float, list[dict]]]:
    """Groups that go to one process whole: entries joined by their calls (only within a module
    unless ``cross_calls``) and, with ``by_module``, by their module; each with the sum of its
    entries' own compile seconds, largest first."""
    of_dispatcher: dict[str, list[int]] = {}
    for i, e in enumerate(entries):
        of_dispatcher.setdefault(f"{e['module']}:{e['qualname']}", []).append(i)
    parent = list(range(len(entries)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, e in enumerate(entries):
        for callee in e.get("calls", ()):
            for j in of_dispatcher.get(callee, ()):
                if cross_calls or entries[j]["module"] == e["module"]:
                    parent[find(i)] = find(j)
    if by_module:
        for group in _by_key(entries, "module").values():
            for j in group[1:]:
                parent[find(j)] = find(group[0])
    groups: dict[int, list[dict]] = {}
    for i, e in enumerate(entries):
        groups.setdefault(find(i), []).append(e)
    units = [(sum(_cost(e) for e in g), g) for g in groups.values()]
    return sorted(units, key=lambda u: (-u[0], u[1][0]["id"]))


def _by_key(entries: list[dict], key: str) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for i, e in enumerate(entries):
        out.setdefault(e[key], []).append(i)
    return out


def _cost(e: dict) -> float:
    try:
        return max(float(e.get("compile_s", 0.0)), 0.0)
    except (TypeError, ValueError):
        return 0.0


def _lpt(units: list[tuple[float, list[dict]]], k: int, startup_s: float):
    """Longest processing time first onto ``k`` bins: bin 0 is this process, the others are
    workers that start ``startup_s`` late. Returns (estimated wall seconds, bins)."""
    loads = [0.0] + [startup_s] * (k - 1)
    bins: list[list[dict]] = [[] for _ in range(k)]
    for cost, group in units:
        i = min(range(k), key=lambda j: (loads[j], j))
        loads[i] += cost
        bins[i].extend(group)
    used = [i for i in range(k) if bins[i] or i == 0]
    return max(loads[i] for i in used), [bins[i] for i in used]


#: Ways to group entries, in order of preference: (by module, joined by calls across modules).
#: A callee in another process is compiled twice if that process has not cached it yet, so
#: shares that hold their callees come first; the last keeps modules whole but lets a caller
#: sit apart from its callees (compiled last in its share, when they are likely cached).
GROUPINGS = ((True, True), (False, True), (True, False))


def plan(entries: list[dict], jobs: int | None, startup_s: float) -> tuple[float, list[list[dict]]]:
    """Shares of ``entries`` for at most ``jobs`` processes (None: the CPUs available), fewer
    where more would not shorten the estimate (a worker starts ``startup_s`` late); returns
    (estimated wall seconds, shares), share 0 being this process's. Within a share, an entry
    calling into another share comes last."""
    if not entries:
        return 0.0, [[]]
    groupings = [_units(entries, m, c) for m, c in GROUPINGS]
    cap = max(1, jobs if jobs is not None else cpus())
    best: tuple[float, list[list[dict]]] | None = None
    for k in range(1, min(cap, len(entries)) + 1):
        cands = [_lpt(u, min(k, len(u)), startup_s) for u in groupings]
        fastest = min(t for t, _ in cands)
        cand = next(c for c in cands if (1.0 - MODULE_SLACK) * c[0] <= fastest)
        if best is None or cand[0] < (1.0 - MIN_GAIN) * best[0]:
            best = cand
    assert best is not None
    estimated, shares = best
    return estimated, [_order(share) for share in shares]


def _order(share: list[dict]) -> list[dict]:
    """Callees before their callers (each compile is then the kernel's own, a few seconds at
    most: a Ctrl-C, which takes effect between kernels, is not held up by a whole tree of
    callees), longest first among those ready; entries calling a kernel of another share go
    last (by then that share has likely cached it)."""
    here = {f"{e['module']}:{e['qualname']}" for e in share}

    def key(e: dict):
        foreign = any(c not in here for c in e.get("calls", ()))
        return (foreign, -float(e.get("inclusive_s", 0.0) or 0.0), e["id"])

    left = sorted(share, key=key)
    done: set[str] = set()
    out: list[dict] = []
    while left:
        # The first (in key order) whose callees of this share are all placed; a cycle, which
        # kernels cannot form, would take the first as it stands.
        i = next(
            (
                i
                for i, e in enumerate(left)
                if all(c in done or c not in here for c in e.get("calls", ()))
            ),
            0,
        )
        e = left.pop(i)
        out.append(e)
        done.add(f"{e['module']}:{e['qualname']}")
    return out


def cpus() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1
