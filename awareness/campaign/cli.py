"""``awareness campaign SPEC.toml --out DIR``: run, resume or re-run part of a campaign, then
write its report.

:func:`add_arguments` fills a (sub)parser, :func:`main` runs the parsed arguments; :func:`run`
does both (``python -m awareness.campaign``).

Exit codes: 0 done (every run recorded; with ``--only``, the run's bits equal the manifest's
or it was new); 1 some runs failed (each is recorded with its traceback), ``--only`` gave
different bits, or a worker process died (the same command resumes); 2 bad input (the spec, a changed spec, scenario or code without ``--force``,
a directory another campaign holds): nothing is simulated; 130 Ctrl-C (the manifest holds
every finished run: the same command resumes).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sim.errors import InputError

EXAMPLES = """\
examples:
  awareness campaign examples/campaigns/smoke.toml --out runs/smoke
  awareness campaign held_in.toml --out runs/held --workers 2 --runs 200
  awareness campaign held_in.toml --out runs/held            the same again: resumes
  awareness campaign held_in.toml --out runs/held --only 137 run 137 alone: same bits?
  awareness campaign held_in.toml --out runs/held --scheduler tcp://scheduler-host:8786
  awareness campaign held_in.toml --out runs/held --scheduler local --workers 2
  awareness campaign held_in.toml --out runs/held --report-only

DIR holds campaign.json (spec and hashes), manifest.jsonl (one line per finished run),
stats/ (each run's detector statistics), summaries.parquet (the runs table) and report/
(figures, report.html, report.json).

exit codes: 0 done; 1 some runs failed (recorded) or --only differed; 2 bad input (nothing
run); 130 Ctrl-C (the same command resumes)
"""


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The campaign's options on ``p`` (a subparser of ``awareness`` or a parser of its own)."""
    p.description = p.description or (
        "Run a fault-injection campaign (a TOML spec of dispersions and sampled faults) into a "
        "directory that loses nothing: resumable, each run reproducible alone, scored with "
        "confidence intervals."
    )
    p.epilog = p.epilog or EXAMPLES
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("spec", metavar="SPEC.toml", help="campaign file (examples/campaigns/)")
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="campaign directory (default: runs/campaign-<name>)",
    )
    p.add_argument(
        "--runs", type=int, default=None, metavar="N", help="instead of the spec's campaign.runs"
    )
    p.add_argument(
        "--duration",
        default=None,
        help="each run's length instead of the spec's, e.g. 600, 30min, 6h",
    )
    p.add_argument(
        "--workers", type=int, default=None, metavar="N",
        help="worker processes (default: the CPUs; 0: in this process)",
    )  # fmt: skip
    p.add_argument(
        "--scheduler", default=None, metavar="ADDRESS|local",
        help="Dask: a scheduler's address (tcp://host:8786), or 'local' for a LocalCluster of "
        "--workers processes on 127.0.0.1 (default: a local process pool, no Dask)",
    )  # fmt: skip
    p.add_argument(
        "--only",
        type=int,
        default=None,
        metavar="I",
        help="run I alone (its run directory in DIR/runs/)",
    )
    p.add_argument(
        "--force", action="store_true", help="resume although the spec, scenario or code changed"
    )
    p.add_argument(
        "--no-fork", action="store_true", help="never fork shared prefixes (share_prefix)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-report", action="store_true", help="do not write the report")
    p.add_argument("--report-only", action="store_true", help="only (re)write the report of DIR")
    return p


def _spec(args):
    from awareness.campaign.spec import load_campaign

    try:
        return load_campaign(args.spec, duration=args.duration)
    except InputError as exc:
        raise InputError(str(exc).replace("campaign.duration", "--duration")) from None


def main(args: argparse.Namespace) -> int:
    """Run the parsed arguments (see the module docstring for the exit codes)."""
    from awareness.campaign.engine import CampaignInterrupted, run_campaign
    from awareness.campaign.store import CampaignStoreError

    for name in ("runs", "workers", "only"):
        v = getattr(args, name)
        if v is not None and v < (1 if name == "runs" else 0):
            print(
                f"error: --{name}: must be >= {1 if name == 'runs' else 0}, got {v}",
                file=sys.stderr,
            )
            return 2
    try:
        spec = _spec(args)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / f"campaign-{spec.name}"
    if args.report_only:
        return write_report(out)
    try:
        result = run_campaign(
            spec, out, runs=args.runs, workers=args.workers, scheduler=args.scheduler,
            only=args.only, force=args.force, progress=not args.no_progress, fork=not args.no_fork,
        )  # fmt: skip
    except (InputError, CampaignStoreError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except CampaignInterrupted as stop:
        print(stop.message, file=sys.stderr)
        return 130
    except RuntimeError as exc:  # the local pool broke (a worker killed): resumable
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if result.changed:
        print(
            f"warning: resumed with --force although the {', '.join(result.changed)} changed",
            file=sys.stderr,
        )
    print(_describe(result, args.only))
    code = _code(result)
    if not args.no_report and args.only is None:
        code = write_report(out) or code
    return code


def _describe(result, only: int | None) -> str:
    if only is not None:
        if result.identical is None:
            return f"run {only}: recorded in {result.out_dir}/manifest.jsonl; its run directory: {result.out_dir}/runs/run_{only:06d}"
        same = "identical to" if result.identical else "DIFFERENT from"
        return f"run {only}: bits {same} the campaign's record of it; its run directory: {result.out_dir}/runs/run_{only:06d}"
    text = (
        f"{result.finished} of {result.runs} runs in {result.out_dir} ({result.ran} run now, "
        f"{result.skipped} finished before, {result.failed} failed now) in {result.wall_s:.1f} s"
    )
    return text + (f"; {result.stopped}" if result.stopped else "")


def _code(result) -> int:
    if result.identical is False or result.failed:
        return 1
    return 0


def write_report(out: Path) -> int:
    """Write the report of the campaign directory ``out``; the exit code (2: not a campaign
    directory, with the message)."""
    from awareness.campaign.report import report
    from awareness.campaign.store import CampaignStoreError

    try:
        paths = report(out)
    except CampaignStoreError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"report: {paths['html']}")
    return 0


def run(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run (``python -m awareness.campaign``)."""
    parser = add_arguments(argparse.ArgumentParser(prog="awareness campaign"))
    try:
        return main(parser.parse_args(argv))
    except KeyboardInterrupt:  # outside a campaign's own handling (loading, the report)
        print("interrupted", file=sys.stderr)
        return 130


__all__ = ["EXAMPLES", "add_arguments", "main", "run"]
