"""Figures of an uncertainty propagation: the Monte Carlo histogram of a stage's output with the
linearised and unscented Gaussians drawn over it (issue 20, item 3).

:func:`figure_case` builds one figure per chain: the last stage's output on the right and, on
the left, the intermediate stage where the methods part ways (``ChainCase.detail_stage``): a
histogram for a scalar, a scatter with the 1- and 3-sigma ellipses of each Gaussian for a
two-component stage (the B-plane). Built without pyplot (matplotlib's object API, as
awareness.harness.plots), so importing this module never changes a notebook's backend.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from scipy import stats

from awareness.uncertainty.chains import ChainCase
from awareness.uncertainty.propagate import METHOD_LABELS, Propagation, StageResult

__all__ = ["figure_case", "plot_case"]

#: One colour and line style per method, the same in every panel.
_STYLE = {
    "monte_carlo": {"color": "0.55"},
    "linear": {"color": "tab:red", "ls": "--", "lw": 2.0},
    "unscented": {"color": "tab:blue", "ls": "-", "lw": 2.0},
}


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def _label(name: str, unit: str) -> str:
    shown = name.replace("_", " ")
    return shown if unit == "1" else f"{shown} [{unit}]"


def _point_panel(ax: Axes, st: StageResult, j: int) -> None:
    """A stage whose output does not vary: its value as text (a histogram of one value, or a
    Gaussian of zero width, shows nothing)."""
    mc = st.monte_carlo
    name, unit = st.model.output_names[j], st.model.output_units[j]
    y = mc.samples[:, j]
    spread = float(np.ptp(y))
    lines = [
        f"{_label(name, unit)}: the output does not vary.",
        "",
        f"Monte Carlo: all {mc.n} samples = {float(y.mean()):.7g} {unit}",
        f"(spread {spread:.2g} {unit}: rounding)" if spread else "(no spread at all)",
    ]
    for k in ("linear", "unscented"):
        d = st.by_method().get(k)
        if d is not None:
            lines.append(
                f"{METHOD_LABELS[k]}: {float(d.mean[j]):.7g} {unit}, std {float(d.std[j]):.2g}"
            )
    ax.text(0.5, 0.5, "\n".join(lines), transform=ax.transAxes, ha="center", va="center")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(textwrap.fill(st.model.description, 70), fontsize=10)


def _scalar_panel(ax: Axes, st: StageResult, j: int = 0) -> None:
    """Histogram of the Monte Carlo samples, the two Gaussians over it (a vertical line for a
    Gaussian narrower than a thousandth of the panel: a point)."""
    mc = st.monte_carlo
    unit = st.model.output_units[j]
    y = mc.samples[:, j]
    if not float(np.ptp(y)) > 1e-9 * max(abs(float(y.mean())), 1e-300):
        _point_panel(ax, st, j)
        return
    lo, hi = np.quantile(y, [0.0005, 0.9995])
    gauss = {k: st.by_method()[k] for k in ("unscented", "linear") if k in st.by_method()}
    centres = [float(d.mean[j]) for d in gauss.values()] + [float(lo), float(hi)]
    span = max(max(centres) - min(centres), float(mc.std[j]))
    left, right = min(centres) - 0.05 * span, max(centres) + 0.05 * span
    ax.hist(
        y[(y >= left) & (y <= right)],
        bins=80,
        range=(left, right),
        density=True,
        color="0.8",
        edgecolor="0.6",
        lw=0.3,
        label=f"{METHOD_LABELS['monte_carlo']} (n = {mc.n}): mean {_fmt(mc.mean[j])}, "
        f"std {_fmt(mc.std[j])}",
    )
    x = np.linspace(left, right, 800)
    for k, d in gauss.items():  # unscented first: the dashed linearised line stays visible
        mu, s = float(d.mean[j]), float(d.std[j])
        text = f"{METHOD_LABELS[k]} Gaussian: mean {_fmt(mu)}, std {_fmt(s)}"
        if s < 1e-3 * (right - left):
            ax.axvline(mu, **_STYLE[k], label=text + " (a point at this scale)")
        else:
            ax.plot(x, stats.norm.pdf(x, mu, s), **_STYLE[k], label=text)
    ax.set_ylim(0.0, ax.get_ylim()[1] * 1.3)  # room for the legend
    ax.set_xlim(left, right)
    ax.ticklabel_format(axis="x", useOffset=False)
    ax.set_xlabel(_label(st.model.output_names[j], unit))
    ax.set_ylabel(f"probability density [1/{unit}]" if unit != "1" else "probability density")
    ax.set_title(textwrap.fill(st.model.description, 70), fontsize=10)
    ax.legend(loc="upper right", fontsize=8, framealpha=0.9)


def _ellipse(mean: np.ndarray, cov: np.ndarray, k: float) -> np.ndarray:
    """Points (m, 2) of the k-sigma ellipse of a 2-D Gaussian."""
    lam, V = np.linalg.eigh(cov)
    a = np.linspace(0.0, 2.0 * math.pi, 200)
    circle = np.stack([np.cos(a), np.sin(a)], axis=1) * (k * np.sqrt(np.clip(lam, 0.0, None)))
    return mean + circle @ V.T


def _plane_panel(ax: Axes, st: StageResult) -> None:
    mc = st.monte_carlo
    y = mc.samples[:, :2]
    show = y[:: max(1, y.shape[0] // 3000)]
    ax.scatter(
        show[:, 0],
        show[:, 1],
        s=3,
        color="0.55",
        alpha=0.5,
        label=f"{METHOD_LABELS['monte_carlo']} ({show.shape[0]} of {mc.n} samples)",
    )
    for k in ("unscented", "linear"):  # the dashed linearised ellipses drawn on top
        d = st.by_method().get(k)
        if d is None:
            continue
        for sig, extra in ((1.0, {}), (3.0, {"alpha": 0.6})):
            e = _ellipse(d.mean[:2], d.cov[:2, :2], sig)
            label = f"{METHOD_LABELS[k]} Gaussian, 1 and 3 sigma" if sig == 1.0 else None
            ax.plot(e[:, 0], e[:, 1], **{**_STYLE[k], **extra}, label=label)
    ax.set_aspect("equal", adjustable="datalim")
    names, units = st.model.output_names, st.model.output_units
    ax.set_xlabel(_label(names[0], units[0]))
    ax.set_ylabel(_label(names[1], units[1]))
    ax.set_title(textwrap.fill(st.model.description, 60), fontsize=10)
    ax.legend(loc="upper right", fontsize=8, framealpha=0.9)


def _panel(ax: Axes, st: StageResult) -> None:
    if st.monte_carlo is None:
        raise ValueError(f"stage {st.name!r}: the figure needs the Monte Carlo samples")
    if st.model.n_outputs == 2:
        _plane_panel(ax, st)
    else:
        _scalar_panel(ax, st, 0)


def figure_case(result: Propagation, case: ChainCase) -> Figure:
    """The chain's figure (module docstring): the detail stage (if any) and the last stage."""
    stages = [result.stage(case.detail_stage)] if case.detail_stage else []
    stages.append(result.final)
    fig = Figure(figsize=(6.4 * len(stages), 5.6), layout="constrained")
    axes = fig.subplots(1, len(stages), squeeze=False)[0]
    for ax, st in zip(axes, stages, strict=True):
        _panel(ax, st)
    title = [case.title, textwrap.fill(case.summary, 150)]
    if case.note:
        title.append(textwrap.fill(case.note, 150))
    fig.suptitle("\n".join(title), fontsize=11)
    return fig


def plot_case(result: Propagation, case: ChainCase, path: str | Path) -> Path:
    """Draw :func:`figure_case` into ``path`` (PNG) and return it."""
    out = Path(path)
    figure_case(result, case).savefig(out, dpi=110)
    return out
