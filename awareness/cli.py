"""Command-line interface: ``awareness run``, ``awareness plot``, ``awareness faults``,
``awareness schema``, ``awareness warmup``, and the workflows each in its own package
(:data:`WORKFLOWS`): ``awareness campaign``, ``awareness report``, ``awareness tune``,
``awareness propagate``.

Exit codes: 0 done; 2 bad input (scenario, faults, --out, --duration, --jobs), nothing simulated
and nothing written; 1 the run stopped on an error (what was computed is written, with
``"complete": false``), or its directory or figures could not be written after the run (the
message says where the run is); 130 interrupted by Ctrl-C (likewise written; during the warm-up
that precedes a run, nothing has been computed and nothing is written).

``awareness run`` first makes sure the numba cache holds the kernels (awareness.harness.warmup):
on a machine's first run it compiles them in parallel processes, saying so on stderr; a problem
of the warm-up is a warning, never a failure of the run.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from sim.errors import InputError
from sim.scenario import ScenarioError, default_scenario, load_scenario, parse_duration_s

EXAMPLES_RUN = """\
examples:
  awareness run --duration 6h                      default scenario, closed loop, 6 h
  awareness run my.toml --out runs/mine            a scenario file (states only what differs)
  awareness run --faults wheel.toml --seed 7       faults from a file of [[fault]] tables
  awareness run --truth-only --duration 1d         the truth world alone (no sensors, no FSW)
  awareness run --record-measurements --out runs/m also write measurements.parquet
  awareness run --out runs/old --overwrite         replace an existing run directory

exit codes: 0 done; 2 bad input (nothing written); 1 the run stopped on an error and 130 on
Ctrl-C (both write what was computed, with "complete": false in summary.json)
"""

EXAMPLE_FAULT = """\
a fault file holds [[fault]] tables:

  [[fault]]
  target = "wheel_3"          # a component listed above
  kind = "wheel_friction"
  onset = "2h"                # seconds, or "90s", "30min", "2h", "1d" from the start
  duration = "30min"          # or leave out (permanent)
  magnitude = 1e-4
