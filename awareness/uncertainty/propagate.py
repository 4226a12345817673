"""Uncertainty propagation through a model or a chain of models, by three methods side by side.

DESIGN.md, "What it is for" (3): push a state covariance through a chain of subsystem models by
linearisation, the unscented transform and Monte Carlo, and compare the three. The paper's
Example ex:navigation-uncertainty is the motivation: the attitude estimate's uncertainty,
pushed through the antenna's pointing loss into the link, the array output into the battery, or
the orbit knowledge into the miss at the small body.

Models and chains
-----------------
A :class:`Model` is one named stage: a function batched over a leading axis, ``(n, d) -> (n,
m)``, with the names and units of its inputs and outputs and, optionally, its analytic Jacobian
``(d,) -> (m, d)``. A :class:`Chain` composes models whose names and units match end to end;
every method reports the distribution of *each* stage's output, not only the last.

The three methods (:data:`METHODS`)
-----------------------------------
* ``"linear"``: first order about the mean, stage by stage: the mean goes through the model,
  the covariance through its Jacobian at that point, ``P_k+1 = J_k P_k J_k^T`` (so the chain's
  Jacobian is the product of the stages'). A stage's analytic Jacobian is used when it has one,
  else central differences (:func:`numerical_jacobian`) with a step of ``1e-3`` of the stage
  input's own standard deviation in each component (the scale the linearisation is asked to
  hold over, and far above the rounding of heliocentric positions; ``cbrt(eps) max(|x|, 1)``
  where a component has no spread).
* ``"unscented"``: the sigma points of the *input* are pushed through the whole chain (never
  re-drawn between stages, so the stages' correlations are kept) and each stage's mean and
  covariance are the weighted sums of filterpy's ``unscented_transform``. Default points:
  filterpy's ``JulierSigmaPoints(n, kappa=max(3 - n, 0))``, Julier & Uhlmann 1997 ("A New
  Extension of the Kalman Filter to Nonlinear Systems", SPIE 3068): ``kappa = 3 - n`` puts the
  points at ``+/- sqrt(3)`` standard deviations along each principal axis, where the fourth
  moment along each axis is the Gaussian's (``3 sigma^4``), so the mean of any quadratic and
  the variance of a quadratic along one axis are exact. For ``n > 3`` that kappa is negative, the
  centre weight too, and the covariance of a nonlinear output can come out indefinite; ``kappa
  = 0`` is used there (Julier & Uhlmann 2004, Proc. IEEE 92(3), sec. V). The scaled points of
  van der Merwe (``alpha = 1e-3``, ``beta = 2``) are not the default: at so small an ``alpha``
  they probe the model within ``1e-3`` sigma of the mean, a second-order Taylor estimate that
  diverges on a model with a kink at the mean (a miss distance ``|B|`` at zero miss, an
  off-boresight angle on boresight), which two of the paper's chains have. Any filterpy
  sigma-point object may be passed instead (``points=``). The covariance square root is the
  eigen-decomposition's (:func:`psd_sqrt`): it takes the positive *semi*-definite covariances
  that filterpy's Cholesky refuses (an error about one axis only), and puts the points on the
  principal axes whatever the order of the components.
* ``"monte_carlo"``: ``n`` samples drawn from ``numpy.random.default_rng`` of a child of the
  caller's ``SeedSequence`` (or a sample set given directly) pushed through the chain in one
  batched call per stage. Its :class:`Distribution` carries the samples and gives confidence
  intervals: the mean by Student's t, each component's variance by chi-square (exact for a
  Gaussian output) or by a percentile bootstrap (any output: the kurtosis of a skewed output
  makes the chi-square interval too narrow), the tail probability ``P(y > threshold)`` by
  Clopper-Pearson (the beta quantiles scipy.stats.binomtest's exact interval solves for).

Inputs are checked before anything is evaluated: a mean or covariance of the wrong shape, not
finite, a covariance not symmetric or not positive semi-definite, fewer than two samples; each
error (ValueError) names the argument.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import JulierSigmaPoints, unscented_transform
from scipy import stats

__all__ = [
    "METHODS",
    "Chain",
    "Distribution",
    "Model",
    "Propagation",
    "StageResult",
    "TailProbability",
    "check_gaussian",
    "check_samples",
    "clopper_pearson",
    "default_sigma_points",
    "linearised",
    "monte_carlo",
    "numerical_jacobian",
    "propagate",
    "psd_sqrt",
    "seed_sequence",
    "unscented",
]

#: The three ways of pushing a distribution through (module docstring), in reporting order.
METHODS: tuple[str, ...] = ("linear", "unscented", "monte_carlo")

#: Human names of the methods (tables, legends).
METHOD_LABELS: dict[str, str] = {
    "linear": "linearised",
    "unscented": "unscented",
    "monte_carlo": "Monte Carlo",
}

#: Relative tolerances of the covariance checks: asymmetry against the largest entry, and the
#: most negative eigenvalue allowed (rounding of a PSD matrix) against the largest eigenvalue.
_SYM_RTOL = 1e-9
_PSD_RTOL = 1e-10

#: Central-difference step as a fraction of the input's standard deviation (module docstring).
_STEP_FRACTION_OF_SIGMA = 1e-3
_CBRT_EPS = float(np.finfo(float).eps) ** (1.0 / 3.0)

BatchFunction = Callable[[np.ndarray], np.ndarray]
JacobianFunction = Callable[[np.ndarray], np.ndarray]


# --------------------------------------------------------------------------------------------
# Input checks (each error names the argument)
# --------------------------------------------------------------------------------------------


def _names(name: str, values: Sequence[str]) -> tuple[str, ...]:
    if isinstance(values, str):
        raise ValueError(f"{name} must be a sequence of strings, got the string {values!r}")
    out = tuple(values)
    if not out or not all(isinstance(v, str) and v for v in out):
        raise ValueError(f"{name} must be a non-empty sequence of non-empty strings, got {out!r}")
    return out


def _finite_array(name: str, value, ndim: int) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of real numbers, got {value!r}") from None
    if a.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be finite: {a[where]} at index {where}")
    return a


def check_gaussian(mean, cov, n_inputs: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(mean, cov)`` as float arrays ``(d,)`` and ``(d, d)``, checked: finite, ``cov`` square,
    of the mean's size (and ``n_inputs`` when given), symmetric and positive semi-definite (to
    rounding; returned symmetrised). ValueError names ``mean`` or ``cov``."""
    m = _finite_array("mean", mean, 1)
    if m.size == 0:
        raise ValueError("mean must have at least one component")
    if n_inputs is not None and m.size != n_inputs:
        raise ValueError(f"mean must have {n_inputs} components (the model's inputs), got {m.size}")
    P = _finite_array("cov", cov, 2)
    if P.shape[0] != P.shape[1]:
        raise ValueError(f"cov must be square, got shape {P.shape}")
    if P.shape[0] != m.size:
        raise ValueError(f"cov must be {m.size}x{m.size} (the mean's size), got {P.shape}")
    scale = float(np.abs(P).max())
    if float(np.abs(P - P.T).max()) > _SYM_RTOL * scale:
        raise ValueError(
            f"cov must be symmetric, got an asymmetry of {float(np.abs(P - P.T).max()):.3g}"
        )
    P = 0.5 * (P + P.T)
    eig = np.linalg.eigvalsh(P)
    if eig[0] < -_PSD_RTOL * max(float(np.abs(eig).max()), 0.0):
        raise ValueError(f"cov must be positive semi-definite, got an eigenvalue of {eig[0]:.6g}")
    return m, P


