"""Fit a filter's noise parameters by maximising the innovations' likelihood over seeded runs,
with their confidence and the filter's NIS and NEES before and after.

The objective: for a filter whose model is right, the innovations are independent Gaussians
``N(0, S_k)``, so the log-likelihood of the parameters given the data is the sum of the
innovations' ``log N(nu_k; 0, S_k)`` (the prediction-error decomposition: Schweppe 1965,
"Evaluation of likelihood functions for Gaussian signals", IEEE Trans. Inf. Theory 11(1);
Mehra 1970, "On the identification of variances and adaptive Kalman filtering", IEEE TAC
15(2)), which every update's Innovation carries (``log_likelihood``). It is summed over the
runs' replays (awareness.tuning.replay) and maximised over the log of the parameters
(scipy.optimize: bounded Brent in one parameter, L-BFGS-B in more), within ``decades`` of the
start on either side.

Confidence: the inverse of the Hessian of the negative log-likelihood in ``ln(parameter)``
(central differences at the optimum) is the asymptotic covariance of the estimate (the
Cramer-Rao bound, attained by the maximum-likelihood estimate); ``exp(+/- z se)`` is then a
factor interval. Whether the data hold a parameter at all is read from the likelihood itself,
not from its curvature (which a flat, bumpy likelihood can make look finite): the parameter is
"identified" when the log-likelihood falls by more than ``chi2(1).ppf(0.95) / 2 = 1.92`` at a
tenth and at ten times the fitted value (the others held: the likelihood-ratio interval at
95 % lies within a factor of 10 each way). Else it is reported "not identified", with those
two changes. The gyro's rate random walk in a short run is the case in point: the bias walks
1.3e-8 rad/s in 30 min, its effect on the attitude between two tracker updates a second apart
is 1e-8 rad against the tracker's 2e-4, and it is hidden below the angle random walk until
their Allan deviations cross at ``tau = sqrt(3) sigma_v / sigma_u`` (IEEE Std 952-1997, Annex
C: ``sigma_v / sqrt(tau) = sigma_u sqrt(tau / 3)``), 47 h for the default gyro.

Consistency (:func:`consistency`): the mean NIS of each stream over every accepted update of
the runs, and the mean NEES of each state block over samples ``nees_every_s`` apart, each
against the two-sided chi-square band of the mean (awareness.harness.consistency.anees_band).
The NIS of a consistent filter is white, so its band takes every update. The NEES samples are
correlated in time (the attitude error over tens of seconds, the gyro bias's and the SoC's
over the run), so their band takes the effective number of independent samples,
``n / (1 + 2 sum_k rho_k)`` with ``rho_k`` the samples' lag-k autocorrelation within the runs,
summed while positive (the initial positive sequence of Geyer 1992, "Practical Markov chain
Monte Carlo", Statistical Science 7(4); for an AR(1) sequence of lag-one correlation ``rho``
it is ``n (1 - rho) / (1 + rho)``, Wilks 2011, *Statistical Methods in the Atmospheric
Sciences*, 3rd ed., eq. 5.12), at least one per independent sequence (a run's attitude, a
pack's SoC).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

from awareness.harness.consistency import Band, anees_band
from awareness.tuning.catalog import DEFAULT_PARAMETERS
from awareness.tuning.replay import (
    PARAMETERS,
    RunData,
    nominal_parameters,
    replay,
    resolve_parameters,
    truth_parameters,
)

__all__ = [
    "DEFAULT_PARAMETERS",
    "Consistency",
    "Fit",
    "Tuning",
    "consistency",
    "effective_count",
    "fit",
    "format_tuning",
    "log_likelihood",
    "tune",
]


#: Step [ln] of the central differences of the Hessian (5 %: well above the objective's
#: rounding, 1e-9 of some 1e4, and well inside its curvature's scale).
_HESSIAN_STEP = 0.05
#: Half the 95 % point of chi-square(1): the log-likelihood ratio of a 95 % interval.
_LR_95 = float(stats.chi2.ppf(0.95, 1)) / 2.0
#: A curvature of -log-likelihood in ln(parameter) below this leaves a standard error beyond a
#: factor of 10 at 95 %: that parameter is left out of the Hessian's inversion.
_MIN_CURVATURE = (1.96 / math.log(10.0)) ** 2


@dataclass(frozen=True)
class Fit:
    """A maximum-likelihood fit of ``names`` (the other figures at ``start``'s values):
    ``values`` at the optimum, ``se_ln`` the standard error of each ``ln(value)`` from the
    curvature (inf: none), the total log-likelihood at the start and at the fit, ``ratio`` the
    log-likelihood change from the fit to a tenth and to ten times each value (the others
    held), the number of replays of all the runs, and whether a value ended at its bound."""

    filter: str
    names: tuple[str, ...]
    start: dict[str, float]
    values: dict[str, float]
    se_ln: dict[str, float]
    log_likelihood_start: float
    log_likelihood: float
    ratio: dict[str, tuple[float, float]]
    evaluations: int
    at_bound: dict[str, bool]

    def identified(self, name: str) -> bool:
        """Whether the data hold ``name`` within a factor of 10 each way at 95 % (module
        docstring) and the curvature gives it a standard error."""
        lo, hi = self.ratio[name]
        return max(lo, hi) < -_LR_95 and math.isfinite(self.se_ln[name])

    def factor(self, name: str, probability: float = 0.95) -> float:
        """The factor ``f`` with the value in ``[v / f, v f]`` at ``probability`` (inf: not
        identified)."""
        z = float(stats.norm.ppf(0.5 + probability / 2.0))
        return math.exp(z * self.se_ln[name]) if math.isfinite(self.se_ln[name]) else math.inf


@dataclass(frozen=True)
class Consistency:
    """Mean NIS per stream and mean NEES per state block over the runs, each with its band."""

    nis: dict[str, tuple[float, Band]]
    nees: dict[str, tuple[float, Band]]

    def inside(self) -> dict[str, bool]:
        """Per ``"NIS <stream>"`` and ``"NEES <block>"``: inside its band."""
        out = {f"NIS {k}": b.contains(m) for k, (m, b) in self.nis.items()}
        out.update({f"NEES {k}": b.contains(m) for k, (m, b) in self.nees.items()})
        return out


@dataclass(frozen=True)
class Tuning:
    """:func:`tune`'s result: the truth's and the nominal figures, the start (the nominal with
    the fitted ones mis-set), the fit, and the consistency at the start and after the fit."""

    filter: str
    truth: dict[str, float]
    nominal: dict[str, float]
    fit: Fit
    before: Consistency
    after: Consistency
    runs: int
    duration_s: float


class _Objective:
    """The negative total log-likelihood of ``names`` at ``ln`` values, the others fixed,
    memoised (the optimiser and the Hessian revisit points)."""

    def __init__(self, runs: Sequence[RunData], filter: str, names, fixed, **kw) -> None:
        self.runs, self.filter, self.names, self.fixed, self.kw = runs, filter, names, fixed, kw
        self.cache: dict[tuple[float, ...], float] = {}

    def values(self, x: np.ndarray) -> dict[str, float]:
        return {**self.fixed, **{n: math.exp(v) for n, v in zip(self.names, x, strict=True)}}

    def __call__(self, x) -> float:
        key = tuple(float(v) for v in np.atleast_1d(x))
        if key not in self.cache:
            self.cache[key] = -log_likelihood(self.runs, self.filter, self.values(key), **self.kw)
        return self.cache[key]


def log_likelihood(
    runs: Sequence[RunData],
    filter: str,
    values: Mapping[str, float] | None = None,
    gate_probability: float | None = None,
) -> float:
    """The innovations' total Gaussian log-likelihood over ``runs`` replayed through
    ``filter`` with ``values`` over the nominal figures (awareness.tuning.replay.replay)."""
    _check_runs(runs)
    return float(
        sum(
            replay(run, filter, values, gate_probability=gate_probability).log_likelihood
            for run in runs
        )
    )


def fit(
    runs: Sequence[RunData],
    filter: str,
    names: Sequence[str] | None = None,
    start: Mapping[str, float] | None = None,
    *,
    decades: float = 2.0,
    gate_probability: float | None = None,
) -> Fit:
    """Maximise the log-likelihood over ``names`` (default :data:`DEFAULT_PARAMETERS`) from
    ``start`` (default: the nominal figures; those not fitted stay at it), each within
    ``decades`` of its start (module docstring)."""
    _check_runs(runs)
    names = tuple(DEFAULT_PARAMETERS.get(filter, ()) if names is None else names)
    p0 = resolve_parameters(runs[0], filter, start or {})  # checks the filter and the names
    _check_names(names, p0, filter)
    if not (math.isfinite(decades) and decades > 0.0):
        raise ValueError(f"decades: must be a finite number > 0, got {decades!r}")
    fixed = {k: v for k, v in p0.items() if k not in names}
    f = _Objective(runs, filter, names, fixed, gate_probability=gate_probability)
    x0 = np.log([p0[n] for n in names])
    half = decades * math.log(10.0)
    bounds = [(x - half, x + half) for x in x0]
    x = _minimise(f, x0, bounds)
    se = _standard_errors(f, x)
    values = f.values(x)
    ratio = {}
    for i, n in enumerate(names):
        lo, hi = x.copy(), x.copy()
        lo[i] -= math.log(10.0)
        hi[i] += math.log(10.0)
        ratio[n] = (f(x) - f(lo), f(x) - f(hi))  # log-likelihood changes (<= 0 at a maximum)
    return Fit(
        filter=filter,
        names=names,
        start={n: p0[n] for n in names},
        values={n: values[n] for n in names},
        se_ln=dict(zip(names, se, strict=True)),
        log_likelihood_start=-f(x0),
        log_likelihood=-f(x),
        ratio=ratio,
        evaluations=len(f.cache),
        at_bound={
            n: bool(min(abs(x[i] - lo), abs(x[i] - hi)) < 1e-2)
            for i, (n, (lo, hi)) in enumerate(zip(names, bounds, strict=True))
        },
    )


def _minimise(f: _Objective, x0: np.ndarray, bounds: list[tuple[float, float]]) -> np.ndarray:
    """The minimum of ``f`` within ``bounds``: bounded Brent in one dimension (to 1e-3 in
    ln), L-BFGS-B with forward differences of 1e-3 in ln otherwise."""
    if x0.size == 1:
        r = optimize.minimize_scalar(
            lambda v: f([v]), bounds=bounds[0], method="bounded", options={"xatol": 1e-3}
        )
        return np.array([r.x])
    r = optimize.minimize(
        f, x0, method="L-BFGS-B", bounds=bounds, options={"eps": 1e-3, "maxiter": 100}
    )
    return np.asarray(r.x, dtype=float)


def _standard_errors(f: _Objective, x: np.ndarray) -> np.ndarray:
    """Standard errors of ``x`` (ln) from the inverse Hessian of ``f`` by central differences;
    a parameter of too little curvature (not identified) gets inf and is left out of the
    inversion of the others' block."""
    H = _hessian(f, x, _HESSIAN_STEP)
    se = np.full(x.size, math.inf)
    keep = np.flatnonzero(np.diag(H) > _MIN_CURVATURE)
    while keep.size:
        block = H[np.ix_(keep, keep)]
        try:
            np.linalg.cholesky(block)
        except np.linalg.LinAlgError:
            keep = keep[np.argsort(np.diag(H)[keep])[1:]]  # drop the flattest and retry
            continue
        se[keep] = np.sqrt(np.diag(np.linalg.inv(block)))
        break
    return se


def _hessian(f: _Objective, x: np.ndarray, h: float) -> np.ndarray:
    """Central-difference Hessian of ``f`` at ``x`` with step ``h`` in every coordinate."""
    n = x.size
    H = np.empty((n, n))
    f0 = f(x)

    def at(*steps: tuple[int, float]) -> float:
        y = x.copy()
        for i, s in steps:
            y[i] += s
        return f(y)

    for i in range(n):
        H[i, i] = (at((i, h)) - 2.0 * f0 + at((i, -h))) / (h * h)
        for j in range(i):
            H[i, j] = H[j, i] = (
                at((i, h), (j, h))
                - at((i, h), (j, -h))
                - at((i, -h), (j, h))
                + at((i, -h), (j, -h))
            ) / (4.0 * h * h)
    return H


def consistency(
    runs: Sequence[RunData],
    filter: str,
    values: Mapping[str, float] | None = None,
    *,
    nees_every_s: float = 30.0,
    skip_s: float = 300.0,
    probability: float = 0.95,
    gate_probability: float | None = None,
) -> Consistency:
    """Mean NIS per stream and mean NEES per state block over the replays of ``runs`` with
    ``values`` (module docstring), NEES sampled every ``nees_every_s`` after ``skip_s``."""
    _check_runs(runs)
    reps = [
        replay(
            run,
            filter,
            values,
            gate_probability=gate_probability,
            nees_every_s=nees_every_s,
            skip_s=skip_s,
        )
        for run in runs
    ]
    return Consistency(
        nis=_pooled(
            [{k: (v,) for k, v in r.nis.items()} for r in reps], reps[0].nis_dof, False, probability
        ),
        nees=_pooled([r.nees_sequences for r in reps], reps[0].nees_dof, True, probability),
    )


def _pooled(
    parts: list[dict[str, tuple[np.ndarray, ...]]],
    dof: dict[str, int],
    correlated: bool,
    probability: float,
) -> dict[str, tuple[float, Band]]:
    """Per key: the mean of every sequence of every part (run), with the band of their count,
    or with ``correlated`` of their effective count (:func:`effective_count`)."""
    out = {}
    for key, d in dof.items():
        seqs = [s for p in parts for s in p.get(key, ()) if s.size]
        if seqs:
            v = np.concatenate(seqs)
            n = effective_count(seqs) if correlated else v.size
            out[key] = (float(v.mean()), anees_band(n, d, probability))
    return out


def effective_count(sequences: Sequence[np.ndarray]) -> int:
    """The effective number of independent values for the mean of time-ordered ``sequences``
    (one per independent error: a run's attitude, a pack's SoC): ``n / (1 + 2 sum_k rho_k)``,
    ``rho_k`` the lag-k autocorrelation about the pooled mean within the sequences, summed
    while positive (Geyer's initial positive sequence; module docstring); at least one per
    sequence and at most ``n``."""
    v = np.concatenate(sequences)
    n, m = v.size, float(v.mean())
    var = float(np.sum((v - m) ** 2))
    if not var > 0.0:
        return n
    tau = 1.0
    for k in range(1, max(len(s) for s in sequences)):
        rho = sum(float(np.sum((s[k:] - m) * (s[:-k] - m))) for s in sequences if s.size > k) / var
        if rho <= 0.0:
            break
        tau += 2.0 * rho
    return int(min(n, max(len(sequences), round(n / tau))))


def tune(
    runs: Sequence[RunData],
    filter: str,
    names: Sequence[str] | None = None,
    mis_set: float = 10.0,
    *,
    mis_set_names: Sequence[str] | None = None,
    decades: float = 2.0,
    nees_every_s: float = 30.0,
    skip_s: float = 300.0,
    probability: float = 0.95,
) -> Tuning:
    """Start the fitted figures ``names`` (default :data:`DEFAULT_PARAMETERS`) at ``mis_set``
    times their nominal values (only those of ``mis_set_names``, when given; the others at
    theirs), fit them (:func:`fit`) and measure the consistency before and after
    (:func:`consistency`, bands at ``probability``)."""
    _check_runs(runs)
    try:
        factor = float(mis_set)
    except (TypeError, ValueError):
        raise ValueError(f"mis_set: must be a finite number > 0, got {mis_set!r}") from None
    if not (math.isfinite(factor) and factor > 0.0):
        raise ValueError(f"mis_set: must be a finite number > 0, got {mis_set!r}")
    run = runs[0]
    nominal = nominal_parameters(run.design, run.estimation, filter)
    names = tuple(DEFAULT_PARAMETERS[filter] if names is None else names)
    _check_names(names, nominal, filter)
    wrong = names if mis_set_names is None else tuple(mis_set_names)
    for n in wrong:
        if n not in names:
            raise ValueError(f"mis_set_names: {n!r} is not one of the fitted {list(names)}")
    start = {n: nominal[n] * (factor if n in wrong else 1.0) for n in names}
    result = fit(runs, filter, names, start, decades=decades)
    kw = {"nees_every_s": nees_every_s, "skip_s": skip_s, "probability": probability}
    return Tuning(
        filter=filter,
        truth=truth_parameters(run.design, run.estimation, filter),
        nominal=nominal,
        fit=result,
        before=consistency(runs, filter, start, **kw),
        after=consistency(runs, filter, result.values, **kw),
        runs=len(runs),
        duration_s=run.duration_s,
    )


def _check_names(names: tuple[str, ...], known: Mapping[str, float], filter: str) -> None:
    """At least one name, each once, each one of ``filter``'s parameters (ValueError)."""
    if not names:
        raise ValueError("names: at least one parameter to fit")
    for n in names:
        if n not in known:
            raise ValueError(
                f"parameter {n!r}: not one of the {filter} filter's; one of {sorted(known)}"
            )
    if len(set(names)) != len(names):
        raise ValueError(f"names: each parameter once, got {list(names)}")


def _check_runs(runs: Sequence[RunData]) -> None:
    if not runs:
        raise ValueError("runs: at least one recorded run is needed (replay.record_runs)")


def format_tuning(t: Tuning) -> str:
    """The fitted values against the truth with their 95 % factor, and NIS and NEES before and
    after against their bands, as text."""
    f = t.fit
    lines = [
        f"{t.filter} filter: {t.runs} run(s) of {t.duration_s:g} s; {f.evaluations} replays; "
        f"log-likelihood {f.log_likelihood_start:.1f} at the start, {f.log_likelihood:.1f} fitted",
        "",
        f"{'parameter':<22} {'truth':>10} {'start':>10} {'fitted':>10} {'fit/truth':>9}  95 %",
    ]
    for n in f.names:
        truth, v = t.truth[n], f.values[n]
        known = math.isfinite(truth) and truth > 0.0
        ratio = f"{v / truth:9.3f}" if known else f"{'-':>9}"
        if f.identified(n):
            conf = f"x/ {f.factor(n):.3f}"
        else:
            lo, hi = f.ratio[n]
            conf = f"not identified (log-lik. {lo:+.2f} at /10, {hi:+.2f} at x10)"
        if f.at_bound[n]:
            conf += " (at its bound)"
        shown = f"{truth:10.4g}" if math.isfinite(truth) else f"{'-':>10}"
        lines.append(f"{n:<22} {shown} {f.start[n]:10.4g} {v:10.4g} {ratio}  {conf}")
    rows = list(_consistency_rows(t.before, t.after))
    pct = f"{100.0 * rows[0][2][1].probability:g} %" if rows else ""
    lines += [
        "",
        f"{'consistency (mean)':<26} {'before':>14} {'after':>14}  {pct} band after (count; "
        "NEES: effective)",
    ]
    for label, (mb, bb), (ma, ba) in rows:
        lines.append(
            f"{label:<26} {mb:9.4g} {_side(mb, bb):>4} {ma:9.4g} {_side(ma, ba):>4}  "
            f"[{ba.lo:.4g}, {ba.hi:.4g}] ({ba.count})"
        )
    lines += ["", *(f"{n}: {PARAMETERS[n].doc}" for n in f.names)]
    return "\n".join(lines)


def _side(mean: float, band: Band) -> str:
    """Where ``mean`` lies: "in" the band, or "low" or "high" of it."""
    return "in" if band.contains(mean) else ("low" if mean < band.lo else "high")


def _consistency_rows(before: Consistency, after: Consistency):
    """``(label, before's (mean, band), after's)`` of every NIS stream and NEES block."""
    for kind, b, a in (("NIS", before.nis, after.nis), ("NEES", before.nees, after.nees)):
        for key in b:
            if key in a:
                yield f"{kind} {key} (dof {b[key][1].dof})", b[key], a[key]
