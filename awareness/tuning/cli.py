"""``awareness tune FILTER``: fit a filter's noise figures by the innovations' likelihood over
seeded runs and print them with their confidence and the NIS and NEES before and after.

Wiring: one entry of ``WORKFLOWS`` in awareness/cli.py (``"tune": ("awareness.tuning.cli",
help, description)``); :func:`add_arguments` adds the examples and the parameters' list as the
sub-command's epilog. Until then: ``python -m awareness.tuning.cli FILTER ...``.

Exit codes: 0 done; 2 bad input (nothing simulated).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from awareness.tuning.catalog import DEFAULT_PARAMETERS, FILTERS, PARAMETERS
from sim.errors import InputError
from sim.scenario import default_scenario, load_scenario, parse_duration_s

__all__ = ["EXAMPLES", "add_arguments", "main"]

EXAMPLES = """\
examples:
  awareness tune attitude                      ARW, RRW and star-tracker noise from 10x off
  awareness tune soc --mis-set 0.1             current noise and IR allowance from 0.1x off
  awareness tune attitude --params sigma_cross_rad --runs 3 --duration 1h --seed 40

parameters (--params, comma-separated; defaults marked *):
""" + "\n".join(
    f"  {p.filter:<9}{'*' if p.name in DEFAULT_PARAMETERS[p.filter] else ' '} {p.name:<22} {p.doc}"
    for p in PARAMETERS.values()
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``awareness tune`` on ``parser`` (a sub-command's parser), and its
    epilog: the examples and the parameters."""
    parser.epilog = EXAMPLES
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("filter", choices=FILTERS, help="the filter to tune")
    parser.add_argument("--scenario", default=None, help="scenario TOML (default: Bennu approach)")
    parser.add_argument("--runs", type=int, default=2, help="seeded runs (default 2)")
    parser.add_argument("--duration", default="30min", help="each run's length (default 30min)")
    parser.add_argument(
        "--seed", type=int, default=None, help="first run's seed, then +1 (default: scenario's)"
    )
    parser.add_argument(
        "--mis-set",
        type=float,
        default=10.0,
        metavar="FACTOR",
        help="start the fitted figures at FACTOR times their nominal values (default 10)",
    )
    parser.add_argument(
        "--params",
        default=None,
        metavar="NAME[,NAME...]",
        help="the figures to fit (default: the filter's starred ones below)",
    )
    parser.add_argument(
        "--decades", type=float, default=2.0, help="search within this many decades of the start"
    )
    parser.add_argument(
        "--nees-every", type=float, default=30.0, help="NEES sample spacing [s] (default 30)"
    )
    parser.add_argument(
        "--skip", type=float, default=300.0, help="no NEES sample before this [s] (default 300)"
    )


def main(args: argparse.Namespace) -> int:
    """Run ``awareness tune`` with parsed ``args``; the exit code."""
    try:
        plan = _plan(args)
    except (InputError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    scenario, seeds, duration_s, names = plan
    t0 = time.perf_counter()
    print(
        f"simulating {len(seeds)} run(s) of {duration_s:g} s (seeds {seeds[0]}..{seeds[-1]}) ...",
        file=sys.stderr,
        flush=True,
    )
    from awareness.tuning.fit import format_tuning, tune
    from awareness.tuning.replay import record_runs

    runs = record_runs(scenario, seeds, duration_s)
    print(f"fitting {', '.join(names)} ...", file=sys.stderr, flush=True)
    try:
        result = tune(
            runs,
            args.filter,
            names,
            args.mis_set,
            decades=args.decades,
            nees_every_s=args.nees_every,
            skip_s=args.skip,
        )
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(format_tuning(result))
    print(f"\n({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    return 0


def _plan(args: argparse.Namespace):
    """``(scenario, seeds, duration_s, parameter names)`` from ``args``, every argument checked
    before anything is simulated (ValueError or InputError naming the argument)."""
    if args.filter not in FILTERS:
        raise ValueError(f"FILTER: unknown {args.filter!r}; one of {', '.join(FILTERS)}")
    if args.runs < 1:
        raise ValueError(f"--runs: must be >= 1, got {args.runs}")
    _positive("--mis-set", args.mis_set)
    _positive("--decades", args.decades)
    _positive("--nees-every", args.nees_every)
    if not (math.isfinite(args.skip) and args.skip >= 0.0):
        raise ValueError(f"--skip: must be a finite number >= 0, got {args.skip}")
    duration_s = parse_duration_s(args.duration, "--duration")
    if not duration_s > args.skip:
        raise ValueError(f"--duration: must be longer than --skip ({args.skip:g} s)")
    if args.seed is not None and args.seed < 0:
        raise ValueError(f"--seed: must be >= 0, got {args.seed}")
    scenario = load_scenario(args.scenario) if args.scenario else default_scenario()
    first = scenario.run.seed if args.seed is None else args.seed
    names = DEFAULT_PARAMETERS[args.filter]
    if args.params:
        names = tuple(n.strip() for n in args.params.split(",") if n.strip())
        if not names or len(set(names)) != len(names):
            raise ValueError(f"--params: one or more names, each once, got {args.params!r}")
        for n in names:
            p = PARAMETERS.get(n)
            if p is None or p.filter != args.filter:
                mine = [k for k, v in PARAMETERS.items() if v.filter == args.filter]
                raise ValueError(
                    f"--params: {n!r} is not a {args.filter} figure; one of {', '.join(mine)}"
                )
    return scenario, list(range(first, first + args.runs)), duration_s, names


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name}: must be a finite number > 0, got {value}")


def _standalone(argv: list[str] | None = None) -> int:
    """``python -m awareness.tuning.cli FILTER ...`` (until awareness/cli.py wires it in)."""
    parser = argparse.ArgumentParser(
        prog="awareness tune",
        description="Fit a filter's noise figures by the innovations' likelihood over seeded "
        "runs (simulated once, replayed per candidate); print them with their 95 % factor and "
        "the NIS and NEES before and after against their chi-square bands.",
    )
    add_arguments(parser)
    return main(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(_standalone())
