"""The paper's cruise-approach case study in closed loop, with its figures.

    python examples/case_study.py [--hours 8] [--out runs/case_study]

Runs the default scenario (the 178 kg SmallSat approaching Bennu from 300 km) with the
flight software on its own estimators (``--knowledge perfect`` for the paper's ground-truth
assumption), prints the executive's mode changes and the TCMs, and draws the paper's three
case-study figures, the communications figure and the estimation errors against +-3 sigma.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from awareness.harness.plots import plot_run
from awareness.harness.runner import run_scenario
from sim.scenario import default_scenario


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--hours", type=float, default=8.0)
    p.add_argument("--out", default="runs/case_study")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it holds a run")
    p.add_argument("--knowledge", choices=("estimated", "perfect"), default="estimated")
    args = p.parse_args(argv)
    record = run_scenario(
        default_scenario(),
        3600.0 * args.hours,
        out_dir=Path(args.out),
        overwrite=args.overwrite,
        knowledge=args.knowledge,
    )
    for m in record.modes:
        print(f"+{m['elapsed_s'] / 3600:6.2f} h  {m['from']:>9s} -> {m['to']:<9s} {m['reason']}")
    summary = record.summary()
    for t in summary["tcms"]:
        print(f"TCM: dv {1e3 * t['dv_m_s']:.1f} mm/s, burn {t['burn_s']:.0f} s ({t['solver']})")
    for path in plot_run(args.out):
        print(f"figure: {path}")
    return summary


if __name__ == "__main__":
    main()
