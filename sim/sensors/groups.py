"""Scalar sensors of one period sampled together: one vectorised pass instead of one Python
call per channel.

A default suite has some 28 scalar channels at 1 Hz (power telemetry, wheel tachometers, sun
sensors, the mass-memory fill); sampled one by one they cost ~8 us each, about 20 s of a
simulated day. A :class:`ScalarGroup` samples a run of such sensors (consecutive in the suite's
order, same period) at once and gives the very same Measurements, bit for bit, as each member's
:meth:`Sensor.sample <sim.sensors.base.Sensor.sample>` would, in member order:

* the same draws: each member keeps its own generator and its blocks of ``_BLOCK`` rows, drawn
  at the same due samples (so adding a sensor still leaves the others' noise unchanged);
* the same pipeline (sim.sensors.base), compiled over the members (_pipeline_kernel) with the
  same IEEE operations in the same order;
* the fault inputs read from each member's own ``inputs``; the arrays derived from them are
  rebuilt only when one of them has changed (``DeclaredInputs.version``).

What a member measures is declared by its class (``group_truth``): a TruthState element with
white noise (telemetry, tachometers), or the cosine of the Sun direction on a face normal (sun
sensors). A grouped member is sampled only through its group: its own ``sample`` raises (and
its ``n_samples`` stays 0: the group counts its samples).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from sim.inputs import CHANGES
from sim.models.interfaces import Measurement, MeasurementBlock
from sim.sensors.base import _BLOCK, Sensor, _scalar

__all__ = ["ScalarGroup", "groupable"]


def groupable(sensor: Sensor) -> str | None:
    """The kind of group ``sensor`` can join ("element" or "sun_cosine"), None for none."""
    return getattr(sensor, "group_truth", None) if sensor.size == 1 else None


@numba.njit(cache=True)
def _pipeline_kernel(
    x, noise, unif, te, sf, bias, drift, drift_t0, spike_p, spike_mag, lsb, lo, hi, stuck, last,
    has_last, out
):  # fmt: skip
    """Sensor._finish_scalar over the members, compiled (numpy on 28 elements costs ~1 us an
    operation, the whole pass ~40 us): the same IEEE operations in the same order, member by
    member, so the same bits (pinned against sample by sample in tests/test_sensor_groups.py).
    ``last``/``has_last``: each member's held value (stuck), updated here; result in ``out``."""
    for j in range(x.shape[0]):
        v = x[j] * sf[j] + bias[j]
        if te >= drift_t0[j]:
            v += drift[j] * (te - drift_t0[j])
        v += noise[j]
        if unif[j, 1] < spike_p[j]:
            v += spike_mag[j] if unif[j, 2] >= 0.5 else -spike_mag[j]
        if lsb[j] > 0.0:
            v = np.rint(v / lsb[j]) * lsb[j]  # half to even, as Python's round
        v = min(max(v, lo[j]), hi[j])
        if stuck[j]:
            if not has_last[j]:
                last[j] = v
                has_last[j] = True
            v = last[j]
        else:
            last[j] = v
            has_last[j] = True
        out[j, 0] = v


@numba.njit(cache=True)
def _sun_cosine_kernel(u, irradiance, normals, cos_fov, noise_sigma, draws, x, noise):
    """SunSensor._truth over the faces: the cosine on each normal (x, y, z summed in that
    order, as there) inside the field of view (``cos_fov`` already less 1e-12) and lit, its
    noise ``noise_sigma * draw``; 0 and no noise otherwise. Into ``x`` and ``noise``."""
    lit = irradiance > 0.0
    for j in range(normals.shape[0]):
        c = u[0] * normals[j, 0] + u[1] * normals[j, 1] + u[2] * normals[j, 2]
        if lit and c >= cos_fov[j]:
            x[j] = c
            noise[j] = noise_sigma[j] * draws[j]
        else:
            x[j] = 0.0
            noise[j] = 0.0