def check_samples(samples, n_inputs: int | None = None) -> np.ndarray:
    """A sample set ``(n, d)`` as a float array, checked: finite, at least two rows, ``d`` equal
    to ``n_inputs`` when given. ValueError names ``samples``."""
    x = _finite_array("samples", samples, 2)
    if x.shape[0] < 2:
        raise ValueError(f"samples must hold at least 2 rows, got {x.shape[0]}")
    if n_inputs is not None and x.shape[1] != n_inputs:
        raise ValueError(
            f"samples must have {n_inputs} columns (the model's inputs), got {x.shape[1]}"
        )
    return x


def _sample_count(n_samples) -> int:
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)):
        raise ValueError(f"n_samples must be an int >= 2, got {n_samples!r}")
    if n_samples < 2:
        raise ValueError(f"n_samples must be an int >= 2, got {n_samples}")
    return int(n_samples)


def _confidence(confidence) -> float:
    c = float(confidence)
    if not 0.0 < c < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return c


def seed_sequence(seed) -> np.random.SeedSequence:
    """The caller's seed as a ``numpy.random.SeedSequence``: an int >= 0, a SeedSequence (used as
    is), or None (fresh entropy; its ``entropy`` is kept in the result, so the draw can be
    repeated)."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if seed is None:
        return np.random.SeedSequence()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, a numpy SeedSequence or None, got {seed!r}")
    return np.random.SeedSequence(int(seed))


def psd_sqrt(P: np.ndarray) -> np.ndarray:
    """``S`` with ``S^T S = P`` for a symmetric positive semi-definite ``P``: the rows are the
    principal axes scaled by their standard deviations, ``sqrt(l_i) v_i^T`` (eigen-decomposition;
    eigenvalues below zero by rounding are taken as zero). filterpy's ``sqrt_method`` contract
    (rows are the sigma-point offsets), and the map ``x = mean + z S`` of standard normal rows
    ``z`` for Monte Carlo."""
    lam, V = np.linalg.eigh(0.5 * (P + P.T))
    return np.sqrt(np.clip(lam, 0.0, None))[:, None] * V.T


def default_sigma_points(n: int) -> JulierSigmaPoints:
    """filterpy's Julier sigma points for ``n`` inputs, ``kappa = max(3 - n, 0)``, with the
    eigen-decomposition square root (module docstring)."""
    return JulierSigmaPoints(n, kappa=float(max(3 - n, 0)), sqrt_method=psd_sqrt)


# --------------------------------------------------------------------------------------------
# Models and chains
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Model:
    """One stage: ``func`` maps rows ``(n, d) -> (n, m)`` (batched over the leading axis).

    ``input_names``/``input_units`` (length d) and ``output_names``/``output_units`` (length m)
    say what the columns are (units as text: ``"rad"``, ``"dB-Hz"``, ``"bit/s"``, ``"1"`` for a
    pure number). ``jacobian``: the analytic Jacobian at one point, ``(d,) -> (m, d)``, or None
    (central differences). ``description``: one line for tables and figures.
    """

    name: str
    func: BatchFunction
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    jacobian: JacobianFunction | None = None
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        if not callable(self.func):
            raise ValueError(f"model {self.name!r}: func must be callable")
        if self.jacobian is not None and not callable(self.jacobian):
            raise ValueError(f"model {self.name!r}: jacobian must be callable or None")
        for kind in ("input", "output"):
            names = _names(f"model {self.name!r}: {kind}_names", getattr(self, f"{kind}_names"))
            units = _names(f"model {self.name!r}: {kind}_units", getattr(self, f"{kind}_units"))
            if len(units) != len(names):
                raise ValueError(
                    f"model {self.name!r}: {kind}_units must have one unit per name "
                    f"({len(names)}), got {len(units)}"
                )
            object.__setattr__(self, f"{kind}_names", names)
            object.__setattr__(self, f"{kind}_units", units)

    @property
    def n_inputs(self) -> int:
        return len(self.input_names)

    @property
    def n_outputs(self) -> int:
        return len(self.output_names)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``func`` on rows ``x`` (n, d) (or one point (d,)), its result checked: shape (n, m),
        finite. ValueError names the model and the first offending input row."""
        a = np.asarray(x, dtype=float)
        single = a.ndim == 1
        a = np.atleast_2d(a)
        if a.ndim != 2 or a.shape[1] != self.n_inputs:
            raise ValueError(
                f"model {self.name!r} takes rows of {self.n_inputs} inputs "
                f"{self.input_names}, got shape {np.shape(x)}"
            )
        y = np.asarray(self.func(a), dtype=float)
        if y.ndim == 1 and self.n_outputs == 1:
            y = y[:, None]
        if y.shape != (a.shape[0], self.n_outputs):
            raise ValueError(
                f"model {self.name!r} must return shape {(a.shape[0], self.n_outputs)}, "
                f"got {y.shape}"
            )
        bad = ~np.all(np.isfinite(y), axis=1)
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"model {self.name!r} gave a non-finite output for {int(bad.sum())} of "
                f"{a.shape[0]} input rows (first: input {a[j].tolist()} -> {y[j].tolist()})"
            )
        return y[0] if single else y

    def jacobian_at(self, x: np.ndarray, step: np.ndarray | None = None) -> np.ndarray:
        """``(m, d)`` Jacobian at one point: the analytic one when the model has it, else
        :func:`numerical_jacobian` with ``step``."""
        x = np.asarray(x, dtype=float)
        if self.jacobian is None:
            return numerical_jacobian(self, x, step)
        J = np.atleast_2d(np.asarray(self.jacobian(x), dtype=float))
        if J.shape != (self.n_outputs, self.n_inputs):
            raise ValueError(
                f"model {self.name!r}: jacobian must return shape "
                f"{(self.n_outputs, self.n_inputs)}, got {J.shape}"
            )
        if not np.all(np.isfinite(J)):
            raise ValueError(f"model {self.name!r}: jacobian is not finite at {x.tolist()}")
        return J