"""


#: Commands whose module provides ``add_arguments(parser)`` and ``main(args) -> exit code``:
#: name -> (module, help, description).
WORKFLOWS = {
    "campaign": (
        "awareness.campaign.cli",
        "run, resume or re-run part of a fault-injection campaign (a TOML spec)",
        "Run a fault-injection campaign: sampled dispersions and faults, many seeded runs on a "
        "local pool of worker processes or Dask, a directory that loses nothing (resumable, each "
        "run reproducible alone), scored with confidence intervals.",
    ),
    "report": (
        "awareness.campaign.report_cli",
        "write a campaign directory's report (figures, report.html) from its stored results",
        "Write a campaign's report from its directory: Pd and false alarms per hour with "
        "confidence intervals, latency, the isolation confusion matrix, ROC by re-thresholding "
        "the recorded statistics, NIS; figures as PNG and one self-contained HTML page.",
    ),
    "tune": (
        "awareness.tuning.cli",
        "fit a filter's noise figures by the innovations' likelihood over seeded runs",
        "Fit the attitude or SoC filter's noise figures (gyro ARW and RRW, star-tracker noise, "
        "battery current noise, IR allowance) by maximising the innovations' likelihood over "
        "seeded runs simulated once and replayed per candidate; print them with their 95 % "
        "factor and the NIS and NEES before and after against their chi-square bands.",
    ),
    "propagate": (
        "awareness.uncertainty.cli",
        "push attitude, orbit or power uncertainty through the paper's chains "
        "(linearised, unscented, Monte Carlo side by side)",
        "Propagate the spacecraft's knowledge uncertainty through one of the paper's chains "
        "by linearisation, the unscented transform and Monte Carlo; print each stage by each "
        "method and draw the output's distribution.",
    ),
}


def _workflow(name: str):
    import importlib

    return importlib.import_module(WORKFLOWS[name][0])


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="awareness",
        description="Situational-awareness toolkit for a deep-space SmallSat.",
        epilog="Run 'awareness COMMAND --help' for a command's options and examples.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser(
        "run",
        help="run a scenario (the packaged default if none is given)",
        description="Run a scenario in closed loop (the flight software on its own estimators, "
        "or on perfect knowledge with --knowledge perfect) and write its run directory.",
        epilog=EXAMPLES_RUN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("scenario", nargs="?", help="scenario TOML file (default: Bennu approach)")
    run.add_argument("--out", default=None, help="run directory (default: runs/<scenario name>)")
    run.add_argument(
        "--overwrite", action="store_true", help="replace --out if it holds an older run"
    )
    run.add_argument(
        "--duration", default=None, help="e.g. 3600, 90min, 6h, 3d (default: scenario)"
    )
    run.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    run.add_argument(
        "--faults",
        action="append",
        default=[],
        metavar="FILE.toml",
        help="file of [[fault]] tables (target, kind, onset, ...); may be given more than once "
        "('awareness faults' lists kinds and targets)",
    )
    run.add_argument(
        "--allow-late-faults",
        action="store_true",
        help="warn, instead of stopping, about faults due after the end of the run",
    )
    run.add_argument(
        "--knowledge",
        choices=("estimated", "perfect"),
        default="estimated",
        help="what the flight software flies on: its estimators (default) or a labelled copy "
        "of the truth, for comparison",
    )
    run.add_argument(
        "--no-awareness",
        action="store_true",
        help="the estimators alone: no fault detection, isolation or response (for comparison; "
        "the scenario's [awareness] enabled = false does the same)",
    )
    run.add_argument("--truth-only", action="store_true", help="no sensors, no onboard software")
    run.add_argument(
        "--record-measurements",
        action="store_true",
        help="also write measurements.parquet (sensors faster than steps.record_s decimated)",
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument("--no-plots", action="store_true", help="do not draw the figures")
    plot = sub.add_parser("plot", help="redraw the figures of a run directory")
    plot.add_argument("run_dir")
    faults = sub.add_parser(
        "faults",
        help="list the fault kinds and the components they apply to",
        epilog=EXAMPLE_FAULT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    faults.add_argument("scenario", nargs="?", help="scenario whose components to list")
    sub.add_parser("schema", help="print the record's columns and units (Markdown)")
    warm = sub.add_parser(
        "warmup",
        help="compile the kernels into the numba cache in parallel, once per machine",
        description="Compile the kernels into the numba cache in parallel, once per machine "
        "('awareness run' does it too, when the cache lacks them; this does it ahead).",
    )
    warm.add_argument(
        "--jobs", type=int, default=None, help="at most N processes (default: the CPUs)"
    )
    warm.add_argument(
        "--force", action="store_true", help="compile again even what the cache already holds"
    )
    for name, (_, help_, description) in WORKFLOWS.items():
        _workflow(name).add_arguments(sub.add_parser(name, help=help_, description=description))
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return _main(args)
    except KeyboardInterrupt:  # outside a run (which handles its own): nothing to save
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (awareness faults | head): not an error
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def _main(args) -> int:
    if args.command == "run":
        return _run(args)
    if args.command == "plot":
        from awareness.harness.plots import plot_run

        try:
            for path in plot_run(args.run_dir):
                print(path)
        except (FileNotFoundError, OSError, ValueError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.command == "faults":
        return _faults(args)
    if args.command == "schema":
        print(_schema_markdown())
        return 0
    if args.command == "warmup":
        return _warmup(args)
    if args.command in WORKFLOWS:
        return _workflow(args.command).main(args)
    return 2


def _announce_warmup(plan: dict) -> None:
    n = plan["jobs"]
    print(
        f"first run on this machine: compiling the numba kernels in {n} "
        f"process{'es' if n != 1 else ''} (once, about {plan['estimated_s']:.0f} s) ...",
        file=sys.stderr,
        flush=True,
    )


def _warmup(args) -> int:
    from awareness.harness.warmup import describe, warm_up

    if args.jobs is not None and args.jobs < 1:
        print(f"error: --jobs: must be >= 1, got {args.jobs}", file=sys.stderr)
        return 2
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = _show_warning
        report = warm_up(args.jobs, force=args.force)
    print(describe(report))
    return 0


def _scenario(args):
    from sim.scenario import with_overrides

    scenario = load_scenario(args.scenario) if args.scenario else default_scenario()
    overrides = {}
    if getattr(args, "duration", None) is not None:
        overrides["duration_s"] = parse_duration_s(args.duration, "--duration")
        if overrides["duration_s"] <= 0:
            raise ScenarioError("--duration: must be > 0")
    if getattr(args, "seed", None) is not None:
        if args.seed < 0:
            raise ScenarioError(f"--seed: must be >= 0, got {args.seed}")
        overrides["seed"] = args.seed
    if getattr(args, "no_awareness", False):
        scenario = with_overrides(scenario, awareness={"enabled": False})
    if overrides:
        try:
            scenario = with_overrides(scenario, run=overrides)
        except ScenarioError as exc:
            msg = str(exc).replace("run.duration_s", "--duration").replace("run.seed", "--seed")
            raise ScenarioError(msg) from None
    return scenario


def _run(args) -> int:
    from awareness.harness.rundir import RunDirError, check_out_dir, write_run_dir
    from awareness.harness.runner import RunInterrupted, RunStopped, simulate
    from awareness.harness.warmup import warm_up
    from faults import load_faults

    try:
        scenario = _scenario(args)
        specs = []
        for path in args.faults:
            specs += load_faults(path, id_start=len(specs) + len(scenario.faults) + 1)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.record_measurements and args.truth_only:
        print("error: --record-measurements: a --truth-only run has no sensors", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / scenario.run.name
    try:
        check_out_dir(out, args.overwrite)
    except RunDirError as exc:
        print(f"error: --out {exc}", file=sys.stderr)
        return 2
    code = 0
    try:
        # Warnings are shown as they come (a late fault's before the run starts, so also when
        # it is interrupted), each once per place, as "warning: ..."; deprecations are the
        # developers' business (Python hides them too).
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.simplefilter("ignore", DeprecationWarning)
            warnings.simplefilter("ignore", PendingDeprecationWarning)
            warnings.showwarning = _show_warning
            # The kernels into the numba cache (in parallel, on a machine's first run) once the
            # inputs are checked and the run built; Ctrl-C there is a KeyboardInterrupt before
            # the run: 130, nothing to write.
            record = simulate(
                scenario,
                specs,
                knowledge=None if args.truth_only else args.knowledge,
                with_sensors=not args.truth_only,
                record_measurements=args.record_measurements,
                allow_late_faults=args.allow_late_faults,
                progress=not args.no_progress,
                on_ready=lambda: warm_up(announce=_announce_warmup),
            )
    except InputError as exc:
        print(f"error: {str(exc).replace('run.duration_s', '--duration')}", file=sys.stderr)
        return 2
    except RunInterrupted as stop:
        record, code = stop.record, 130
    except RunStopped as stop:
        record, code = stop.record, 1
    try:
        write_run_dir(record, out, overwrite=args.overwrite)
    except RunDirError as exc:  # after simulating: not bad input; the message says where it is
        print(f"error: --out {exc}", file=sys.stderr)
        return code or 1
    s = record.summary()
    if code:
        print(f"error: {record.reason}; what was computed is in {out}", file=sys.stderr)
    print(
        f"{s['scenario']}: {s['simulated_s'] / 3600:.2f} h simulated in {s['wall_s']:.1f} s "
        f"(real-time factor {s['real_time_factor'] or 0:.0f}); record in {out}"
    )
    if args.no_plots or record.rows < 2:
        return code
    if code == 130:  # Ctrl-C: leave now; the figures can be drawn afterwards
        print(f"figures not drawn; 'awareness plot {out}' draws them", file=sys.stderr)
        return code
    from awareness.harness.plots import plot_run

    try:
        for path in plot_run(out):
            print(f"figure: {path}")
    except Exception as exc:  # the run is written: a figure's failure must not hide that
        print(
            f"error: the figures could not be drawn ({type(exc).__name__}: {exc}); the run is "
            f"in {out} ('awareness plot {out}' draws them)",
            file=sys.stderr,
        )
        return code or 1
    return code


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr, flush=True)


def _faults(args) -> int:
    from faults import kinds_table
    from faults.injector import applies
    from faults.kinds import get_kind
    from sim.sensors import SensorSuite
    from sim.world import World

    try:
        scenario = _scenario(args)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from sim.scenario import sensors_config
    from sim.seeding import RunSeeds

    world = World(scenario)
    suite = SensorSuite(sensors_config(scenario), RunSeeds(0), scenario.steps.attitude_s)
    components = {**world.components, **suite.components}
    lines = ["| kind | magnitude | other parameters | targets |", "|---|---|---|---|"]
    for row in kinds_table():
        kind = get_kind(row["kind"])
        targets = [n for n, c in components.items() if applies(kind, c.kind)]
        shown = ", ".join(targets) or "-"  # every one: a target left out cannot be found
        params = ", ".join([*(f"{p} (required)" for p in row["required"]), *row["optional"]])
        lines.append(
            f"| `{row['kind']}` | {row['magnitude'] or 'none'} | {params or '-'} | {shown} |"
        )
    print("\n".join(lines))
    print()
    print(EXAMPLE_FAULT)
    return 0


def _schema_markdown() -> str:
    from awareness.harness.runner import build

    lines = ["| column | unit | type | meaning |", "|---|---|---|---|"]
    for c in build(default_scenario(), knowledge="estimated").columns():  # the default run
        names = c.names()
        shown = (
            names[0]
            if len(names) == 1
            else f"{c.name}_{{{','.join(n[len(c.name) + 1 :] for n in names)}}}"
        )
        lines.append(f"| `{shown}` | {c.unit} | {c.dtype} | {c.doc} |")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