@numba.njit(cache=True)
def _block_kernel(
    sun, buf, take, u, irradiance, faces, cos_fov, noise_sigma, draws, unif, te, sf, bias, drift,
    drift_t0, spike_p, spike_mag, lsb, lo, hi, stuck, last, has_last, t_s, latency, out,
):  # fmt: skip
    """A group's whole sample in one call: the members' truth (``sun``: _sun_cosine_kernel on
    ``u``; else the elements ``buf[take]`` with noise ``noise_sigma * draws``), the pipeline
    (_pipeline_kernel) into ``out[2]``, the sample time into ``out[0]`` and the time each
    report is available, ``t_s + latency``, into ``out[1]`` (``out`` (3, members))."""
    m = draws.shape[0]
    x, noise = np.empty(m), np.empty(m)
    if sun:
        _sun_cosine_kernel(u, irradiance, faces, cos_fov, noise_sigma, draws, x, noise)
    else:
        for j in range(m):
            x[j] = buf[take[j]]
            noise[j] = noise_sigma[j] * draws[j]
    values = out[2:3].T  # (members, 1), a view
    _pipeline_kernel(
        x, noise, unif, te, sf, bias, drift, drift_t0, spike_p, spike_mag, lsb, lo, hi, stuck,
        last, has_last, values,
    )  # fmt: skip
    for j in range(m):
        out[0, j] = t_s
        out[1, j] = t_s + latency[j]


@numba.njit(cache=True)
def _rows_kernel(
    k, i0, sun, buf_rows, take, u_rows, g_rows, faces, cos_fov, noise_sigma, draws, unif,
    t_rows, t0, sf, bias, drift, drift_t0, spike_p, spike_mag, lsb, lo, hi, stuck, last,
    has_last, latency, out,
):  # fmt: skip
    """_block_kernel over the first ``k`` held rows ``r`` (the truth ``buf_rows[r]`` or
    ``u_rows[r]`` and ``g_rows[r]``, the draws ``draws[i0 + r]`` and ``unif[i0 + r]``, at
    ``t_rows[r]``), in row order, into the columns ``r * members ...`` of ``out``
    (3, k * members)."""
    m = draws.shape[1]
    for r in range(k):
        _block_kernel(
            sun, buf_rows[r], take, u_rows[r], g_rows[r], faces, cos_fov, noise_sigma,
            draws[i0 + r], unif[i0 + r], t_rows[r] - t0, sf, bias, drift, drift_t0, spike_p,
            spike_mag, lsb, lo, hi, stuck, last, has_last, t_rows[r], latency,
            out[:, r * m : (r + 1) * m],
        )  # fmt: skip


class _Grouped:
    """Stands in for a grouped member's draws: its samples are its group's."""

    __slots__ = ("name",)

    def __init__(self, name: str) -> None:
        self.name = name

    def next(self):
        raise RuntimeError(f"{self.name} is sampled through its sensor group (sim.sensors.groups)")

    def take(self, k: int):
        self.next()


