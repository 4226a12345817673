"""``awareness propagate CHAIN``: the paper's uncertainty chains by linearisation, the unscented
transform and Monte Carlo, side by side (issue 20, item 3).

Wired into ``awareness.cli`` by :func:`add_arguments` (on the ``propagate`` sub-parser) and
:func:`main` (returns the exit code: 0 done, 2 bad input, nothing computed or written).
Prints, per chain, where every default came from and each stage's mean and standard deviation
by the three methods with Monte Carlo's confidence intervals and the chain's tail probability;
writes ``propagate_<chain>.png`` (:mod:`awareness.uncertainty.plots`) and
``propagate_<chain>.json`` (the same numbers) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from awareness.uncertainty.catalog import CHAIN_KEYS, RATE_MODES

if TYPE_CHECKING:  # the models are imported by main(), not by the parser (catalog docstring)
    from awareness.uncertainty.chains import ChainCase
    from awareness.uncertainty.propagate import Propagation

__all__ = ["SIGMA_KEYS", "add_arguments", "main", "report"]

#: ``--sigma KEY=VALUE``: per chain, the keys it takes, each with its builder argument and the
#: factor from the key's unit to SI.
SIGMA_KEYS: dict[str, dict[str, tuple[str, float]]] = {
    "link": {"attitude_deg": ("attitude_sigma_rad", math.pi / 180.0)},
    "tcm": {
        "position_m": ("position_sigma_m", 1.0),
        "velocity_m_s": ("velocity_sigma_m_s", 1.0),
    },
    "recharge": {
        "attitude_deg": ("attitude_sigma_rad", math.pi / 180.0),
        "health": ("health_sigma", 1.0),
    },
}

EXAMPLES = """\
chains:
  link      attitude error -> pointing loss -> C/N0 -> rate, Eb/N0 -> Go-Back-N throughput
  tcm       orbit knowledge at the first TCM -> B-plane miss at the aim point -> miss distance
  recharge  array health, attitude error -> generation -> net power -> time to recharge

examples:
  awareness propagate link                                 the default scenario's own figures
  awareness propagate link --sigma attitude_deg=2          a 2 deg attitude error per axis
  awareness propagate link --offset-deg 2 --rate adaptive  Earth 2 deg off the boresight
  awareness propagate tcm --sigma velocity_m_s=1e-3 --samples 20000 --seed 7
  awareness propagate all --out runs/propagate

--sigma keys (1-sigma, in the unit the key names; defaults from the scenario):
  link: attitude_deg    tcm: position_m, velocity_m_s    recharge: attitude_deg, health
