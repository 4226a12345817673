"""Running a campaign: many :func:`~awareness.harness.runner.simulate` calls and nothing else.

:func:`run_campaign` samples each run (awareness.campaign.sampling), hands it to a worker,
and records what comes back (awareness.campaign.store): the run's row in the append-only
manifest (fsynced), its detector statistics beside it, the runs table rebuilt at the end.

Where the runs go:

* ``workers=0``: in this process, one after another;
* the embedded default: a local pool of ``workers`` reused worker processes
  (``concurrent.futures.ProcessPoolExecutor``, spawn context: an interpreter per run would cost
  seconds), which ignore Ctrl-C (this process stops them) and exit if this process dies;
* ``scheduler="local"``: a Dask LocalCluster of ``workers`` processes bound to 127.0.0.1;
  ``scheduler="tcp://host:8786"``: that Dask scheduler's workers; or a ``distributed.Client``.

The same inputs give the same bits on any of them: the results do not depend on where or in
which order the runs go. At most two tasks per worker are in flight, so a campaign of any
size holds only that many samples and results in memory.

Resume: the same call skips the runs the manifest holds and runs the others, none twice
(the directory's lock keeps a second process out); a changed spec, scenario or code is
refused unless ``force``. A run that raises is recorded as failed with its traceback, and the
campaign goes on. Ctrl-C stops cleanly (:class:`CampaignInterrupted`): the manifest holds
every finished run, the runs in flight are dropped and run again on resume.

Forked runs: with ``share_prefix = K`` (awareness.campaign.spec) a group's runs share their
dispersions and seed and differ by their fault. On knowledge that can be forked (``perfect``,
or the estimators with ``[awareness] enabled = false``) a group is one task: the fault-free
prefix is simulated once and forked (``Run.fork``) at the last record step before each
onset, each branch run to the end; the records equal those of the runs simulated from the
start, bit for bit (tests/test_campaign_run.py). With the awareness on it is not available:
its gtsam smoother cannot be copied, so ``Run.fork`` refuses, and each run of the group is
simulated from the start (the same results, without the saving).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from awareness.campaign import score
from awareness.campaign.outcome import run_row, stats_columns
from awareness.campaign.sampling import RunPlan, magnitude_of, plan_run
from awareness.campaign.spec import CampaignSpec, load_campaign, resolve_scenario
from awareness.campaign.store import CampaignStore, make_header
from awareness.harness.record import RunRecord
from awareness.harness.runner import RunStopped, build, simulate
from faults.spec import FaultSpec, FaultSpecError
from sim.scenario import Scenario


class CampaignInterrupted(KeyboardInterrupt):
    """Ctrl-C during a campaign; ``result`` says what was finished, ``message`` how to
    resume. A KeyboardInterrupt still."""

    def __init__(self, result: CampaignResult, message: str) -> None:
        super().__init__(message)
        self.result, self.message = result, message


@dataclass
class CampaignResult:
    """What a :func:`run_campaign` call did. ``finished``: runs in the manifest now;
    ``ran``/``failed``: runs this call recorded, and how many of them failed; ``skipped``:
    finished before this call; ``stopped``: why the campaign stopped short of ``runs`` (the
    stopping rule), else ""; ``changed``: the hashes that changed (resumed with force);
    ``identical``: with ``only``, whether the run's record equals the manifest's (None: it had
    none)."""

    out_dir: Path
    runs: int
    finished: int = 0
    ran: int = 0
    failed: int = 0
    skipped: int = 0
    stopped: str = ""
    changed: list[str] = field(default_factory=list)
    identical: bool | None = None
    wall_s: float = 0.0


# --- the unit of work (in a worker) -------------------------------------------------------


@dataclass(frozen=True)
class RunTask:
    """One run to simulate: its plan, the campaign's base scenario, the knowledge and the
    duration [s]. Plain data: it pickles to any worker."""

    plan: RunPlan
    base: Scenario
    knowledge: str
    duration_s: float


def forkable(scenario: Scenario, knowledge: str) -> bool:
    """Whether a run on ``knowledge`` can be forked (Run.fork): not with the awareness, whose
    gtsam smoother cannot be copied."""
    return knowledge == "perfect" or not scenario.awareness.enabled


def execute_group(tasks: Sequence[RunTask], fork: bool = True) -> list[tuple[dict, dict | None]]:
    """Simulate the runs of one group (one run, or a prefix group when ``fork`` and the
    knowledge allows), each as ``(manifest entry, detector statistics)``. A run that raises
    is an entry with ``status = "failed"`` and the traceback; Ctrl-C propagates."""
    t0 = time.perf_counter()
    plans = [t.plan for t in tasks]
    try:
        scenario = plans[0].scenario(tasks[0].base)
    except Exception as exc:  # a dispersion that does not validate: each run of it fails
        return [_failed(p, exc, time.perf_counter() - t0) for p in plans]
    first = tasks[0]
    if fork and len(tasks) > 1 and forkable(scenario, first.knowledge):
        outcomes = simulate_forked(
            scenario, [p.faults for p in plans], plans[0].seed, first.knowledge, first.duration_s
        )
    else:
        outcomes = [_simulate_one(scenario, t) for t in tasks]
    return [_entry(p, o) for p, o in zip(plans, outcomes, strict=True)]


def _simulate_one(scenario: Scenario, task: RunTask) -> RunRecord | BaseException:
    try:
        return simulate(
            scenario, task.plan.faults, seed=task.plan.seed, knowledge=task.knowledge,
            duration_s=task.duration_s,
        )  # fmt: skip
    except Exception as exc:
        return exc


def _failed(plan: RunPlan, exc: BaseException, wall_s: float, record: RunRecord | None = None):
    row = run_row(record, plan.faults) if record is not None else {"wall_s": round(wall_s, 4)}
    entry = _base_entry(plan) | row
    entry |= {"status": "failed", "error": "".join(traceback.format_exception(exc)).rstrip()}
    stats = stats_columns(record) if record is not None else None
    return entry, stats


def _base_entry(plan: RunPlan) -> dict[str, Any]:
    """What the plan says of a run (its row adds what the record says)."""
    f = plan.faults[0] if plan.faults else None
    return {
        "index": plan.index,
        "group": plan.group,
        "seed_spawn_key": list(plan.seed.spawn_key),
        **{f"p_{k}": v for k, v in plan.params.items()},
        "fault_kind": None if f is None else f.kind,
        "fault_target": None if f is None else f.target,
        "fault_onset_s": None if f is None else f.onset_s,
        "fault_magnitude": None if f is None else magnitude_of(f),
    }


def _entry(plan: RunPlan, outcome: RunRecord | BaseException) -> tuple[dict, dict | None]:
    if isinstance(outcome, BaseException):
        record = outcome.record if isinstance(outcome, RunStopped) else None
        cause = (
            outcome.__cause__ if isinstance(outcome, RunStopped) and outcome.__cause__ else outcome
        )
        return _failed(plan, cause, 0.0, record)
    entry = _base_entry(plan) | run_row(outcome, plan.faults) | {"status": "ok", "error": ""}
    return entry, stats_columns(outcome)


# --- forked runs --------------------------------------------------------------------------


def fork_tick(faults: Sequence[FaultSpec], scenario: Scenario) -> int:
    """The tick to fork a run that gets ``faults`` at: the last record step before the tick
    of the earliest onset (the prefix is then fault-free; the branch resumes exactly where a
    run from the start would be)."""
    dt = scenario.steps.attitude_s
    k_rec = round(scenario.steps.record_s / dt)
    onset_tick = math.floor(min(f.onset_s for f in faults) / dt)
    return max(0, (onset_tick - 1) // k_rec * k_rec)


def simulate_forked(
    scenario: Scenario,
    variants: Sequence[Sequence[FaultSpec]],
    seed: int | np.random.SeedSequence,
    knowledge: str,
    duration_s: float,
) -> list[RunRecord | BaseException]:
    """The records of ``scenario`` at ``seed`` with each set of faults of ``variants``, the
    fault-free prefix simulated once and forked at :func:`fork_tick` of each; a variant
    without faults gets the prefix's own record. Each record equals :func:`simulate`'s for
    the same inputs (its ``wall_s``: the shared prefix's wall time to the fork plus its own).
    A variant that raises gets a RunStopped carrying its partial record. Raises ValueError
    on knowledge that cannot be forked (see :func:`forkable`)."""
    if not forkable(scenario, knowledge):
        raise ValueError(
            "simulate_forked: runs with the awareness cannot be forked (its gtsam smoother "
            "cannot be copied); set [awareness] enabled = false or knowledge = 'perfect'"
        )
    late = [f for v in variants for f in v if f.onset_s >= duration_s]
    if late:
        raise FaultSpecError(
            f"fault {late[0].fault_id!r}: onset {late[0].onset_s:g} s is not before the end of "
            f"the run ({duration_s:g} s); it would never act"
        )
    run = build(scenario, (), seed=seed, knowledge=knowledge, duration_s=duration_s)
    end = round(duration_s / scenario.steps.attitude_s)
    t0 = time.perf_counter()
    run.start(duration_s)
    out: list[RunRecord | BaseException | None] = [None] * len(variants)
    faulted = sorted(
        (k for k, v in enumerate(variants) if v), key=lambda k: fork_tick(variants[k], scenario)
    )
    for k in faulted:
        run.advance_to(fork_tick(variants[k], scenario))
        twin = run.fork(tuple(variants[k]))
        out[k] = _finish(twin, end, duration_s, time.perf_counter() - t0)
    prefix_start = time.perf_counter()
    run.advance_to(end)
    nominal = run.record(duration_s, time.perf_counter() - prefix_start + (prefix_start - t0))
    return [nominal if o is None else o for o in out]


def _finish(twin, end: int, duration_s: float, prefix_wall_s: float) -> RunRecord | BaseException:
    t = time.perf_counter()
    try:
        twin.advance_to(end)
    except Exception as exc:
        record = twin.record(duration_s, prefix_wall_s + time.perf_counter() - t, exc)
        stop = RunStopped(record, record.reason)
        stop.__cause__ = exc
        return stop
    return twin.record(duration_s, prefix_wall_s + time.perf_counter() - t)


# --- where the tasks go -------------------------------------------------------------------


def _watch_parent(ppid: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != ppid:
            os._exit(3)


def _pool_worker_init(ppid: int) -> None:
    """(In a pool worker.) Ctrl-C is the campaign process's to handle; exit with it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(ppid,), daemon=True).start()


class _Serial:
    """Tasks run in this process, at submission."""

    window = 1

    def submit(self, tasks, fork):
        return _Done(execute_group(tasks, fork))

    def wait_any(self, pending):
        return set(pending)

    def close(self, abort: bool = False) -> None:
        pass


class _Done:
    def __init__(self, value) -> None:
        self.value = value

    def result(self):
        return self.value


class LocalPool:
    """A local pool of ``workers`` reused worker processes (spawn context; each ignores
    Ctrl-C, which the campaign process handles, and exits if the campaign process dies)."""

    def __init__(self, workers: int) -> None:
        ctx = multiprocessing.get_context("spawn")
        self.executor = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=_pool_worker_init,
            initargs=(os.getpid(),),
        )
        self.window = 2 * workers

    def call(self, fn: Callable, *args: Any):
        """``fn(*args)`` in a worker: a concurrent.futures.Future (``fn`` importable)."""
        return self.executor.submit(fn, *args)

    def submit(self, tasks, fork):
        return self.call(execute_group, tasks, fork)

    def wait_any(self, pending):
        return wait_futures(pending, return_when=FIRST_COMPLETED).done

    def close(self, abort: bool = False) -> None:
        if abort:
            processes = list(getattr(self.executor, "_processes", {}).values())
            self.executor.shutdown(wait=False, cancel_futures=True)
            for p in processes:  # the runs in flight are dropped (run again on resume)
                p.terminate()
            for p in processes:
                p.join(5)
        else:
            self.executor.shutdown(wait=True)