class ScalarGroup:
    """Members: scalar sensors of one ``group_truth`` kind and one period, in sampling order."""

    def __init__(self, members: list[Sensor]) -> None:
        kinds = {groupable(s) for s in members}
        periods = {s.period_s for s in members}
        if len(kinds) != 1 or None in kinds or len(periods) != 1:
            raise ValueError("ScalarGroup: members must be scalar sensors of one kind and period")
        self.members = list(members)
        self.kind = kinds.pop()
        self.name = "+".join(s.name for s in members)
        self.period_s = periods.pop()
        self.attitude_only = all(s.attitude_only for s in members)
        m = len(members)
        self._names = tuple(s.name for s in members)
        self._covs = tuple(s._cov for s in members)
        self._latency = np.array([s.latency_s for s in members])
        self._latency_min, self._latency_max = (
            float(self._latency.min()),
            float(self._latency.max()),
        )
        self._valid = np.ones(m, dtype=bool)
        self._valid.setflags(write=False)
        self._sigma = np.array([s._sigma for s in members])
        self._lsb = np.array([s._lsb for s in members])
        self._lo = np.array([-math.inf if s._lo is None else s._lo for s in members], float)
        self._hi = np.array([math.inf if s._hi is None else s._hi for s in members], float)
        self._t0 = members[0].t0_s
        if self.kind == "element":
            self._fields = [(s.field, s.index) for s in members]
            self._field_names = list(dict.fromkeys(f for f, _ in self._fields))
            self._take_index: np.ndarray | None = None  # members in the concatenated fields
            self._faces, self._cos_fov_k = np.zeros((1, 3)), np.zeros(1)  # (not read)
        else:  # sun_cosine
            self._normals = np.array([s._normal for s in members])
            self._cos_fov = np.array([s._cos_fov for s in members]) - 1e-12
            self._faces, self._cos_fov_k = self._normals, self._cos_fov
            self._take_index = np.zeros(1, dtype=np.int64)  # (not read)
        # The members' draws: their own generators, the same blocks; rows taken here.
        self._rngs = [s._draws._rng for s in members]
        self._norm = np.empty((_BLOCK, m))
        self._unif = np.empty((_BLOCK, m, 3))
        self._i = _BLOCK
        for s in members:
            if (s._draws._n_norm, s._draws._n_unif) != (1, 3):
                raise ValueError(f"ScalarGroup: {s.name} does not draw as a scalar sensor")
            if s._draws._i != _BLOCK:
                raise ValueError(f"ScalarGroup: {s.name} has been sampled already")
            s._draws = _Grouped(s.name)
        self._inputs = [s.inputs for s in members]
        self._versions: tuple[int, ...] | None = None
        self._changes_seen = -1
        self._last = np.zeros(m)  # held value of each member (stuck)
        self._has_last = np.zeros(m, dtype=bool)
        self.n_samples = 0
        self._held = 0  # samples held (hold), to be taken by flush
        self._held_t = np.empty(0)
        self._held_buf = np.empty((0, 1))
        self._held_u = np.empty((0, 3))
        self._held_g = np.empty(0)

    # --- inputs ------------------------------------------------------------------------------

    def _derive(self) -> None:
        """The fault inputs of every member as arrays (after any changed)."""
        vals = [i._values for i in self._inputs]
        col = lambda key: np.array([_scalar(v[key]) for v in vals])  # noqa: E731
        self._noise_sigma = col("noise_scale") * self._sigma
        self._sf = col("scale_factor")
        self._bias = col("bias")
        self._drift = col("drift_rate")
        self._drift_t0 = col("drift_start_s")
        self._spike_p = col("spike_prob")
        self._spike_mag = col("spike_magnitude")
        self._stuck = np.array([bool(v["stuck"]) for v in vals])
        self._dropout = col("dropout_prob")
        self._any_drop = bool((self._dropout > 0.0).any())
        self._versions = tuple(i.version for i in self._inputs)

    # --- the sample --------------------------------------------------------------------------

    def _row(self) -> tuple[np.ndarray, np.ndarray]:
        if self._i == _BLOCK:  # each member's next block, as base._Draws draws it
            for j, rng in enumerate(self._rngs):
                self._norm[:, j] = rng.standard_normal((_BLOCK, 1))[:, 0]
                self._unif[:, j, :] = rng.random((_BLOCK, 3))
            self._i = 0
        i = self._i
        self._i = i + 1
        return self._norm[i], self._unif[i]

    def _layout(self, state: Any) -> None:
        """Where each field goes in the buffer and each member's element lies in it (the
        fields' sizes are fixed by the state; a scalar field counts one)."""
        start, k, self._slices = {}, 0, []
        for f in self._field_names:
            n = int(np.size(getattr(state, f)))
            start[f] = k
            self._slices.append((f, k, k + n))
            k += n
        self._buf = np.empty(k)
        self._take_index = np.array([start[f] + (0 if i is None else i) for f, i in self._fields])

    def sample_block(self, state: Any, t_s: float) -> MeasurementBlock:
        """Every member's sample at ``t_s`` (those reported: dropouts left out), in order, as
        one MeasurementBlock (:meth:`hold` then :meth:`flush`)."""
        if self._held:
            raise RuntimeError(f"{self.name}: samples are held; flush them first")
        self.hold(state, t_s)
        return self.flush()

    def hold(self, state: Any, t_s: float) -> None:
        """Take the sample due at ``t_s`` later (:meth:`flush`): keep what it reads of
        ``state`` now. The fault inputs must not change while samples are held (the runner
        takes them before a fault acts); the draws are taken at the flush, in the same order."""
        if CHANGES[0] != self._changes_seen:
            self._inputs_changed()
        r = self._held
        if r == len(self._held_t):
            self._grow(state)
        self._held_t[r] = t_s
        if self.kind == "element":
            buf = self._held_buf[r]
            for f, a, b in self._slices:  # the fields side by side (each member's element)
                buf[a:b] = getattr(state, f)
        else:
            self._held_u[r] = state.u_sun_b
            self._held_g[r] = state.irradiance_w_m2
        self._held = r + 1
        self.n_samples += 1

    def hold_rows(self, state: Any, t_rows: np.ndarray, rows_of) -> None:
        """:meth:`hold` at each time of ``t_rows`` at once, the truth of each read from
        ``rows_of(field)``: that field at each of the times, as (len(t_rows), size) rows (the
        element kind: its fields; the Sun cosines: ``u_sun_b`` and ``irradiance_w_m2``)."""
        k = len(t_rows)
        if CHANGES[0] != self._changes_seen:
            self._inputs_changed()
        r = self._held
        while r + k > len(self._held_t):
            self._grow(state)
        self._held_t[r : r + k] = t_rows
        if self.kind == "element":
            buf = self._held_buf[r : r + k]
            for f, a, b in self._slices:
                buf[:, a:b] = rows_of(f)
        else:
            self._held_u[r : r + k] = rows_of("u_sun_b")
            self._held_g[r : r + k] = rows_of("irradiance_w_m2")[:, 0]
        self._held = r + k
        self.n_samples += k

    def _inputs_changed(self) -> None:
        """Some declared input somewhere changed: re-derive the members' arrays if one of
        theirs did (refused while samples are held: they were taken with the old ones)."""
        self._changes_seen = CHANGES[0]
        if tuple(i.version for i in self._inputs) != self._versions:
            if self._held:
                raise RuntimeError(f"{self.name}: a fault input changed while samples held")
            self._derive()

    def _grow(self, state: Any) -> None:
        if self._take_index is None and self.kind == "element":
            self._layout(state)
        n = max(16, 2 * len(self._held_t))
        r = self._held
        t, buf, u, g = self._held_t, self._held_buf, self._held_u, self._held_g
        self._held_t = np.empty(n)
        self._held_t[:r] = t[:r]
        if self.kind == "element":
            self._held_buf = np.empty((n, len(self._buf)))
            self._held_buf[:r] = buf[:r]
            self._held_u, self._held_g = np.zeros((n, 3)), np.zeros(n)
        else:
            self._held_u, self._held_g = np.empty((n, 3)), np.empty(n)
            self._held_u[:r], self._held_g[:r] = u[:r], g[:r]
            self._held_buf = np.zeros((n, 1))

    def _draws(self, k: int) -> tuple[np.ndarray, np.ndarray, int]:
        """The next ``k`` rows of the members' draws: ``(normals, uniforms, first row)``, the
        block itself when they fit in it."""
        i = self._i
        if i + k <= _BLOCK:
            self._i = i + k
            return self._norm, self._unif, i
        norm, unif = np.empty((k, len(self.members))), np.empty((k, len(self.members), 3))
        for r in range(k):
            norm[r], unif[r] = self._row()
        return norm, unif, 0

    def flush(self) -> MeasurementBlock | None:
        """The samples held (:meth:`hold`), in time order and each time's in member order, as
        one MeasurementBlock (one compiled call: _rows_kernel); None if none is held."""
        k = self._held
        if k == 0:
            return None
        if CHANGES[0] != self._changes_seen and (
            tuple(i.version for i in self._inputs) != self._versions
        ):
            raise RuntimeError(f"{self.name}: a fault input changed while samples were held")
        self._held = 0
        m = len(self.members)
        norm, unif, i0 = self._draws(k)
        t_rows = self._held_t
        out = np.empty((3, k * m))
        _rows_kernel(
            k, i0, self.kind != "element", self._held_buf, self._take_index, self._held_u,
            self._held_g, self._faces, self._cos_fov_k, self._noise_sigma, norm, unif, t_rows,
            self._t0, self._sf, self._bias, self._drift, self._drift_t0, self._spike_p,
            self._spike_mag, self._lsb, self._lo, self._hi, self._stuck, self._last,
            self._has_last, self._latency, out,
        )  # fmt: skip
        t, avail, x = out[0], out[1], out[2:3].T
        x.setflags(write=False)  # the reports are views of it
        if self._any_drop:
            keep = (unif[i0 : i0 + k, :, 0] >= self._dropout).reshape(-1)
            idx = np.flatnonzero(keep).tolist()
            names, covs = self._names * k, self._covs * k
            kept = x[keep]
            kept.setflags(write=False)
            return MeasurementBlock(
                t[keep],
                tuple(names[j] for j in idx),
                kept,
                tuple(covs[j] for j in idx),
                avail[keep],
                np.ones(len(idx), dtype=bool),
            )
        t_first, t_last = float(t_rows[0]), float(t_rows[k - 1])
        span = (t_first + self._latency_min, t_last + self._latency_max)  # (monotonic rounding)
        if k == 1:
            return MeasurementBlock(t, self._names, x, self._covs, avail, self._valid, span)
        valid = np.ones(k * m, dtype=bool)
        return MeasurementBlock(t, self._names * k, x, self._covs * k, avail, valid, span)

    def sample(self, state: Any, t_s: float) -> list[Measurement]:
        """Every member's sample at ``t_s`` (those reported: dropouts left out), in order."""
        return list(self.sample_block(state, t_s))

    def set_t0(self, t0_s: float) -> None:
        """Start of the run (drift_start_s counts from it), as SensorSuite sets it on sensors."""
        self._t0 = t0_s

    def __repr__(self) -> str:
        return f"ScalarGroup({self._names!r}, period_s={self.period_s})"