def numerical_jacobian(
    model: Model | BatchFunction, x: np.ndarray, step: np.ndarray | float | None = None
) -> np.ndarray:
    """Central-difference Jacobian ``(m, d)`` of a batched ``model`` at the point ``x`` (d,).

    ``step``: per-component step (scalar or (d,)); default ``cbrt(eps) max(|x_j|, 1)``
    (truncation and rounding errors balanced for a function of unit scale). The ``2 d`` points
    ``x +/- h_j e_j`` go through the model in one batched call.
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    d = x.size
    h = (
        _CBRT_EPS * np.maximum(np.abs(x), 1.0)
        if step is None
        else np.broadcast_to(np.asarray(step, dtype=float), (d,)).copy()
    )
    if not np.all(np.isfinite(h) & (h > 0.0)):
        raise ValueError(f"step must be finite and > 0, got {h.tolist()}")
    E = np.diag(h)
    y = np.asarray(model(np.vstack([x + E, x - E])), dtype=float)
    y = y.reshape(2 * d, -1)
    return ((y[:d] - y[d:]) / (2.0 * h[:, None])).T


class Chain:
    """Models in sequence; each stage's inputs must be the previous stage's outputs (names and
    units equal), so that a wrong wiring is refused when the chain is built. ``stages`` may hold
    models and chains (flattened)."""

    def __init__(self, stages: Sequence[Model | Chain], name: str = "", description: str = ""):
        flat: list[Model] = []
        for k, s in enumerate(stages):
            if isinstance(s, Chain):
                flat.extend(s.stages)
            elif isinstance(s, Model):
                flat.append(s)
            else:
                raise ValueError(f"stages[{k}] must be a Model or a Chain, got {type(s).__name__}")
        if not flat:
            raise ValueError("stages must hold at least one model")
        for a, b in itertools.pairwise(flat):
            if a.output_names != b.input_names or a.output_units != b.input_units:
                raise ValueError(
                    f"stage {b.name!r} takes {_labelled(b.input_names, b.input_units)} but "
                    f"stage {a.name!r} gives {_labelled(a.output_names, a.output_units)}"
                )
        names = [m.name for m in flat]
        if len(set(names)) != len(names):
            raise ValueError(f"stage names must be distinct, got {names}")
        self.stages: tuple[Model, ...] = tuple(flat)
        self.name = name or " -> ".join(names)
        self.description = description

    @property
    def input_names(self) -> tuple[str, ...]:
        return self.stages[0].input_names

    @property
    def input_units(self) -> tuple[str, ...]:
        return self.stages[0].input_units

    @property
    def n_inputs(self) -> int:
        return self.stages[0].n_inputs

    def stage_outputs(self, x: np.ndarray) -> list[np.ndarray]:
        """Every stage's output rows for input rows ``x`` (n, d)."""
        out, y = [], np.atleast_2d(np.asarray(x, dtype=float))
        for m in self.stages:
            y = m(y)
            out.append(y)
        return out

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The last stage's output rows."""
        return self.stage_outputs(x)[-1]


