"""The one estimator interface: predict to a time, update on a measurement, and what comes back.

Every onboard filter (orbit EKF/UKF, attitude MEKF/USQUE, battery state of charge) is an
:class:`Estimator`. Its public calls are

* ``predict(t_s, u=None) -> Estimate``: propagate the filter to ``t_s`` (not before its time);
* ``peek(t_s) -> Estimate``: the prediction to ``t_s`` without changing the filter (what the
  flight software flies on between measurements, so that a later measurement whose time of
  validity is before the control step is not "out of order");
* ``update(m) -> Innovation``: predict to ``m.t_s`` and update on the Measurement ``m``, or
  reject it with a reason; the new estimate is :attr:`estimate`.

and the returned values are immutable snapshots:

* :class:`Estimate`: time, mean, covariance (read-only arrays) and the names of their elements;
* :class:`Innovation`: what detection and consistency checks read: the innovation, its
  covariance, the NIS, the Gaussian log-likelihood, accepted or rejected and why.

No call-order traps: ``update`` predicts by itself; a measurement stamped more than
:data:`FUTURE_TOLERANCE_S` after the onboard clock (:meth:`Estimator.set_clock`: future, which
would move the filter's clock ahead and lose every later sample), earlier than the filter's time
(out of order), at the same time as the last one from the same sensor (duplicate), not finite,
flagged invalid by its sensor, of the wrong size, or failing the chi-square gate is rejected: the
filter is left as it was and the Innovation says why (:data:`REJECT_REASONS`). The covariance is
kept symmetric positive definite (Joseph-form update, symmetrised; a non-finite or
non-positive-definite result is refused and the update rejected as ``"numerical"``), so a filter
never returns NaN.

Gating: the NIS of an m-dimensional innovation is chi-square(m) distributed for a consistent
filter (Bar-Shalom, Li & Kirubarajan 2001, *Estimation with Applications to Tracking and
Navigation*, sec. 5.4.2); a measurement whose NIS exceeds the ``gate_probability`` quantile
(default 1 - 1e-6: ~33 for m = 3) is rejected as ``"gated"``; ``gate_probability=None`` turns
the gate off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np
from scipy import stats

__all__ = [
    "DEFAULT_GATE_PROBABILITY",
    "FUTURE_TOLERANCE_S",
    "REJECT_REASONS",
    "SILENT_AFTER_PERIODS",
    "Estimate",
    "Estimator",
    "EstimatorInputError",
    "Innovation",
    "beyond_clock",
    "chi2_gate",
    "cholesky_lower",
    "joseph_update",
    "kalman_kernel",
    "readonly",
    "symmetrize",
    "time_key",
]

#: Why a measurement can be rejected (Innovation.reason).
REJECT_REASONS: tuple[str, ...] = (
    "not_finite",  # NaN or infinite value (or time)
    "invalid",  # the sensor flagged it invalid (Measurement.valid False)
    "shape",  # value of the wrong size for this filter and sensor
    "future",  # time of validity beyond the onboard clock (Estimator.set_clock) + tolerance
    "out_of_order",  # time of validity before the filter's time
    "duplicate",  # same sensor, same time of validity as an update already processed
    "gated",  # NIS beyond the chi-square gate
    "numerical",  # the update would have left a covariance that is not positive definite
    "unused",  # a sensor this filter does not process
)

#: How far [s] a time of validity may lie after the onboard clock before the sample is refused
#: as ``"future"``: a sample is stamped at or before the time it reaches the computer, so only a
#: faulty time tag exceeds it; 10 ms covers the rounding of tick times (0.1 s steps).
FUTURE_TOLERANCE_S = 0.01

#: A sensor that reports every period is silent after this many of its periods without a
#: sample (the knowledge source's "silent", the attitude filter's silent gyro, the SoC filter's
#: silent current: one figure for all).
SILENT_AFTER_PERIODS = 3.0


def beyond_clock(t: float, clock_s: float | None) -> bool:
    """Whether a time of validity ``t`` lies more than :data:`FUTURE_TOLERANCE_S` after the
    onboard clock (False when no clock is set)."""
    return clock_s is not None and t > clock_s + FUTURE_TOLERANCE_S


#: Default gate: the chi-square quantile at 1 - 1e-6 (a consistent filter gates out one good
#: measurement in a million).
DEFAULT_GATE_PROBABILITY = 1.0 - 1e-6


class EstimatorInputError(ValueError):
    """A call an estimator cannot honour (predict backwards, a bad initial state): names the
    field or the time."""


def readonly(a) -> np.ndarray:
    """A float64 copy of ``a`` that cannot be written (snapshots are immutable)."""
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def symmetrize(P: np.ndarray) -> np.ndarray:
    return 0.5 * (P + P.T)


@dataclass(frozen=True, slots=True)
class Estimate:
    """A filter's estimate at ``t_s`` [s TDB]: mean ``x``, covariance ``P`` (read-only), and
    ``labels``, the names of the state elements in order (with units, e.g. ``"r_x_m"``)."""

    t_s: float
    x: np.ndarray
    P: np.ndarray
    labels: tuple[str, ...] = ()
    #: names of the covariance's rows when they are not ``labels`` (a multiplicative filter's
    #: mean holds a quaternion, its covariance the 3-parameter attitude error)
    P_labels: tuple[str, ...] = ()

    @property
    def sigma(self) -> np.ndarray:
        """1-sigma of each row of ``P`` (sqrt of the covariance's diagonal)."""
        return np.sqrt(np.clip(np.diag(self.P), 0.0, None))


@dataclass(frozen=True, slots=True)
class Innovation:
    """What one measurement did to a filter: all that detection and consistency need.

    ``nu``: innovation ``z - h(x-)`` (for an attitude the small-angle residual), ``S`` its
    covariance ``H P- H^T + R``; ``nis = nu^T S^-1 nu`` and ``log_likelihood`` the Gaussian
    log-density of ``nu`` under ``N(0, S)``; ``dof`` the innovation's dimension. For a
    measurement rejected before any of these could be computed (not finite, out of order ...),
    ``nu`` and ``S`` are empty and ``nis``/``log_likelihood`` are None. A gated measurement
    carries its (large) NIS. ``accepted`` False means the filter was left unchanged; ``reason``
    is then one of :data:`REJECT_REASONS` and ``detail`` a sentence naming the measurement.
    """

    t_s: float
    sensor_id: str
    estimator: str
    accepted: bool
    reason: str = ""
    detail: str = ""
    nu: np.ndarray = field(default_factory=lambda: readonly(np.zeros(0)))
    S: np.ndarray = field(default_factory=lambda: readonly(np.zeros((0, 0))))
    nis: float | None = None
    log_likelihood: float | None = None

    @property
    def dof(self) -> int:
        return int(self.nu.size)


#: The ``nu`` and ``S`` of a measurement rejected before it had an innovation: the values of
#: Innovation's defaults, one pair for all (read-only and empty: no record can change them).
_NO_INNOVATION = {"nu": readonly(np.zeros(0)), "S": readonly(np.zeros((0, 0)))}


def chi2_gate(dof: int, probability: float | None) -> float:
    """The NIS threshold of a ``dof``-dimensional innovation at ``probability`` (inf: no gate)."""
    if probability is None:
        return math.inf
    return float(stats.chi2.ppf(probability, dof))


def joseph_update(P: np.ndarray, K: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray | None:
    """``(I - K H) P (I - K H)^T + K R K^T``, symmetrised (Bucy & Joseph 1968; Brown & Hwang
    2012, eq. 4.2.18): positive definite for any gain. None if the result is not finite or not
    positive definite (a Cholesky factorisation fails)."""
    A = np.eye(P.shape[0]) - K @ H
    P_new = symmetrize(A @ P @ A.T + K @ R @ K.T)
    if not np.all(np.isfinite(P_new)):
        return None
    try:
        np.linalg.cholesky(P_new)
    except np.linalg.LinAlgError:
        return None
    return P_new


def innovation_stats(nu: np.ndarray, S: np.ndarray) -> tuple[float, float] | None:
    """``(NIS, log-likelihood)`` of ``nu`` under ``N(0, S)``, or None if ``S`` is not positive
    definite or the result not finite."""
    try:
        L = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        return None
    w = np.linalg.solve(L, nu)
    nis = float(w @ w)
    logdet = 2.0 * float(np.sum(np.log(np.diag(L))))
    ll = -0.5 * (nis + logdet + nu.size * math.log(2.0 * math.pi))
    if not (math.isfinite(nis) and math.isfinite(ll)):
        return None
    return nis, ll


_OK, _S_NOT_PD, _P_NOT_PD = 0, 1, 2
_LOG_2PI = math.log(2.0 * math.pi)


@numba.njit(cache=True)
def cholesky_lower(A: np.ndarray) -> tuple[bool, np.ndarray]:
    """(ok, L) with ``A = L L^T``; ok False when a pivot is not positive or not finite (the
    matrix is not positive definite), without raising (numba cannot catch LinAlgError).

    The one Cholesky factorisation of the estimators' kernels: attitude.sigma_offsets and
    orbit.ukf_predict_kernel call it too. A kernel may call another module's kernel because
    sim/jit.py caches every kernel in a directory named by a hash of the source of all the
    modules that hold kernels (numba's own cache keys a kernel on its file only). The numpy
    reference is ``np.linalg.cholesky`` (tests/test_estimation_core.py pins the two)."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not (d > 0.0 and math.isfinite(d)):
            return False, L
        L[j, j] = math.sqrt(d)
        for i in range(j + 1, n):
            acc = A[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    return True, L


@numba.njit(cache=True)
def _matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A B by loops (the matrices here are at most 12 x 12; numba compiles loops in a fraction
    of the time it takes for ``@``, which binds BLAS)."""
    n, k = A.shape
    m = B.shape[1]
    C = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(k):
                acc += A[i, r] * B[r, j]
            C[i, j] = acc
    return C


@numba.njit(cache=True)
def _matmul_bt(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A B^T by loops (as _matmul of A and B.T, the same products in the same order, without
    a second signature of _matmul for the transposed view)."""
    n, k = A.shape
    m = B.shape[0]
    C = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(k):
                acc += A[i, r] * B[j, r]
            C[i, j] = acc
    return C


@numba.njit(cache=True)
def _sym_sum(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``0.5 * ((A + B) + (A + B)^T)`` element by element, the operations of numpy's
    ``S = A + B; 0.5 * (S + S.T)`` in the same order (loops compile in a fraction of the time
    numba's array expressions take)."""
    n = A.shape[0]
    S = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            S[i, j] = A[i, j] + B[i, j]
    out = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.5 * (S[i, j] + S[j, i])
    return out


@numba.njit(cache=True)
def kalman_kernel(P: np.ndarray, H: np.ndarray, R: np.ndarray, nu: np.ndarray):
    """One Kalman update, compiled: ``(code, nis, log_likelihood, dx, P_new, S)``.

    ``S = H P H^T + R`` (symmetrised), ``K = P H^T S^-1`` (by the Cholesky factor of S),
    ``dx = K nu``, ``P_new = (I - K H) P (I - K H)^T + K R K^T`` (Joseph form, symmetrised),
    ``nis = nu^T S^-1 nu`` and the Gaussian log-likelihood ``-(nis + log|S| + m log 2 pi)/2``.
    ``code``: 0, or 1 when S is not positive definite, 2 when P_new is not. The numpy
    reference is :func:`joseph_update` and :func:`innovation_stats` (tests pin the two)."""
    n = P.shape[0]
    m = nu.size
    PHt = _matmul_bt(P, H)
    S = _sym_sum(_matmul(H, PHt), R)
    ok, L = cholesky_lower(S)
    if not ok:
        return _S_NOT_PD, 0.0, 0.0, np.zeros(n), P.copy(), S
    # W = L^-1 [nu, PHt^T] by forward substitution; S^-1 = L^-T L^-1
    W = np.empty((m, n + 1))
    for i in range(m):
        for c in range(n + 1):
            acc = nu[i] if c == 0 else PHt[c - 1, i]
            for k in range(i):
                acc -= L[i, k] * W[k, c]
            W[i, c] = acc / L[i, i]
    nis = 0.0
    logdet = 0.0
    for i in range(m):
        nis += W[i, 0] * W[i, 0]
        logdet += 2.0 * math.log(L[i, i])
    ll = -0.5 * (nis + logdet + m * _LOG_2PI)
    # K^T = S^-1 PHt^T = L^-T W[:, 1:] by back substitution
    Kt = np.empty((m, n))
    for i in range(m - 1, -1, -1):
        for c in range(n):
            acc = W[i, c + 1]
            for k in range(i + 1, m):
                acc -= L[k, i] * Kt[k, c]
            Kt[i, c] = acc / L[i, i]
    K = np.empty((n, m))
    for i in range(n):
        for k in range(m):
            K[i, k] = Kt[k, i]
    dx = np.zeros(n)
    for i in range(n):
        for k in range(m):
            dx[i] += K[i, k] * nu[k]
    A = _matmul(K, H)
    for i in range(n):
        for j in range(n):
            A[i, j] = -A[i, j]
        A[i, i] += 1.0
    P_new = _sym_sum(_matmul_bt(_matmul(A, P), A), _matmul(_matmul(K, R), Kt))
    ok, _ = cholesky_lower(P_new)
    return (_OK if ok else _P_NOT_PD), nis, ll, dx, P_new, S


def _writable(a) -> np.ndarray:
    """A writable C-contiguous float64 array (one numba signature for every caller: a
    read-only or strided array would compile the kernel again): ``a`` itself when it is one
    (as np.require returns it, without np.require's ~2 us), else a copy."""
    if type(a) is np.ndarray and a.dtype == _FLOAT64:
        flags = a.flags
        if flags.c_contiguous and flags.writeable:
            return a
    return np.require(np.asarray(a, dtype=float), requirements=("C", "W"))


class Estimator:
    """Base of the onboard filters: the checks every measurement passes, the rejection records,
    the duplicate and out-of-order bookkeeping, and the snapshot.

    A subclass sets :attr:`labels` and implements

    * ``_propagate(t_s, u)``: move its mean and covariance from ``self.t_s`` to ``t_s`` in place
      (``t_s > self.t_s`` guaranteed);
    * ``_update(m) -> Innovation``: the measurement step at ``m.t_s == self.t_s`` for a
      measurement that passed the generic checks (finite, valid, in order, not a duplicate); it
      returns the Innovation (rejecting with ``self.reject(...)`` for ``"shape"``, ``"unused"``,
      ``"gated"`` or ``"numerical"``) and changes the state only when it accepts;
    * ``_mean()`` and ``_cov()``: the current mean and covariance as arrays (copied by
      :attr:`estimate`);
    * ``_copy()``: an independent copy (for :meth:`peek`).

    ``innovations``: the records since the last :meth:`drain` (the knowledge source hands them
    to the detectors once per control step).
    """

    name: str = "estimator"
    labels: tuple[str, ...] = ()
    P_labels: tuple[str, ...] = ()

    def __init__(self, name: str, t0_s: float, gate_probability: float | None) -> None:
        if not math.isfinite(t0_s):
            raise EstimatorInputError(f"{name}.t0_s: must be finite, got {t0_s!r}")
        if gate_probability is not None and not (0.0 < gate_probability < 1.0):
            raise EstimatorInputError(
                f"{name}.gate_probability: must be in (0, 1) or None, got {gate_probability!r}"
            )
        self.name = name
        self.t_s = float(t0_s)
        #: The onboard clock [s TDB] (None: not set, no future check; the knowledge source
        #: sets it at every step, :meth:`set_clock`).
        self.clock_s: float | None = None
        self.gate_probability = gate_probability
        self.innovations: list[Innovation] = []
        self._last_t_by_sensor: dict[str, float] = {}
        self._gates: dict[int, float] = {}

    # --- to implement -----------------------------------------------------------------------

    def _propagate(self, t_s: float, u=None) -> None:
        raise NotImplementedError

    def _update(self, m) -> Innovation:
        raise NotImplementedError

    def _mean(self) -> np.ndarray:
        raise NotImplementedError

    def _cov(self) -> np.ndarray:
        raise NotImplementedError

    def _copy(self) -> Estimator:
        raise NotImplementedError

    # --- the public interface -------------------------------------------------------------

    @property
    def estimate(self) -> Estimate:
        return Estimate(
            self.t_s, readonly(self._mean()), readonly(self._cov()), self.labels, self.P_labels
        )

    def state_view(self) -> tuple[float, np.ndarray, np.ndarray]:
        """``(t_s, x, P)``: the numbers of :attr:`estimate` without its read-only copies (the
        knowledge source reads a few of them at every control step). The arrays are the
        filter's own: read them at once, never write them, never keep them (the next call
        may change them in place)."""
        return self.t_s, self._mean(), self._cov()

    def predict(self, t_s: float, u=None) -> Estimate:
        """Propagate to ``t_s`` [s TDB] (``u``: the control input over the interval, in the
        subclass's terms) and return the estimate. ``t_s`` before the filter's time raises
        EstimatorInputError; equal is a no-op."""
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise EstimatorInputError(f"{self.name}.predict: t_s must be finite, got {t_s!r}")
        if t_s < self.t_s:
            raise EstimatorInputError(
                f"{self.name}.predict: t_s = {t_s!r} is before the filter's time {self.t_s!r}"
            )
        self._advance(t_s, u)
        return self.estimate

    def _advance(self, t_s: float, u=None) -> None:
        """Propagate to ``t_s`` (>= the filter's time, checked by the caller) without making a
        snapshot (``update`` needs none)."""
        if t_s > self.t_s:
            self._propagate(t_s, u)
            self.t_s = t_s

    def peek(self, t_s: float, u=None) -> Estimate:
        """The prediction to ``t_s`` (>= the filter's time) without changing the filter."""
        if float(t_s) == self.t_s:
            return self.estimate
        return self._copy().predict(t_s, u)

    def update(self, m, u=None) -> Innovation:
        """Predict to ``m.t_s`` (with ``u``) and update on the Measurement ``m``, or reject it.

        Returns the Innovation (also appended to :attr:`innovations`); the new estimate is
        :attr:`estimate`. A rejected measurement leaves the filter where it was, except that a
        measurement in order is still predicted to (the filter's time moves to ``m.t_s``)."""
        if not self.uses(m.sensor_id):
            rec = self.reject(m, "unused", f"not a sensor {self.name} processes")
        else:
            rec = self._check(m)
        if rec is None:
            self._advance(float(m.t_s), u)
            rec = self._update(m)
            if rec.accepted:
                self._last_t_by_sensor[m.sensor_id] = float(m.t_s)
        self.innovations.append(rec)
        return rec

    def set_clock(self, t_s: float) -> None:
        """The onboard time now [s TDB]: a measurement stamped more than
        :data:`FUTURE_TOLERANCE_S` after it is rejected as ``"future"`` and moves nothing."""
        self.clock_s = float(t_s)

    def is_future(self, t: float) -> bool:
        """Whether a time of validity lies beyond the onboard clock (plus the tolerance)."""
        return beyond_clock(t, self.clock_s)

    def uses(self, sensor_id: str) -> bool:
        """Whether this filter processes ``sensor_id`` (checked first: an unused measurement
        neither moves the filter in time nor costs a check). Subclasses narrow it."""
        return True

    def drain(self) -> list[Innovation]:
        """The innovation records since the last call (and forget them)."""
        out, self.innovations = self.innovations, []
        return out

    # --- helpers for subclasses -----------------------------------------------------------

    def reject(self, m, reason: str, detail: str, nu=None, S=None, stats=None) -> Innovation:
        """An Innovation rejecting ``m`` for ``reason`` (one of REJECT_REASONS)."""
        assert reason in REJECT_REASONS, reason
        kw = _NO_INNOVATION  # the dataclass's empty defaults, shared (empty: nothing to write)
        if nu is not None:
            kw = {"nu": readonly(nu), "S": readonly(S)}
            if stats is not None:
                kw.update(nis=stats[0], log_likelihood=stats[1])
        try:
            t = float(m.t_s)
        except (TypeError, ValueError):
            t = math.nan
        if not math.isfinite(t):
            t = self.t_s  # no usable time of its own: the filter's (the detail says what came)
        return Innovation(
            t, m.sensor_id, self.name, False, reason, f"{m.sensor_id}: {detail}", **kw
        )

    def gate(self, dof: int) -> float:
        g = self._gates.get(dof)
        if g is None:
            g = self._gates[dof] = chi2_gate(dof, self.gate_probability)
        return g

    def kalman_update(self, m, P: np.ndarray, nu, H, R):
        """The linear(ised) update shared by the EKF-type filters: gate, gain, Joseph form
        (one compiled call, :func:`kalman_kernel`).

        Returns ``(Innovation, dx, P_new)``; ``dx`` and ``P_new`` are None when rejected."""
        nu = _writable(nu)
        code, nis, ll, dx, P_new, S = kalman_kernel(_writable(P), _writable(H), _writable(R), nu)
        if code == _S_NOT_PD:
            return (
                self.reject(m, "numerical", "innovation covariance not positive definite"),
                None,
                None,
            )
        gate = self.gate(nu.size)
        if nis > gate:
            detail = f"NIS {nis:.3g} beyond the chi-square({nu.size}) gate {gate:.3g}"
            return self.reject(m, "gated", detail, nu, S, (nis, ll)), None, None
        if code == _P_NOT_PD:
            return (
                self.reject(m, "numerical", "updated covariance not positive definite"),
                None,
                None,
            )
        rec = Innovation(
            float(m.t_s), m.sensor_id, self.name, True, "", "", readonly(nu), readonly(S), nis, ll
        )
        return rec, dx, P_new

    def _check(self, m) -> Innovation | None:
        """The generic checks; None when ``m`` passes them."""
        t = m.t_s
        value, cov = m.value, m.cov
        if type(t) is float and _f8(value) and _f8(cov):
            # A Measurement's own float64 arrays (every sensor's): nothing to convert, and the
            # sum of a single element is the element (the same finiteness, ~2 us less a sum;
            # the battery's and sun sensors' samples, several a second).
            if not math.isfinite(t):
                return self.reject(m, "not_finite", f"time of validity {t!r} is not finite")
            v = float(value[0]) if value.shape == (1,) else float(value.sum())
            if not math.isfinite(v):  # NaN or inf anywhere (cheaper than all())
                return self.reject(m, "not_finite", f"value {value.tolist()} is not finite")
            c = float(cov[0, 0]) if cov.shape == (1, 1) else float(cov.sum())
            if not math.isfinite(c):
                return self.reject(m, "not_finite", "its covariance is not finite")
            return self._check_use(m, t)
        try:
            t = float(t)
        except (TypeError, ValueError):
            return self.reject(m, "not_finite", f"time of validity {t!r} is not a number")
        if not math.isfinite(t):
            return self.reject(m, "not_finite", f"time of validity {t!r} is not finite")
        try:
            value = np.asarray(m.value, dtype=float)
            cov = np.asarray(m.cov, dtype=float)
        except (TypeError, ValueError):
            return self.reject(m, "not_finite", "value or cov is not numeric")
        if not math.isfinite(float(value.sum())):  # NaN or inf anywhere (cheaper than all())
            return self.reject(m, "not_finite", f"value {value.tolist()} is not finite")
        if not math.isfinite(float(cov.sum())):
            return self.reject(m, "not_finite", "its covariance is not finite")
        return self._check_use(m, t)

    def _check_use(self, m, t: float) -> Innovation | None:
        """The checks after the numbers' (:meth:`_check`): valid, not a duplicate, in order."""
        if not m.valid:
            return self.reject(m, "invalid", "the sensor flagged the sample invalid")
        # a repeat is named as such, whether or not the filter has moved on since
        if self.is_future(t):
            return self.reject(
                m,
                "future",
                f"t_s {t!r} is {t - self.clock_s:.6g} s after the onboard clock {self.clock_s!r}",
            )
        if self._last_t_by_sensor.get(m.sensor_id) == t:
            return self.reject(m, "duplicate", f"a sample at t_s {t!r} was already used")
        if t < self.t_s:
            return self.reject(
                m, "out_of_order", f"t_s {t!r} is before the filter's time {self.t_s!r}"
            )
        return None


def _f8(a) -> bool:
    """Whether ``a`` is a float64 ndarray (what :meth:`Estimator._check` need not convert)."""
    return type(a) is np.ndarray and a.dtype == _FLOAT64


_FLOAT64 = np.dtype(np.float64)


def time_key(m) -> float:
    """A measurement's time of validity as a float, ``-inf`` when it is not a finite number
    (so that sorting by it puts such a measurement first, to be rejected as ``"not_finite"``)."""
    try:
        t = float(m.t_s)
    except (TypeError, ValueError):
        return -math.inf
    return t if math.isfinite(t) else -math.inf