class _Dask:
    """Dask distributed: a LocalCluster on 127.0.0.1 ("local"), a scheduler's address, or a
    Client the caller owns."""

    def __init__(self, scheduler: Any, workers: int) -> None:
        from distributed import Client, LocalCluster

        self.cluster = None
        if scheduler == "local":
            self.cluster = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None,
            )  # fmt: skip
            self.client, self.owned = Client(self.cluster), True
        elif isinstance(scheduler, str):
            self.client, self.owned = Client(scheduler), True
        else:
            self.client, self.owned = scheduler, False
        self.window = 2 * max(1, sum(self.client.nthreads().values()))

    def submit(self, tasks, fork):
        return self.client.submit(execute_group, tasks, fork, pure=False)

    def wait_any(self, pending):
        from distributed import wait

        return set(wait(list(pending), return_when="FIRST_COMPLETED").done)

    def close(self, abort: bool = False) -> None:
        if not self.owned:
            return
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _backend(workers: int, scheduler: Any):
    if scheduler is not None:
        return _Dask(scheduler, max(1, workers))
    if workers == 0:
        return _Serial()
    return LocalPool(workers)


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


# --- the campaign -------------------------------------------------------------------------


def _as_spec(spec: CampaignSpec | str | Path) -> CampaignSpec:
    return spec if isinstance(spec, CampaignSpec) else load_campaign(spec)