def _labelled(names: Sequence[str], units: Sequence[str]) -> str:
    return "(" + ", ".join(f"{n} [{u}]" for n, u in zip(names, units, strict=True)) + ")"


def _as_chain(model: Model | Chain) -> Chain:
    if isinstance(model, Chain):
        return model
    if isinstance(model, Model):
        return Chain([model])
    raise ValueError(f"model must be a Model or a Chain, got {type(model).__name__}")


# --------------------------------------------------------------------------------------------
# Output distributions
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TailProbability:
    """``P(y > threshold)`` (``above``) or ``P(y < threshold)`` of one component.

    Monte Carlo: ``probability = count / n`` with its Clopper-Pearson interval ``[low, high]`` at
    ``confidence``; a Gaussian (linearised, unscented): the normal tail, ``low = high =
    probability``, ``count = n = 0``.
    """

    threshold: float
    above: bool
    probability: float
    low: float
    high: float
    count: int
    n: int
    confidence: float


@dataclass(frozen=True, eq=False)
class Distribution:
    """One stage's output distribution by one method.

    ``method``: one of :data:`METHODS` (or ``"input"``); ``names``, ``units`` of the
    components; ``mean`` (m,), ``cov`` (m, m); ``samples`` (n, m) for Monte Carlo (None for the
    Gaussian summaries of the other two); ``bootstrap_seed`` the SeedSequence of its bootstrap
    intervals (Monte Carlo). Read-only arrays.
    """

    method: str
    names: tuple[str, ...]
    units: tuple[str, ...]
    mean: np.ndarray
    cov: np.ndarray
    samples: np.ndarray | None = None
    bootstrap_seed: np.random.SeedSequence | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        for name in ("mean", "cov", "samples"):
            a = getattr(self, name)
            if a is not None:
                a = np.array(a, dtype=float)
                a.setflags(write=False)
                object.__setattr__(self, name, a)

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of each component (sample std, ddof = 1, for Monte Carlo)."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    @property
    def n(self) -> int:
        """Number of samples (0 for a Gaussian summary)."""
        return 0 if self.samples is None else int(self.samples.shape[0])

    def index(self, component: int | str) -> int:
        """Column of ``component`` (an index or a name)."""
        if isinstance(component, str):
            if component not in self.names:
                raise ValueError(f"component must be one of {self.names}, got {component!r}")
            return self.names.index(component)
        j = int(component)
        if not 0 <= j < len(self.names):
            raise ValueError(f"component must be in [0, {len(self.names)}), got {component!r}")
        return j

    def _need_samples(self, what: str) -> np.ndarray:
        if self.samples is None:
            raise ValueError(
                f"{what} are Monte Carlo results; the {self.method!r} distribution has no samples"
            )
        return self.samples

    def mean_interval(self, confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Student-t interval of each component's mean: ``mean +/- t_{n-1} s / sqrt(n)``."""
        x = self._need_samples("confidence intervals")
        c, n = _confidence(confidence), x.shape[0]
        half = stats.t.ppf(0.5 + 0.5 * c, n - 1) * self.std / math.sqrt(n)
        return self.mean - half, self.mean + half

    def variance_interval(
        self, confidence: float = 0.95, method: str = "chi2", n_boot: int = 1000
    ) -> tuple[np.ndarray, np.ndarray]:
        """Interval of each component's variance.

        ``"chi2"``: ``(n-1) s^2 / chi2_{n-1}`` quantiles, exact for a Gaussian output (too narrow
        for a heavy-tailed or skewed one); ``"bootstrap"``: the percentile interval of the
        sample variance over ``n_boot`` resamples (Efron & Tibshirani 1993, *An Introduction to
        the Bootstrap*, ch. 13), drawn from :attr:`bootstrap_seed` (repeatable).
        """
        x = self._need_samples("confidence intervals")
        c, n = _confidence(confidence), x.shape[0]
        var = np.diag(self.cov)
        if method == "chi2":
            lo = (n - 1) * var / stats.chi2.ppf(0.5 + 0.5 * c, n - 1)
            hi = (n - 1) * var / stats.chi2.ppf(0.5 - 0.5 * c, n - 1)
            return lo, hi
        if method != "bootstrap":
            raise ValueError(f"method must be 'chi2' or 'bootstrap', got {method!r}")
        if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 10:
            raise ValueError(f"n_boot must be an int >= 10, got {n_boot!r}")
        boot = self._bootstrap_variances(x, int(n_boot))
        return (
            np.quantile(boot, 0.5 - 0.5 * c, axis=0),
            np.quantile(boot, 0.5 + 0.5 * c, axis=0),
        )

    def _bootstrap_variances(self, x: np.ndarray, n_boot: int) -> np.ndarray:
        seed = self.bootstrap_seed or np.random.SeedSequence(0)
        rng = np.random.default_rng(seed)
        n = x.shape[0]
        chunk = max(1, min(n_boot, 2_000_000 // max(n * x.shape[1], 1)))  # ~16 MB at a time
        out = []
        for start in range(0, n_boot, chunk):
            idx = rng.integers(0, n, size=(min(chunk, n_boot - start), n))
            out.append(x[idx].var(axis=1, ddof=1))
        return np.concatenate(out, axis=0)

    def std_interval(
        self, confidence: float = 0.95, method: str = "chi2", n_boot: int = 1000
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`variance_interval` as standard deviations."""
        lo, hi = self.variance_interval(confidence, method, n_boot)
        return np.sqrt(lo), np.sqrt(hi)

    def tail_probability(
        self,
        threshold: float,
        component: int | str = 0,
        above: bool = True,
        confidence: float = 0.95,
    ) -> TailProbability:
        """``P(y_j > threshold)`` (or ``< threshold`` with ``above=False``): Monte Carlo's
        fraction with its Clopper-Pearson interval (:func:`clopper_pearson`),
        or the Gaussian's tail for the other methods (a zero std: 0 or 1)."""
        j, c = self.index(component), _confidence(confidence)
        t = float(threshold)
        if not math.isfinite(t):
            raise ValueError(f"threshold must be finite, got {threshold!r}")
        if self.samples is not None:
            y = self.samples[:, j]
            k, n = int(np.sum(y > t if above else y < t)), y.size
            low, high = clopper_pearson(k, n, c)
            return TailProbability(t, above, k / n, low, high, k, n, c)
        mu, s = float(self.mean[j]), float(self.std[j])
        if s == 0.0:
            p = float(mu > t) if above else float(mu < t)
        else:
            z = (t - mu) / s
            p = float(stats.norm.sf(z) if above else stats.norm.cdf(z))
        return TailProbability(t, above, p, p, p, 0, 0, c)

    def quantile(self, p: float, component: int | str = 0) -> float:
        """The ``p``-quantile of one component: empirical for Monte Carlo, else the Gaussian's."""
        j = self.index(component)
        q = float(p)
        if not 0.0 < q < 1.0:
            raise ValueError(f"p must be in (0, 1), got {p!r}")
        if self.samples is not None:
            return float(np.quantile(self.samples[:, j], q))
        return float(self.mean[j] + self.std[j] * stats.norm.ppf(q))


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Clopper-Pearson ("exact") interval of a binomial proportion, ``k`` successes in ``n``:
    the beta quantiles ``B(a/2; k, n-k+1)`` and ``B(1-a/2; k+1, n-k)`` (Clopper & Pearson 1934,
    Biometrika 26(4)), 0 and 1 at the ends; the interval of scipy.stats.binomtest's
    ``proportion_ci(method="exact")``, without its root finding (15x faster)."""
    a = 1.0 - _confidence(confidence)
    low = 0.0 if k == 0 else float(stats.beta.ppf(0.5 * a, k, n - k + 1))
    high = 1.0 if k == n else float(stats.beta.ppf(1.0 - 0.5 * a, k + 1, n - k))
    return low, high


def _gaussian(method: str, model: Model, mean: np.ndarray, cov: np.ndarray) -> Distribution:
    return Distribution(method, model.output_names, model.output_units, mean, 0.5 * (cov + cov.T))


def _from_samples(
    method: str,
    names: tuple[str, ...],
    units: tuple[str, ...],
    y: np.ndarray,
    seed: np.random.SeedSequence | None,
) -> Distribution:
    # shifted by the first row (the covariance does not change): a constant column is then
    # exactly zero, not the rounding of its mean (a rate held at 6.5e5 bit/s read 4e-8)
    cov = np.atleast_2d(np.cov(y - y[0], rowvar=False, ddof=1))
    return Distribution(method, names, units, y.mean(axis=0), cov, y, seed)


# --------------------------------------------------------------------------------------------
# The three methods
# --------------------------------------------------------------------------------------------


def _steps(x: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Central-difference steps: a fraction of each component's standard deviation, or
    ``cbrt(eps) max(|x|, 1)`` where it has none (module docstring)."""
    sigma = np.sqrt(np.clip(np.diag(P), 0.0, None))
    fallback = _CBRT_EPS * np.maximum(np.abs(x), 1.0)
    return np.where(sigma > 0.0, _STEP_FRACTION_OF_SIGMA * sigma, fallback)


def linearised(model: Model | Chain, mean, cov) -> list[Distribution]:
    """First-order propagation, stage by stage (module docstring): each stage's Gaussian
    ``(f(x_k), J_k P_k J_k^T)``, the Jacobian analytic or by central differences."""
    chain = _as_chain(model)
    x, P = check_gaussian(mean, cov, chain.n_inputs)
    out = []
    for m in chain.stages:
        J = m.jacobian_at(x, _steps(x, P))
        x, P = np.asarray(m(x), dtype=float).reshape(-1), J @ P @ J.T
        out.append(_gaussian("linear", m, x, P))
    return out


def unscented(model: Model | Chain, mean, cov, points=None) -> list[Distribution]:
    """The unscented transform of the whole chain (module docstring): the input's sigma points
    (``points``: a filterpy sigma-point object for the input's size; default
    :func:`default_sigma_points`) through every stage, each stage's weighted mean and covariance
    by filterpy's ``unscented_transform``."""
    chain = _as_chain(model)
    x, P = check_gaussian(mean, cov, chain.n_inputs)
    pts = default_sigma_points(x.size) if points is None else points
    if getattr(pts, "n", x.size) != x.size or not hasattr(pts, "sigma_points"):
        raise ValueError(
            f"points must be filterpy sigma points for {x.size} inputs, got {points!r}"
        )
    sigmas = pts.sigma_points(x, P)
    out = []
    for m, y in zip(chain.stages, chain.stage_outputs(sigmas), strict=True):
        mu, cov_y = unscented_transform(y, pts.Wm, pts.Wc)
        out.append(_gaussian("unscented", m, np.asarray(mu), np.atleast_2d(cov_y)))
    return out


def monte_carlo(
    model: Model | Chain,
    mean=None,
    cov=None,
    n_samples: int = 10_000,
    seed=None,
    samples=None,
) -> list[Distribution]:
    """Monte Carlo: ``n_samples`` rows ``mean + z S`` (``z`` standard normal from
    ``numpy.random.default_rng`` of the first child of ``seed_sequence(seed)``, ``S`` =
    :func:`psd_sqrt` of ``cov``), or the rows of ``samples`` as given, through every stage.
    Each stage's distribution keeps its samples and its own bootstrap seed (a further child)."""
    chain = _as_chain(model)
    ss = seed_sequence(seed)
    draw_seed, *stage_seeds = ss.spawn(1 + len(chain.stages))
    if samples is not None:
        if mean is not None or cov is not None:
            raise ValueError("give either samples or (mean, cov), not both")
        x = check_samples(samples, chain.n_inputs)
    else:
        if mean is None or cov is None:
            raise ValueError("mean and cov are required when samples are not given")
        mu, P = check_gaussian(mean, cov, chain.n_inputs)
        n = _sample_count(n_samples)
        z = np.random.default_rng(draw_seed).standard_normal((n, mu.size))
        x = mu + z @ psd_sqrt(P)
    return [
        _from_samples("monte_carlo", m.output_names, m.output_units, y, s)
        for m, y, s in zip(chain.stages, chain.stage_outputs(x), stage_seeds, strict=True)
    ]


# --------------------------------------------------------------------------------------------
# All three at once
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class StageResult:
    """One stage's output by each method that was run (None for one that was not)."""

    model: Model
    linear: Distribution | None
    unscented: Distribution | None
    monte_carlo: Distribution | None

    @property
    def name(self) -> str:
        return self.model.name

    def by_method(self) -> dict[str, Distribution]:
        """The distributions that were computed, keyed by method, in :data:`METHODS` order."""
        return {k: getattr(self, k) for k in METHODS if getattr(self, k) is not None}


@dataclass(frozen=True, eq=False)
class Propagation:
    """A chain's input and every stage's output by the methods run (:func:`propagate`)."""

    chain: Chain
    input: Distribution
    stages: tuple[StageResult, ...]
    n_samples: int
    seed_entropy: int | None

    def stage(self, name: str) -> StageResult:
        for s in self.stages:
            if s.name == name:
                return s
        raise ValueError(f"stage must be one of {[s.name for s in self.stages]}, got {name!r}")

    @property
    def final(self) -> StageResult:
        return self.stages[-1]


def propagate(
    model: Model | Chain,
    mean=None,
    cov=None,
    *,
    samples=None,
    methods: Sequence[str] = METHODS,
    n_samples: int = 10_000,
    seed=None,
    points=None,
) -> Propagation:
    """Push a Gaussian ``(mean, cov)`` or a sample set ``samples`` (n, d) through ``model`` (a
    :class:`Model` or :class:`Chain`) by each of ``methods`` (default all of :data:`METHODS`).

    Given samples, Monte Carlo pushes them as they are and the other two methods start from
    their sample mean and covariance. ``n_samples`` and ``seed`` (int, SeedSequence or None)
    are Monte Carlo's; ``points`` the unscented transform's (:func:`unscented`). Every input is
    checked first (ValueError naming it).
    """
    chain = _as_chain(model)
    methods = tuple(methods)
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise ValueError(f"methods must be a non-empty subset of {METHODS}, got {methods!r}")
    ss = seed_sequence(seed)
    if samples is not None:
        if mean is not None or cov is not None:
            raise ValueError("give either samples or (mean, cov), not both")
        x = check_samples(samples, chain.n_inputs)
        given = _from_samples("input", chain.input_names, chain.input_units, x, None)
        mu, P = check_gaussian(given.mean, given.cov, chain.n_inputs)
    else:
        if mean is None or cov is None:
            raise ValueError("mean and cov are required when samples are not given")
        mu, P = check_gaussian(mean, cov, chain.n_inputs)
        given = Distribution("input", chain.input_names, chain.input_units, mu, P)
        if "monte_carlo" in methods:
            n_samples = _sample_count(n_samples)
    results: dict[str, list[Distribution | None]] = {}
    if "linear" in methods:
        results["linear"] = linearised(chain, mu, P)
    if "unscented" in methods:
        results["unscented"] = unscented(chain, mu, P, points)
    if "monte_carlo" in methods:
        results["monte_carlo"] = (
            monte_carlo(chain, samples=samples, seed=ss)
            if samples is not None
            else monte_carlo(chain, mu, P, n_samples, ss)
        )
    none = [None] * len(chain.stages)
    stages = tuple(
        StageResult(m, *(results.get(k, none)[i] for k in METHODS))
        for i, m in enumerate(chain.stages)
    )
    n = 0 if "monte_carlo" not in methods else results["monte_carlo"][0].n
    return Propagation(chain, given, stages, n, ss.entropy)
