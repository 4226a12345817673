"""Attitude sensors: star tracker, rate gyro (Farrenkopf), coarse sun sensors, wheel tachometers.

Truth functions are those of :mod:`sim.models.measurements` (star_tracker_quat, gyro_rate,
sun_sensor_cosine, wheel_speed), written out inline on the hot path; tests pin each sensor with
its noise switched off to the matching h(x). Paper: sec:attitude-lf (star tracker, gyro and sun
sensors feed attitude estimation; gyro integration eq:att-integrate-lf).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from sim.models import portable
from sim.models import quaternion as Q
from sim.models.design import SUN_SENSOR_NORMALS_B
from sim.sensors.base import Sensor, qexp, qmul, qnormalize, qrotate_matrix
from sim.sensors.config import GyroConfig, StarTrackerConfig, SunSensorsConfig, WheelTachConfig

__all__ = ["SUN_SENSOR_FACES", "Gyro", "StarTracker", "SunSensor", "WheelTachometer"]

_RPM = 2.0 * math.pi / 60.0  # rad/s per rpm

#: Sun-sensor face names and their body-axis normals: the design's (sim.models.design).
SUN_SENSOR_FACES: dict[str, tuple[float, float, float]] = SUN_SENSOR_NORMALS_B


class StarTracker(Sensor):
    """Star tracker: measured attitude ``q_i_st`` (scalar-last, properised), sensor axes.

    ``q_meas = q_i_b (x) q_b_st (x) exp(misalignment_rotvec) (x) exp(phi)`` with the error
    ``phi = bias + drift + noise`` in sensor axes, noise ``N(0, diag(c^2, c^2, a^2))`` (``c``
    cross-boresight, ``a`` about the boresight = sensor z). ``cov`` is that 3x3 (nominal).
    ``misalignment_rotvec`` is a mounting error the onboard software does not know, so the
    reported attitude is of the actual sensor frame.

    Blinding: when the Sun is within the exclusion half-angle of the (actual) boresight, or the
    ``loss_of_track`` input is True, the Measurement is still produced but with ``valid=False``
    (the tracker reports itself invalid; its value is then not to be used).
    Pipeline quantities (bias, drift, spike_magnitude) are rotation vectors [rad], sensor axes.
    """

    kind = "sensor:star_tracker"
    attitude_only = True  # reads q_i_b and u_sun_b

    def __init__(self, name: str, config: StarTrackerConfig, rng: np.random.Generator) -> None:
        sig = np.array([config.sigma_cross_rad, config.sigma_cross_rad, config.sigma_about_rad])
        super().__init__(
            name,
            rng,
            period_s=config.period_s,
            latency_s=config.latency_s,
            size=3,
            n_normals=3,
            cov=np.diag(sig**2),
            extra_inputs={"misalignment_rotvec": np.zeros(3), "loss_of_track": False},
        )
        self.config = config
        self._sigma = sig
        self._q_b_st = qnormalize(np.array(config.q_b_st, dtype=float))
        self._cos_excl = math.cos(math.radians(config.exclusion_half_angle_deg))
        self._set_mount(self._q_b_st)
        self._mis_obj = self.inputs.get("misalignment_rotvec")
        self._q_true = self._q_b_st

    def _set_mount(self, q_b_st: np.ndarray) -> None:
        self._q_mount = q_b_st
        self._boresight_b = qrotate_matrix(q_b_st)[:, 2].copy()

    def _truth(self, state: Any, t_s: float, gap: int, normals: np.ndarray, ns: float):
        mis = self.inputs._values["misalignment_rotvec"]
        if mis is not self._mis_obj:  # recompute the mount only when the input changes
            self._mis_obj = mis
            phi = np.array(mis, dtype=float).reshape(3)
            self._set_mount(qnormalize(qmul(self._q_b_st, qexp(phi))))
        self._q_true = qmul(np.asarray(state.q_i_b, dtype=float), self._q_mount)
        ux, uy, uz = np.asarray(state.u_sun_b, dtype=float).tolist()
        bx, by, bz = self._boresight_b.tolist()
        blinded = ux * bx + uy * by + uz * bz >= self._cos_excl - 1e-12
        valid = not (blinded or self.inputs._values["loss_of_track"])
        return np.zeros(3), (ns * self._sigma) * normals, valid

    def _output(self, x: np.ndarray) -> np.ndarray:
        out = np.empty((1, 4))  # the kernel of sample_rows, so that both give the same bits
        Q.perturb_rows_kernel(self._q_true.reshape(1, 4), x.reshape(1, 3), out)
        return out[0]

    def _rows(
        self,
        q_rows: np.ndarray,
        omega_rows: np.ndarray,
        times: list[float],
        state: Any,
        u_sun_rows: np.ndarray | None = None,
    ):
        """:meth:`sample` at ``times`` with the attitudes ``q_rows`` (k, 4), scalar-last
        ``q_i_b`` (sim.models.quaternion), and the rest of ``state`` (the Sun direction) as
        now: the pipeline vectorised over the rows and the output quaternions in one compiled
        pass, the same bits as sample by sample (Sensor.sample_rows). None with a stuck input
        (then sample by sample)."""
        v = self.inputs._values
        if v["stuck"]:
            return None
        k = len(times)
        normals, unif = self._draws.take(k)
        self.n_samples += k
        self._last_t = times[-1]
        ns = float(v["noise_scale"])
        mis = v["misalignment_rotvec"]
        if mis is not self._mis_obj:  # as _truth: the mount only when the input changes
            self._mis_obj = mis
            phi = np.array(mis, dtype=float).reshape(3)
            self._set_mount(qnormalize(qmul(self._q_b_st, qexp(phi))))
        q_true = np.empty((k, 4))  # q_i_b (x) q_b_st, row by row
        Q.multiply_rows_kernel(q_rows, self._q_mount, q_true)
        bx, by, bz = self._boresight_b.tolist()
        if u_sun_rows is None:  # one Sun direction for all rows (as _truth, sample by sample)
            ux, uy, uz = np.asarray(state.u_sun_b, dtype=float).tolist()
            blinded = ux * bx + uy * by + uz * bz >= self._cos_excl - 1e-12
            valid = not (blinded or v["loss_of_track"])
        else:  # each row's (the same expression, row by row)
            u = u_sun_rows
            blinded = u[:, 0] * bx + u[:, 1] * by + u[:, 2] * bz >= self._cos_excl - 1e-12
            valid = ~blinded & (not v["loss_of_track"])
        noise = (ns * self._sigma) * normals
        x = self._finish_rows(np.zeros((k, 3)), noise, unif, np.array(times), v)
        outs = np.empty((k, 4))
        Q.perturb_rows_kernel(q_true, x, outs)
        outs.setflags(write=False)  # the reports are views of it
        self._q_true = q_true[-1]
        self._last_value = outs[-1]
        return outs, valid, unif[:, 0] >= v["dropout_prob"]

    @property
    def boresight_b(self) -> np.ndarray:
        """Actual boresight, body axes (including any misalignment input)."""
        return self._boresight_b.copy()


class Gyro(Sensor):
    """Three-axis rate gyro [rad/s], body axes, with Farrenkopf's noise model.

    Discrete form over a sample interval ``dt`` (Farrenkopf 1978, AIAA J. Guidance Control 1(4);
    Crassidis & Junkins 2012, 2nd ed., sec. 7.2; Markley & Crassidis 2014, sec. 6.4)::

        omega_meas(k+1) = omega(k+1) + (b(k+1) + b(k)) / 2 + sqrt(sigma_v^2/dt + sigma_u^2 dt/12) N_v
        b(k+1)          = b(k) + sigma_u sqrt(dt) N_u

    ``sigma_v`` is the angle random walk [rad/sqrt(s)] and ``sigma_u`` the rate (bias) random walk
    [rad/s^1.5]; ``noise_scale`` multiplies both. The Allan deviation of the output is
    ``sigma_v / sqrt(tau)`` (slope -1/2) at short ``tau`` and ``sigma_u sqrt(tau/3)`` (slope +1/2)
    at long ``tau`` (IEEE Std 952-1997, Annex C); see :mod:`sim.sensors.allan`.
    After a gap of ``g`` periods (the suite skipped samples) the bias walks over ``g dt``.

    ``failed_axis`` input: -1 none; 0, 1 or 2: that axis's sense element is dead and its true rate
    reads zero, while the electronics still add that axis's bias and noise. The true bias is
    :attr:`bias_rad_s` (for the recorder; onboard software never sees it). Saturation at
    ``+/- max_rate_rad_s``; quantisation with ``lsb_rad_s`` if > 0.
    """

    kind = "sensor:gyro"
    attitude_only = True  # reads omega_b

    def __init__(self, name: str, config: GyroConfig, rng: np.random.Generator) -> None:
        dt = config.period_s
        self._sig_white = math.sqrt(
            config.sigma_v_rad_sqrt_s**2 / dt + config.sigma_u_rad_s1p5**2 * dt / 12.0
        )
        super().__init__(
            name,
            rng,
            period_s=dt,
            latency_s=config.latency_s,
            size=3,
            n_normals=6,
            cov=np.eye(3) * self._sig_white**2,
            lo=-config.max_rate_rad_s,
            hi=config.max_rate_rad_s,
            lsb=config.lsb_rad_s,
            extra_inputs={"failed_axis": -1},
        )
        self.config = config
        self._sig_u = config.sigma_u_rad_s1p5
        # Initial bias: the fixed part plus a random part drawn once from the gyro's generator
        # (before any block of sample draws, so it is part of the gyro's reproducible stream).
        b0 = np.array(config.initial_bias_rad_s, dtype=float)
        self._b = b0 + config.initial_bias_sigma_rad_s * rng.standard_normal(3)

    @property
    def bias_rad_s(self) -> np.ndarray:
        """The current true bias ``b(k)`` [rad/s] (truth, for the recorder)."""
        return self._b.copy()

    def _truth(self, state: Any, t_s: float, gap: int, normals: np.ndarray, ns: float):
        w = np.array(state.omega_b, dtype=float)
        axis = self.inputs._values["failed_axis"]
        if axis != -1:
            if axis not in (0, 1, 2):
                raise ValueError(f"{self.name}.failed_axis: must be -1, 0, 1 or 2, got {axis!r}")
            w[axis] = 0.0
        b_old = self._b
        step = ns * self._sig_u * math.sqrt(gap * self.period_s)
        b_new = b_old + step * normals[3:]
        self._b = b_new
        noise = 0.5 * (b_new + b_old) + (ns * self._sig_white) * normals[:3]
        return w, noise, True

    def _rows(
        self,
        q_rows: np.ndarray,
        omega_rows: np.ndarray,
        times: list[float],
        state: Any,
        u_sun_rows: np.ndarray | None = None,
    ):
        """:meth:`sample` at ``times`` (consecutive due samples) with the body rates
        ``omega_rows`` (k, 3) [rad/s, body axes] (``q_rows`` and ``state`` unused), in one
        vectorised pass: the same draws, the same bias walk (a running sum, as the
        sample-by-sample adds) and the same pipeline, so the same bits (Sensor.sample_rows).
        None with a stuck or failed-axis input (then sample by sample)."""
        v = self.inputs._values
        k = len(times)
        if v["stuck"] or v["failed_axis"] != -1:
            return None
        normals, unif = self._draws.take(k)
        self.n_samples += k
        t = np.array(times)
        last = math.nan if self._last_t is None else self._last_t
        self._last_t = times[-1]
        ns = float(v["noise_scale"])
        noise = np.empty((k, 3))
        b = self._b.copy()  # the walk's end, written by the kernel
        _gyro_noise_kernel(
            t, last, self.period_s, ns * self._sig_u, ns * self._sig_white, normals, b, noise
        )
        self._b = b
        values = self._finish_rows(np.array(omega_rows, dtype=float), noise, unif, t, v)
        values.setflags(write=False)  # the reports are views of it
        self._last_value = values[-1]
        return values, True, unif[:, 0] >= v["dropout_prob"]


@numba.njit(cache=True)
def _gyro_noise_kernel(t, last_t, period_s, sig_u, sig_white, normals, b, noise):
    """The gyro's noise over consecutive samples at ``t`` (Gyro._truth sample by sample, the
    same IEEE operations): the bias random walk over each gap (in whole periods since the last
    sample, 1 for the first: ``last_t`` NaN), its mean over the step plus white noise.
    ``sig_u``, ``sig_white``: the sigmas times the noise scale; ``b`` (3,): the bias, walked in
    place; result in ``noise`` (k, 3)."""
    prev = last_t
    for j in range(t.shape[0]):
        gap = 1.0 if math.isnan(prev) else max(1.0, np.rint((t[j] - prev) / period_s))
        prev = t[j]
        step = sig_u * math.sqrt(gap * period_s)
        for c in range(3):
            b_old = b[c]
            b[c] = b_old + step * normals[j, 3 + c]
            noise[j, c] = 0.5 * (b[c] + b_old) + sig_white * normals[j, c]


class SunSensor(Sensor):
    """One coarse (cosine) sun sensor, output in [0, 1] (see :class:`SunSensorsConfig`).

    True value ``cos(angle(u_sun_b, normal_b))`` inside the FOV cone (edge included), 0 outside
    or with no sunlight (``irradiance_w_m2 <= 0``): :func:`sim.models.measurements.sun_sensor_cosine`.
    White noise ``sigma_output`` while lit, none in the dark; saturated to [0, 1].
    """

    kind = "sensor:sun_sensor"
    #: Sampled in a suite with the other faces (sim.sensors.groups): the cosine on the normal.
    group_truth = "sun_cosine"

    def __init__(
        self,
        name: str,
        normal_b: tuple[float, float, float],
        config: SunSensorsConfig,
        rng: np.random.Generator,
    ) -> None:
        sig = config.sigma_output
        super().__init__(
            name,
            rng,
            period_s=config.period_s,
            latency_s=config.latency_s,
            size=1,
            n_normals=1,
            cov=np.array([[sig * sig]]),
            lo=0.0,
            hi=1.0,
        )
        self.config = config
        n = np.array(normal_b, dtype=float)
        self.normal_b = n / portable.norm(n)
        self._normal = tuple(self.normal_b.tolist())
        self._cos_fov = math.cos(math.radians(config.fov_half_angle_deg))
        self._sigma = sig

    def _truth(self, state: Any, t_s: float, gap: int, normals: np.ndarray, ns: float):
        ux, uy, uz = np.asarray(state.u_sun_b, dtype=float).tolist()
        nx, ny, nz = self._normal
        c = ux * nx + uy * ny + uz * nz
        if c >= self._cos_fov - 1e-12 and state.irradiance_w_m2 > 0.0:
            return c, ns * self._sigma * normals[0], True
        return 0.0, 0.0, True


class WheelTachometer(Sensor):
    """Tachometer of wheel ``index`` (0-based): speed relative to the body [rad/s].

    Truth :func:`sim.models.measurements.wheel_speed`; white noise ``sigma_rpm``; saturated at
    ``+/- max_speed_rpm``; quantised with ``lsb_rpm`` if > 0.
    """

    kind = "sensor:wheel_tach"
    #: Sampled in a suite with its neighbours (sim.sensors.groups): ``field[index]`` plus noise.
    group_truth = "element"
    field = "wheel_speeds_rad_s"

    def __init__(
        self, name: str, index: int, config: WheelTachConfig, rng: np.random.Generator
    ) -> None:
        sig = config.sigma_rpm * _RPM
        wmax = config.max_speed_rpm * _RPM
        super().__init__(
            name,
            rng,
            period_s=config.period_s,
            latency_s=config.latency_s,
            size=1,
            n_normals=1,
            cov=np.array([[sig * sig]]),
            lo=-wmax,
            hi=wmax,
            lsb=config.lsb_rpm * _RPM,
        )
        self.config = config
        self.index = int(index)
        self._sigma = sig

    def _truth(self, state: Any, t_s: float, gap: int, normals: np.ndarray, ns: float):
        w = float(state.wheel_speeds_rad_s[self.index])
        return w, ns * self._sigma * normals[0], True