def header_of(spec: CampaignSpec, base: Scenario) -> dict[str, Any]:
    """The campaign's header (awareness.campaign.store.make_header)."""
    import dataclasses

    return make_header(spec.identity(), base, dataclasses.asdict(spec))


def groups_of(spec: CampaignSpec, indices: Iterable[int], fork: bool) -> list[list[int]]:
    """The tasks: each run alone, or (``fork``) the runs of a prefix group together."""
    if not fork or spec.share_prefix == 1:
        return [[i] for i in indices]
    by: dict[int, list[int]] = {}
    for i in indices:
        by.setdefault(i // spec.share_prefix, []).append(i)
    return list(by.values())


def run_campaign(
    spec: CampaignSpec | str | Path,
    out_dir: str | Path,
    *,
    runs: int | None = None,
    workers: int | None = None,
    scheduler: Any = None,
    only: int | None = None,
    force: bool = False,
    progress: bool = True,
    fork: bool = True,
) -> CampaignResult:
    """Run (or resume) the campaign ``spec`` (a CampaignSpec or a TOML path) into ``out_dir``
    (module docstring).

    ``runs``: instead of the spec's; ``workers``: processes (0: this process; default: the
    CPUs); ``scheduler``: None (a local pool), ``"local"`` (a Dask LocalCluster on 127.0.0.1),
    a scheduler address or a ``distributed.Client``; ``only``: run that index alone, in this
    process (recorded if the manifest lacks it, else compared with it: ``identical``), and
    write its full run directory to ``out_dir/runs/run_NNNNNN``; ``force``: resume although
    the spec, scenario or code changed; ``progress``: a tqdm bar with the ETA and the running
    Pd and false alarms per hour; ``fork``: simulate prefix groups once where forkable.

    Raises CampaignSpecError (bad spec), CampaignStoreError (changed hashes, a locked
    directory), CampaignInterrupted (Ctrl-C, after recording what finished).
    """
    t_start = time.perf_counter()
    spec = _as_spec(spec)
    if runs is not None:
        spec = spec.with_changes(runs=runs)
    workers = default_workers() if workers is None else workers
    if workers < 0:
        raise ValueError(f"workers: must be >= 0, got {workers}")
    base = resolve_scenario(spec)
    store = CampaignStore(out_dir)
    result = CampaignResult(Path(out_dir), spec.runs)
    with store.lock():
        result.changed = store.open(header_of(spec, base), force)
        done = store.finished()
        if only is not None:
            _run_only(spec, base, store, done, only, result)
        else:
            result.skipped = sum(1 for i in done if i < spec.runs)
            _run_all(spec, base, store, done, workers, scheduler, progress, fork, result)
        store.rebuild_table()
        result.finished = len(store.finished())
    result.wall_s = time.perf_counter() - t_start
    return result


def _run_only(
    spec, base, store: CampaignStore, done: dict, index: int, result: CampaignResult
) -> None:
    """Run ``index`` alone from the start, compare it with the manifest's entry, write its
    run directory."""
    from awareness.harness.rundir import write_run_dir

    if not 0 <= index < spec.runs:
        raise ValueError(f"only: run {index} is not in this campaign (0 to {spec.runs - 1})")
    plan = plan_run(spec, base, index)
    scenario = plan.scenario(base)
    try:
        record = simulate(
            scenario,
            plan.faults,
            seed=plan.seed,
            knowledge=spec.knowledge,
            duration_s=spec.duration_s,
        )
        entry, stats = _entry(plan, record)
    except RunStopped as stop:
        record = stop.record
        entry, stats = _entry(plan, stop)
    write_run_dir(record, store.dir / "runs" / f"run_{index:06d}", overwrite=True)
    old = done.get(index)
    if old is not None:
        result.identical = old.get("record_hash") == entry.get("record_hash")
        return
    _record(store, None, entry, stats)
    result.ran, result.failed = 1, int(entry["status"] == "failed")


def _record(store: CampaignStore, append: Callable | None, entry: dict, stats: dict | None) -> None:
    """Stats first, then the manifest line (the commit point)."""
    if stats is not None:
        store.write_stats(entry["index"], stats)
    if append is None:
        with store.appender() as a:
            a(entry)
    else:
        append(entry)


def _run_all(spec, base, store, done, workers, scheduler, progress, fork, result) -> None:
    rows = [e for i, e in done.items() if i < spec.runs]
    todo = [i for i in range(spec.runs) if i not in done]
    stop_reason = _stop_reason(spec, rows)
    if stop_reason:
        result.stopped = stop_reason
        return
    tasks = ([RunTask(plan_run(spec, base, i), base, spec.knowledge, spec.duration_s) for i in g]
             for g in groups_of(spec, todo, fork))  # fmt: skip
    if workers and scheduler is None:
        warm_up_kernels()
    bar = _bar(spec, len(rows), progress)
    _postfix(bar, rows)
    backend = _backend(workers, scheduler)
    pending: dict = {}  # future -> its group of tasks
    try:
        with store.appender() as append:
            while True:
                while not result.stopped and len(pending) < backend.window:
                    group = next(tasks, None)
                    if group is None:
                        break
                    pending[backend.submit(group, fork)] = group
                if not pending:
                    break
                for f in backend.wait_any(pending):
                    for entry, stats in _outcomes(f, pending.pop(f)):
                        _record(store, append, entry, stats)
                        rows.append(entry)
                        result.ran += 1
                        result.failed += entry["status"] == "failed"
                        _postfix(bar, rows)
                        if bar is not None:
                            bar.update(1)
                    result.stopped = result.stopped or _stop_reason(spec, rows)
    except KeyboardInterrupt:
        backend.close(abort=True)
        if bar is not None:
            bar.close()
        store.rebuild_table()
        result.finished = len(store.finished())
        raise CampaignInterrupted(result, _resume_message(store, result, len(pending))) from None
    except BaseException:
        backend.close(abort=True)
        raise
    backend.close()
    if bar is not None:
        bar.close()


def _outcomes(future, group: list[RunTask]) -> list[tuple[dict, dict | None]]:
    """A task's results; a task that could not finish at all (Dask gave up on it after it
    killed its workers) is a failed entry per run with the error. A broken local pool (a
    worker killed) stops the campaign: which run did it is unknown, so none is recorded."""
    from concurrent.futures.process import BrokenProcessPool

    try:
        return future.result()
    except BrokenProcessPool as exc:
        raise RuntimeError(
            f"a worker process died ({exc}); the manifest holds every finished run and the same "
            "command resumes the campaign (run --workers 0 to see a crash in this process)"
        ) from exc
    except Exception as exc:
        return [_failed(t.plan, exc, 0.0) for t in group]


def _resume_message(store: CampaignStore, result: CampaignResult, in_flight: int) -> str:
    return (
        f"interrupted: {result.finished} of {result.runs} runs finished and recorded in "
        f"{store.manifest_path}"
        + (f" ({in_flight} task(s) in flight dropped)" if in_flight else "")
        + "; the same command resumes it (finished runs are skipped)"
    )


def _stop_reason(spec: CampaignSpec, rows: list[dict]) -> str:
    rule = spec.stop
    if rule is None or len(rows) < rule.min_runs:
        return ""
    widest = score.widest_interval(rows, rule.confidence)
    if widest is not None and widest[1] < rule.ci_width:
        return (
            f"stopping rule: every probability's {rule.confidence:.0%} interval is narrower "
            f"than {rule.ci_width:g} after {len(rows)} runs (widest: {widest[0]}, {widest[1]:.3f})"
        )
    return ""


def _bar(spec: CampaignSpec, done: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(
        total=spec.runs,
        initial=done,
        unit="run",
        desc=spec.name,
        mininterval=0.5,
        dynamic_ncols=True,
    )


def _postfix(bar, rows: list[dict]) -> None:
    if bar is None:
        return
    s = score.running(rows)
    pd = "-" if s["pd"] is None else f"{s['pd']:.2f}"
    fa = "-" if s["fa_per_h"] is None else f"{s['fa_per_h']:.3g}"
    bar.set_postfix_str(f"Pd={pd} FA/h={fa} failed={s['failed']}", refresh=False)


def warm_up_kernels() -> None:
    """The numba cache filled before the workers start (in parallel, on a machine's first
    campaign), so that they load the kernels instead of each compiling them."""
    from awareness.harness.warmup import warm_up

    def announce(plan: dict) -> None:
        print(
            f"first run on this machine: compiling the numba kernels in {plan['jobs']} "
            f"process(es) (once, about {plan['estimated_s']:.0f} s) ...",
            file=sys.stderr,
            flush=True,
        )

    warm_up(announce=announce)


__all__ = [
    "CampaignInterrupted",
    "CampaignResult",
    "LocalPool",
    "RunTask",
    "default_workers",
    "execute_group",
    "fork_tick",
    "forkable",
    "run_campaign",
    "simulate_forked",
]
