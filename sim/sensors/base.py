"""The sensor base class: declared fault inputs, per-sensor random draws, the corruption pipeline.

Every sensor is a *component* (``.name``, ``.kind`` = ``"sensor:<type>"``, ``.inputs``) that
faults drive only through ``inputs.set(name, value)``. The generic inputs and their nominal
values (contract ISSUE4):

==================  ========================  =============================================
input               nominal                   effect
==================  ========================  =============================================
scale_factor        1.0                       multiplies the true value
bias                0.0 or zeros(n)           added
drift_rate          0.0 or zeros(n) [unit/s]  adds ``drift_rate * (t - drift_start_s)``
drift_start_s       0.0                       ... for ``t >= drift_start_s``
noise_scale         1.0                       multiplies every noise sigma
spike_prob          0.0                       probability per sample of a spike ...
spike_magnitude     0.0                       ... of this size, random sign per component
stuck               False                     report the last value before it stuck
dropout_prob        0.0                       probability that a due sample is not produced
==================  ========================  =============================================

They are specified in ONE place, :meth:`Sensor._finish`, in this order:
``true value -> * scale_factor -> + bias + drift -> + noise (already * noise_scale) -> + spike
-> quantisation -> saturation -> output map -> stuck -> dropout``.

Its faster forms do the same IEEE operations in the same order, and tests pin each to it bit for
bit: :meth:`Sensor._finish_scalar` (Python floats, one scalar sample), ``_finish_rows_kernel``
(compiled, the rows of a vector sensor: tests/test_simulate.py, fault by fault) and
``sim.sensors.groups._pipeline_kernel`` (compiled, the scalar sensors of a group:
tests/test_sensor_groups.py).

The pipeline works on a vector of size ``n`` (the sensor's *pipeline space*). For most sensors
that is the reported value itself. For the direction sensors (star tracker, nav camera) it is
the small error rotation ``phi`` [rad] in sensor axes, whose truth is zero (so ``scale_factor``
has no effect on them), and the output map turns it into the reported quaternion or unit vector.

Random draws. Each sensor draws only from its own ``numpy.random.Generator`` (from
``RunSeeds.generator(sensor.name)``). Draws come in fixed blocks of ``_BLOCK`` rows, one row per
*due sample*, whatever the fault inputs or the sensor's availability: so a sensor's noise at its
k-th due sample depends only on the seed and k. A fault onset, a pass gap or a blinding does not
shift the noise of later samples, and two runs that differ only in their faults share their noise
(counterfactual comparisons). One row holds the sensor's normals and ``2 + n`` uniforms
(dropout, spike, and the ``n`` spike signs).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from sim.inputs import DeclaredInputs
from sim.models import quaternion as Q
from sim.models.interfaces import Measurement, MeasurementBlock

__all__ = ["Sensor", "block_of", "qexp", "qmul", "qnormalize", "qrotate_matrix"]

#: Rows of random draws fetched from the generator at once (amortises the ~1 us call overhead).
_BLOCK = 256

GENERIC_INPUTS: tuple[str, ...] = (
    "bias",
    "drift_rate",
    "drift_start_s",
    "stuck",
    "noise_scale",
    "scale_factor",
    "dropout_prob",
    "spike_prob",
    "spike_magnitude",
)


# The quaternion convention and its arithmetic: sim.models.quaternion, the one module (these
# names are kept for the sensors' modules).
qmul = Q.multiply
qexp = Q.from_rotvec
qnormalize = Q.normalize
qrotate_matrix = Q.to_matrix


class _Draws:
    """Block-wise random draws: one row of normals and one row of uniforms per due sample."""

    __slots__ = ("_i", "_n_norm", "_n_unif", "_norm", "_rng", "_unif")

    def __init__(self, rng: np.random.Generator, n_norm: int, n_unif: int) -> None:
        self._rng = rng
        self._n_norm = n_norm
        self._n_unif = n_unif
        self._i = _BLOCK

    def next(self) -> tuple[np.ndarray, np.ndarray]:
        if self._i == _BLOCK:
            self._norm = self._rng.standard_normal((_BLOCK, self._n_norm))
            self._unif = self._rng.random((_BLOCK, self._n_unif))
            self._i = 0
        i = self._i
        self._i = i + 1
        return self._norm[i], self._unif[i]

    def take(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The next ``k`` rows of :meth:`next`, as (k, n) arrays (the same rows, in order)."""
        if self._i + k <= _BLOCK:
            i = self._i
            self._i = i + k
            return self._norm[i : i + k], self._unif[i : i + k]
        # Across blocks: the rest of this one, then whole new blocks, as next() draws them.
        norms, unifs = [], []
        if self._i < _BLOCK:  # (no block yet before the first draw)
            norms.append(self._norm[self._i :])
            unifs.append(self._unif[self._i :])
        left = k - (_BLOCK - self._i)
        while left > 0:
            self._norm = self._rng.standard_normal((_BLOCK, self._n_norm))
            self._unif = self._rng.random((_BLOCK, self._n_unif))
            j = min(left, _BLOCK)
            norms.append(self._norm[:j])
            unifs.append(self._unif[:j])
            self._i = j
            left -= j
        return np.concatenate(norms), np.concatenate(unifs)