"""

#: Bootstrap resamples of the printed standard-deviation intervals.
N_BOOT = 1000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``propagate`` sub-command's arguments (on its sub-parser)."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EXAMPLES
    parser.add_argument("chain", choices=[*CHAIN_KEYS, "all"], help="which chain (or all three)")
    parser.add_argument(
        "--samples", type=int, default=10_000, help="Monte Carlo samples (default 10000)"
    )
    parser.add_argument(
        "--seed", type=int, default=None, help="Monte Carlo seed (default: the scenario's)"
    )
    parser.add_argument(
        "--sigma",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override an input 1-sigma (keys below); may be given more than once",
    )
    parser.add_argument(
        "--offset-deg",
        type=float,
        default=0.0,
        help="link: the Earth's angle from the estimated boresight (default 0: on target)",
    )
    parser.add_argument(
        "--rate",
        choices=RATE_MODES,
        default="planned",
        help="link: the rate held as planned on boresight (default) or eq:data-rate at the "
        "realised C/N0",
    )
    parser.add_argument("--scenario", default=None, help="scenario TOML (default: Bennu approach)")
    parser.add_argument(
        "--confidence", type=float, default=0.95, help="of the intervals (default 0.95)"
    )
    parser.add_argument(
        "--out", default="runs/propagate", help="directory of the figures and JSON files"
    )
    parser.add_argument("--no-plots", action="store_true", help="print only; write nothing")


def _sigma_settings(keys: list[str], items: list[str]) -> dict[str, dict[str, float]]:
    """``--sigma`` items as builder keyword arguments per chain; ValueError names the item."""
    out: dict[str, dict[str, float]] = {k: {} for k in keys}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"--sigma {item!r}: expected KEY=VALUE")
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"--sigma {item!r}: {text!r} is not a number") from None
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"--sigma {item!r}: must be finite and > 0")
        takers = [k for k in keys if key in SIGMA_KEYS[k]]
        if not takers:
            allowed = sorted({s for k in keys for s in SIGMA_KEYS[k]})
            raise ValueError(f"--sigma {item!r}: unknown key {key!r}; allowed: {allowed}")
        for k in takers:
            arg, to_si = SIGMA_KEYS[k][key]
            out[k][arg] = value * to_si
    return out


def _settings(args: argparse.Namespace) -> dict[str, dict]:
    keys = list(CHAIN_KEYS) if args.chain == "all" else [args.chain]
    settings = _sigma_settings(keys, list(args.sigma))
    link_only = args.offset_deg != 0.0 or args.rate != "planned"
    if link_only and "link" not in keys:
        raise ValueError("--offset-deg and --rate apply to the link chain only")
    if "link" in settings:
        if not (math.isfinite(args.offset_deg) and 0.0 <= args.offset_deg < 180.0):
            raise ValueError(f"--offset-deg: must be in [0, 180), got {args.offset_deg}")
        settings["link"].update(offset_rad=math.radians(args.offset_deg), rate=args.rate)
    if args.samples < 2:
        raise ValueError(f"--samples: must be >= 2, got {args.samples}")
    if args.seed is not None and args.seed < 0:
        raise ValueError(f"--seed: must be >= 0, got {args.seed}")
    if not 0.0 < args.confidence < 1.0:
        raise ValueError(f"--confidence: must be in (0, 1), got {args.confidence}")
    return settings


def _cells(x) -> list[str]:
    return [f"{float(v):.6g}" for v in x]


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(r[c]) for r in [header, *rows]) for c in range(len(header))]
    line = "  ".join("-" * w for w in widths)
    fmt = [
        h.ljust(w) if c < 2 else h.rjust(w)
        for c, (h, w) in enumerate(zip(header, widths, strict=True))
    ]
    out = ["  ".join(fmt), line]
    for r in rows:
        out.append(
            "  ".join(
                v.ljust(w) if c < 2 else v.rjust(w)
                for c, (v, w) in enumerate(zip(r, widths, strict=True))
            )
        )
    return "\n".join(out)


def report(result: Propagation, case: ChainCase, confidence: float, seed: int) -> tuple[str, dict]:
    """The printed report of one chain, and the same numbers as a JSON-ready dict."""
    from awareness.uncertainty.propagate import METHOD_LABELS, METHODS

    pct = f"{100 * confidence:g} %"
    header = ["stage", "quantity [unit]"]
    for m in METHODS:
        header += [f"{METHOD_LABELS[m]} mean", "std"]
    header += [f"MC mean {pct} CI", f"MC std {pct} CI"]
    rows, stages = [], []
    for st in result.stages:
        mc = st.monte_carlo
        m_lo, m_hi = mc.mean_interval(confidence)
        s_lo, s_hi = mc.std_interval(confidence, "bootstrap", N_BOOT)
        entry = {"stage": st.name, "description": st.model.description, "components": []}
        for j, (name, unit) in enumerate(
            zip(st.model.output_names, st.model.output_units, strict=True)
        ):
            row = [st.name if j == 0 else "", f"{name} [{unit}]"]
            comp = {"name": name, "unit": unit}
            for method, d in st.by_method().items():
                row += _cells([d.mean[j], d.std[j]])
                comp[method] = {"mean": float(d.mean[j]), "std": float(d.std[j])}
            row += [
                f"[{m_lo[j]:.6g}, {m_hi[j]:.6g}]",
                f"[{s_lo[j]:.4g}, {s_hi[j]:.4g}]",
            ]
            comp["monte_carlo"].update(
                mean_interval=[float(m_lo[j]), float(m_hi[j])],
                std_interval_bootstrap=[float(s_lo[j]), float(s_hi[j])],
            )
            rows.append(row)
            entry["components"].append(comp)
        stages.append(entry)
    q = case.tail
    sign = ">" if q.above else "<"
    tails = {
        m: d.tail_probability(q.threshold, q.component, q.above, confidence)
        for m, d in result.stage(q.stage).by_method().items()
    }
    mc_tail = tails["monte_carlo"]
    tail_text = (
        f"P({result.stage(q.stage).model.output_names[q.component]} {sign} {q.threshold:.6g}): "
        f"{q.text}\n    "
        + ", ".join(
            f"{METHOD_LABELS[m]} {t.probability:.4g}"
            for m, t in tails.items()
            if m != "monte_carlo"
        )
        + f", Monte Carlo {mc_tail.probability:.4g} ({mc_tail.count} of {mc_tail.n}; "
        f"Clopper-Pearson {pct}: [{mc_tail.low:.4g}, {mc_tail.high:.4g}])"
    )
    lines = [
        f"{case.key}: {case.title}",
        *(f"  - {s}" for s in case.sources),
        f"  Monte Carlo: {result.n_samples} samples, seed {seed}; intervals at {pct} (mean: "
        f"Student t; std: percentile bootstrap, {N_BOOT} resamples); unscented: filterpy "
        f"Julier points, kappa = max(3 - n, 0), n = {result.chain.n_inputs}",
        "",
        _table(rows, header),
        "",
        "  " + tail_text,
    ]
    data = {
        "chain": case.key,
        "title": case.title,
        "sources": list(case.sources),
        "inputs": {
            "names": list(result.input.names),
            "units": list(result.input.units),
            "mean": result.input.mean.tolist(),
            "cov": result.input.cov.tolist(),
        },
        "n_samples": result.n_samples,
        "seed": seed,
        "confidence": confidence,
        "stages": stages,
        "tail": {
            "stage": q.stage,
            "threshold": q.threshold,
            "above": q.above,
            "text": q.text,
            **{m: {"probability": t.probability} for m, t in tails.items()},
            "monte_carlo_interval": [mc_tail.low, mc_tail.high],
            "monte_carlo_count": mc_tail.count,
        },
    }
    return "\n".join(lines), data


def main(args: argparse.Namespace) -> int:
    """Run ``awareness propagate`` from parsed ``args``; the exit code."""
    from awareness.uncertainty.chains import build_case, spacecraft_context
    from awareness.uncertainty.propagate import propagate
    from sim.errors import InputError
    from sim.scenario import load_scenario

    try:
        settings = _settings(args)
        scenario = load_scenario(args.scenario) if args.scenario else None
        cases = [build_case(key, scenario, **kw) for key, kw in settings.items()]
    except (ValueError, InputError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    seed = args.seed if args.seed is not None else spacecraft_context(scenario).scenario.run.seed
    out = Path(args.out)
    if not args.no_plots:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            print(f"error: --out {out}: {exc}", file=sys.stderr)
            return 2
    for k, case in enumerate(cases):
        result = propagate(case.chain, case.mean, case.cov, n_samples=args.samples, seed=seed)
        text, data = report(result, case, args.confidence, seed)
        print(("\n" if k else "") + text)
        if args.no_plots:
            continue
        from awareness.uncertainty.plots import plot_case

        png = plot_case(result, case, out / f"propagate_{case.key}.png")
        js = out / f"propagate_{case.key}.json"
        js.write_text(json.dumps(data, indent=1) + "\n")
        print(f"  figure: {png}\n  numbers: {js}")
    return 0


def _standalone(argv: list[str] | None = None) -> int:
    """``python -m awareness.uncertainty.cli CHAIN ...`` until ``awareness propagate`` is wired."""
    parser = argparse.ArgumentParser(prog="awareness propagate")
    add_arguments(parser)
    return main(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(_standalone())