class TickView:
    """The truth state at an earlier tick of a stretch, for the attitude-only sensors: its
    attitude and body rate from the World's history, and the Sun direction in body axes of its
    power step (``u_sun_b``; None: the state's, as now); the rest from the state."""

    __slots__ = ("_state", "omega_b", "q_i_b", "u_sun_b")

    def __init__(self, state: Any, q_i_b: Any, omega_b: Any, u_sun_b: Any = None) -> None:
        self._state = state
        self.q_i_b = q_i_b
        self.omega_b = omega_b
        self.u_sun_b = state.u_sun_b if u_sun_b is None else u_sun_b

    def __getattr__(self, name: str) -> Any:
        return getattr(self._state, name)


@numba.njit(cache=True)
def _finish_rows_kernel(
    x, noise, unif, te, sf, bias, add_bias, drift, drift_t0, add_drift, spike_p, spike_mag, lsb,
    lo, hi, clip, out
):  # fmt: skip
    """The generic pipeline (module doc) over rows of a vector sensor, element by element: the
    IEEE operations of Sensor._finish in its order, so the same bits as sample by sample.
    ``te``: each row's seconds since the start of the run; result in ``out``."""
    k, n = x.shape
    for i in range(k):
        drifting = add_drift and te[i] >= drift_t0
        spiking = unif[i, 1] < spike_p
        for c in range(n):
            v = x[i, c]
            if sf != 1.0:
                v = v * sf
            if add_bias:
                v = v + bias[c]
            if drifting:
                v = v + drift[c] * (te[i] - drift_t0)
            v = v + noise[i, c]
            if spiking:
                v = v + spike_mag[c] * (-1.0 if unif[i, 2 + c] < 0.5 else 1.0)
            if lsb > 0.0:
                v = np.rint(v / lsb) * lsb
            if clip:  # np.minimum(np.maximum(v, lo), hi), NaN kept
                if v < lo[c]:
                    v = lo[c]
                if v > hi[c]:
                    v = hi[c]
            out[i, c] = v


def block_of(ms: list[Measurement]) -> MeasurementBlock:
    """A MeasurementBlock of Measurements of one value size (a fallback's, one by one)."""
    n = len(ms)
    values = np.array([m.value for m in ms]) if n else np.empty((0, 1))
    values.setflags(write=False)
    return MeasurementBlock(
        np.array([m.t_s for m in ms], dtype=float),
        tuple(m.sensor_id for m in ms),
        values,
        tuple(m.cov for m in ms),
        np.array([m.t_avail_s for m in ms], dtype=float),
        np.array([m.valid for m in ms], dtype=bool),
    )


def _scalar(value: Any) -> float:
    """A float from a float or a one-element array-like (what a fault may set)."""
    if type(value) is float:
        return value
    return float(np.asarray(value, dtype=float).reshape(()))


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class Sensor:
    """Base of every sensor. Subclasses implement :meth:`_truth` (and maybe :meth:`_output`).

    ``sample(state, t_s, tick=None) -> Measurement | None`` takes one due sample at ``t_s``
    (the suite decides which sensors are due). ``None``: no report (dropout, outside a pass,
    target not in view, not transmitting).
    """

    kind: str = "sensor:generic"
    #: True for a sensor whose truth is the attitude and body rate alone (plus the Sun direction,
    #: which changes only at the power step): it can be sampled from the World's per-tick
    #: attitude history (sim.world.AttitudeHistory) after a stretch of ticks.
    attitude_only: bool = False

    def __init__(
        self,
        name: str,
        rng: np.random.Generator,
        *,
        period_s: float,
        latency_s: float,
        size: int,
        n_normals: int,
        cov: np.ndarray | None,
        lo: float | np.ndarray | None = None,
        hi: float | np.ndarray | None = None,
        lsb: float = 0.0,
        extra_inputs: dict[str, Any] | None = None,
    ) -> None:
        if not isinstance(name, str) or not name:
            raise ValueError(f"name: must be a non-empty string, got {name!r}")
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"{name}: rng must be a numpy.random.Generator, got {type(rng)}")
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f"{name}.period_s: must be > 0, got {period_s!r}")
        if not (math.isfinite(latency_s) and latency_s >= 0.0):
            raise ValueError(f"{name}.latency_s: must be >= 0, got {latency_s!r}")
        self.name = name
        self.period_s = float(period_s)
        self.latency_s = float(latency_s)
        self.size = int(size)
        #: Start of the run [s TDB]: drift_start_s counts from here (seconds since the start,
        #: as fault onsets do). The SensorSuite sets it; 0 for a sensor used on its own.
        self.t0_s = 0.0
        self.rng = rng
        # Nominal objects (read-only, so that nobody changes them in place: _finish skips the
        # bias and drift adds while the inputs are these very objects).
        self._zero_bias: Any = 0.0 if size == 1 else _readonly(np.zeros(size))
        self._zero_drift: Any = 0.0 if size == 1 else _readonly(np.zeros(size))
        self.inputs = DeclaredInputs(
            name,
            bias=self._zero_bias,
            drift_rate=self._zero_drift,
            drift_start_s=0.0,
            stuck=False,
            noise_scale=1.0,
            scale_factor=1.0,
            dropout_prob=0.0,
            spike_prob=0.0,
            spike_magnitude=0.0,
            **(extra_inputs or {}),
        )
        self._draws = _Draws(rng, max(1, n_normals), 2 + size)
        self._cov = None if cov is None else _readonly(cov)
        self._lo = lo
        self._hi = hi
        self._lsb = float(lsb)
        self._last_value: np.ndarray | None = None
        self._last_t: float | None = None
        self._rows_params: tuple | None = None  # _finish_rows's inputs, by inputs.version
        self.n_samples = 0  # due samples taken (rows of draws used)

    # --- to implement ----------------------------------------------------------------------

    def _truth(
        self, state: Any, t_s: float, gap: int, normals: np.ndarray, noise_scale: float
    ) -> tuple[np.ndarray, np.ndarray, bool] | None:
        """``(true value, noise, valid)`` in pipeline space, or None when nothing is reported.

        ``noise`` already includes ``noise_scale``. ``gap``: due periods since the last sample.
        """
        raise NotImplementedError

    def _output(self, x: np.ndarray) -> np.ndarray:
        """Map from pipeline space to the reported value (identity by default)."""
        return x

    def _cov_of(self, value: np.ndarray) -> np.ndarray:
        """Nominal covariance of a reported value (fixed by default)."""
        return self._cov

    # --- the one place where the generic fault inputs act ----------------------------------

    def sample(self, state: Any, t_s: float) -> Measurement | None:
        """One due sample at ``t_s`` [s TDB]: a Measurement, or None (nothing reported).

        The time since the previous sample, in whole periods, is the ``gap`` the gyro's bias
        random walk is propagated over (1 for the first sample).
        """
        normals, unif = self._draws.next()
        self.n_samples += 1
        last = self._last_t
        gap = 1 if last is None else max(1, round((t_s - last) / self.period_s))
        self._last_t = t_s
        v = self.inputs._values  # read-only access to the current input values (hot path)
        res = self._truth(state, t_s, gap, normals, float(v["noise_scale"]))
        if res is None:
            return None
        x, noise, valid = res
        value = self._finish(x, noise, unif, t_s, v)
        if unif[0] < v["dropout_prob"]:
            return None
        return Measurement.trusted(
            t_s, self.name, value, self._cov_of(value), t_s + self.latency_s, bool(valid)
        )

    # --- many due samples at once (the fast sensors over a stretch of ticks) ----------------

    #: ``_rows(q_rows, omega_rows, times, state, u_sun_rows) -> (values (k, n), valid, keep)``
    #: or None: a sensor that can sample rows at once defines it (None: not now, sample by
    #: sample); ``valid``: a bool or one per row, ``keep`` (k,): reported (not dropped out).
    _rows = None

    def sample_rows(
        self,
        q_rows: np.ndarray,
        omega_rows: np.ndarray,
        times: list[float],
        state: Any,
        u_sun_rows: np.ndarray | None = None,
    ) -> list[Measurement | None]:
        """:meth:`sample` at the consecutive due ``times`` of a stretch, with each tick's
        attitude ``q_rows`` (k, 4) and body rate ``omega_rows`` (k, 3), Sun direction in body
        axes ``u_sun_rows`` (k, 3; None: the state's for all) and the rest of ``state`` as now;
        None where a sample reports nothing."""
        rows = self._rows
        got = None if rows is None else rows(q_rows, omega_rows, times, state, u_sun_rows)
        if got is None:
            return self._rows_one_by_one(q_rows, omega_rows, times, state, u_sun_rows)
        values, valid, keep = got
        valid = valid.tolist() if type(valid) is np.ndarray else [bool(valid)] * len(keep)
        cov, lat, name = self._cov, self.latency_s, self.name
        return [
            Measurement.trusted(t, name, values[j], cov, t + lat, valid[j]) if keep[j] else None
            for j, t in enumerate(times)
        ]

    def sample_block(
        self,
        q_rows: np.ndarray,
        omega_rows: np.ndarray,
        times: list[float],
        state: Any,
        u_sun_rows: np.ndarray | None = None,
    ) -> MeasurementBlock:
        """:meth:`sample_rows` as one MeasurementBlock of the reports (no per-report objects)."""
        rows = self._rows
        got = None if rows is None else rows(q_rows, omega_rows, times, state, u_sun_rows)
        if got is None:
            ms = self._rows_one_by_one(q_rows, omega_rows, times, state, u_sun_rows)
            return block_of([m for m in ms if m is not None])
        values, valid, keep = got
        t = np.asarray(times, dtype=float)
        if type(valid) is not np.ndarray:  # one for all rows (np.full: broadcast_to is 6 us)
            valid = np.full(len(keep), bool(valid))
        if not keep.all():
            t, values, valid = t[keep], values[keep], valid[keep]
            values.setflags(write=False)  # (a copy now: read-only as the block's doc says)
        n = len(t)
        return MeasurementBlock(
            t, (self.name,) * n, values, (self._cov,) * n, t + self.latency_s, valid
        )

    def _rows_one_by_one(
        self, q_rows, omega_rows, times, state, u_sun_rows=None
    ) -> list[Measurement | None]:
        if u_sun_rows is None:
            u_sun_rows = [None] * len(times)
        return [
            self.sample(TickView(state, q, w, u), t)
            for q, w, u, t in zip(q_rows, omega_rows, u_sun_rows, times, strict=True)
        ]

    def _finish_rows(
        self, x: np.ndarray, noise: np.ndarray, unif: np.ndarray, times: np.ndarray, v: dict
    ) -> np.ndarray:
        """:meth:`_finish` over rows (samples) of a vector sensor with no stuck input, up to the
        output map (the caller applies :meth:`_output` and keeps the last value): the same
        elementwise arithmetic in one compiled pass (_finish_rows_kernel), so the same bits,
        row by row. ``times``: the rows' times [s TDB]."""
        p = self._rows_params
        if p is None or p[0] != self.inputs.version:
            p = self._rows_params = (self.inputs.version, *self._finish_params(v))
        out = np.empty_like(x)
        _finish_rows_kernel(x, noise, unif, times - self.t0_s, *p[1:], out)
        return out

    def _finish_params(self, v: dict) -> tuple:
        """The fault inputs as _finish_rows_kernel reads them (rebuilt when one changes)."""
        n = self.size
        vec = lambda a: np.ascontiguousarray(np.broadcast_to(np.asarray(a, float), (n,)))  # noqa: E731
        b, dr = v["bias"], v["drift_rate"]
        lo = -math.inf if self._lo is None else self._lo
        hi = math.inf if self._hi is None else self._hi
        return (
            float(v["scale_factor"]),
            vec(b),
            b is not self._zero_bias,  # the nominal object: no add (as _finish: -0.0 kept)
            vec(dr),
            float(v["drift_start_s"]),
            dr is not self._zero_drift,
            float(v["spike_prob"]),
            vec(v["spike_magnitude"]),
            self._lsb,
            vec(lo),
            vec(hi),
            self._lo is not None,
        )

    def _finish(self, x: Any, noise: Any, unif: np.ndarray, t_s: float, v: dict) -> np.ndarray:
        if self.size == 1:
            return self._finish_scalar(float(x), float(noise), unif, t_s, v)
        sf = v["scale_factor"]
        if sf != 1.0:
            x = x * sf
        b = v["bias"]
        if b is not self._zero_bias:  # skip the add when the input is at its nominal object
            x = x + b
        t0 = v["drift_start_s"]
        dr = v["drift_rate"]
        te = t_s - self.t0_s  # seconds since the start of the run
        if te >= t0 and dr is not self._zero_drift:
            x = x + dr * (te - t0)
        x = x + noise
        if unif[1] < v["spike_prob"]:
            x = x + v["spike_magnitude"] * np.where(unif[2:] < 0.5, -1.0, 1.0)
        if self._lsb > 0.0:
            x = np.round(x / self._lsb) * self._lsb
        if self._lo is not None:
            x = np.minimum(np.maximum(x, self._lo), self._hi)  # np.clip is 2x slower here
        return self._hold(self._output(x), v)

    def _finish_scalar(
        self, x: float, noise: float, unif: np.ndarray, t_s: float, v: dict
    ) -> np.ndarray:
        """The same pipeline in Python floats (numpy on one-element arrays costs ~1 us per op)."""
        x = x * _scalar(v["scale_factor"]) + _scalar(v["bias"])
        t0 = v["drift_start_s"]
        te = t_s - self.t0_s  # seconds since the start of the run
        if te >= t0:
            x += _scalar(v["drift_rate"]) * (te - t0)
        x += noise
        if unif[1] < v["spike_prob"]:
            mag = _scalar(v["spike_magnitude"])
            x += mag if unif[2] >= 0.5 else -mag
        if self._lsb > 0.0:
            x = round(x / self._lsb) * self._lsb
        if self._lo is not None:
            x = min(max(x, self._lo), self._hi)
        return self._hold(np.array([float(x)]), v)

    def _hold(self, out: np.ndarray, v: dict) -> np.ndarray:
        if v["stuck"]:
            if self._last_value is None:
                self._last_value = out
            return self._last_value.copy()
        self._last_value = out
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, period_s={self.period_s})"
