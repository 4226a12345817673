"""Navigation sensors: radiometric range and range-rate from the ground, optical line of sight.

Paper: navigation section, "Instrument and measurement models for orbit determination"
(radiometric tracking, Thornton & Border 2003; optical navigation, Owen 2011). Truth functions:
:func:`sim.models.measurements.two_way_range_and_rate` / :func:`range_and_rate` and
:func:`sim.models.measurements.line_of_sight_b` / :func:`in_camera_fov`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim.models import measurements as H
from sim.models import portable
from sim.models.constants import GM_SUN_M3_S2
from sim.sensors.base import Sensor, qexp, qnormalize, qrotate_matrix
from sim.sensors.config import NavCameraConfig, RadiometricConfig

__all__ = ["NavCamera", "Radiometric"]


def _sun_accel_jerk(r: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Point-mass solar acceleration ``a = -mu r/|r|^3`` and its rate ``j = da/dt``.

    ``j = -mu (v/|r|^3 - 3 r (r.v)/|r|^5)`` (differentiate ``a`` along the motion).
    """
    rn2 = portable.dot(r, r)
    rn = math.sqrt(rn2)
    k = -GM_SUN_M3_S2 / (rn2 * rn)
    return r * k, (v - r * (3.0 * portable.dot(r, v) / rn2)) * k


def _taylor(r: np.ndarray, v: np.ndarray, t0: float, a_extra: np.ndarray | None = None):
    """Position and velocity callables: third-order Taylor expansion about ``t0``, solar gravity
    plus a constant ``a_extra`` [m/s^2] (the thrust acting now).

    Truncation error over a light time ``tau`` of the Sun-only motion at 1 au: about
    ``n^4 r tau^4 / 24 < 1e-6 m`` in position and ``n^4 r tau^3 / 6 < 1e-8 m/s`` in velocity
    (mean motion ``n = 2e-7 rad/s``, ``tau = 500 s``).
    """
    a, j = _sun_accel_jerk(r, v)
    if a_extra is not None:
        a = a + a_extra

    def r_at(t: float) -> np.ndarray:
        d = t - t0
        return r + v * d + a * (0.5 * d * d) + j * (d * d * d / 6.0)

    def v_at(t: float) -> np.ndarray:
        d = t - t0
        return v + a * d + j * (0.5 * d * d)

    return r_at, v_at


def _thrust_accel_i(state: Any) -> np.ndarray | None:
    """The SEP thrust's acceleration now [m/s^2], inertial (None when not thrusting)."""
    f_b = getattr(state, "sep_thrust_b", None)
    if f_b is None or not np.any(f_b):
        return None
    return portable.matvec(qrotate_matrix(state.q_i_b), np.asarray(f_b, dtype=float)) / float(
        state.mass_kg
    )


class Radiometric(Sensor):
    """Two-way range [m] and range-rate [m/s] from a ground station, only during passes.

    value ``[range_m, range_rate_m_s]`` (range-rate positive when receding), cov
    ``diag(sigma_range^2, sigma_range_rate^2)``; ``t_s`` is the reception time at the station.

    Simplifications (documented; see :class:`sim.sensors.config.RadiometricConfig`):

    * the station is at the Earth's centre (``TruthState.r_earth_sun_i``, ``v_earth_sun_i``);
    * light time: the World gives only the current state, so the positions at the earlier events
      (spacecraft at bounce time ``t - tau``, station at transmit time ``t - 2 tau``, tau up to
      ~1000 s) come from a third-order Taylor expansion about ``t_s`` of the motion under the
      Sun's point mass: ``r(t - tau) = r - v tau + a tau^2/2 - j tau^3/6``. Its truncation error
      is below 1e-6 m and 1e-8 m/s (:func:`_taylor`); what it misses is any other acceleration
      ``a'`` but the SEP thrust, which is taken as constant over the light time at its value
      now: an error of about ``a' tau^2 / 2`` in range and ``a' tau`` in range-rate, e.g.
      ~25 m and 0.1 m/s at 1 au from the Earth for the SEP's 2e-4 m/s^2, only within one
      light time of a burn's start or end (the thrust of then differs from now's). The onboard
      orbit filter makes the same assumption (awareness.onboard.estimation.orbit).
      ``light_time="none"`` gives the instantaneous geometric range instead.
    * pass schedule: :meth:`RadiometricConfig.in_pass` (no elevation mask, no Earth rotation).
    """

    kind = "sensor:radiometric"

    def __init__(self, name: str, config: RadiometricConfig, rng: np.random.Generator) -> None:
        sig = np.array([config.sigma_range_m, config.sigma_range_rate_m_s])
        super().__init__(
            name,
            rng,
            period_s=config.period_s,
            latency_s=config.latency_s,
            size=2,
            n_normals=2,
            cov=np.diag(sig**2),
        )
        self.config = config
        self._sigma = sig

    def truth(self, state: Any, t_s: float) -> np.ndarray:
        """Noise-free ``[range_m, range_rate_m_s]`` at reception time ``t_s``."""
        r_sc = np.asarray(state.r_sc_sun_i, dtype=float)
        v_sc = np.asarray(state.v_sc_sun_i, dtype=float)
        r_gs = np.asarray(state.r_earth_sun_i, dtype=float)
        v_gs = np.asarray(state.v_earth_sun_i, dtype=float)
        if self.config.light_time == "none":
            rho, rate = H.range_and_rate(r_sc, v_sc, r_gs, v_gs)
        else:
            sc_r, sc_v = _taylor(r_sc, v_sc, t_s, _thrust_accel_i(state))
            gs_r, gs_v = _taylor(r_gs, v_gs, t_s)
            rho, rate, _, _ = H.two_way_range_and_rate(sc_r, sc_v, t_s, gs_r, gs_v)
        return np.array([rho, rate])

    def _truth(self, state: Any, t_s: float, gap: int, normals: np.ndarray, ns: float):
        if not self.config.in_pass(t_s):
            return None
        return self.truth(state, t_s), (ns * self._sigma) * normals, True


class NavCamera(Sensor):
    """Navigation camera: unit line of sight to the small body, camera axes (boresight +z).

    Reported only when the body is inside the FOV cone and the Sun is not (no image otherwise:
    ``sample`` returns None). ``u_meas = exp(phi^x) u_true`` with the error rotation
    ``phi = bias + drift + noise`` [rad], camera axes, noise ``N(0, sigma^2 I)``; to first order
    ``cov(u_meas) = sigma^2 (I - u u^T)`` (rank 2: the rotation about ``u`` does not move it).
    The reported ``cov`` is that, at the measured ``u``, plus ``(1e-3 sigma)^2 u u^T`` so that it
    is positive definite (a filter should still prefer two components or a projected 2x2).
    Aberration, light time (~1 ms) and the body's phase (centre-of-figure offset) are neglected.
    """

    kind = "sensor:nav_camera"

    def __init__(self, name: str, config: NavCameraConfig, rng: np.random.Generator) -> None:
        super().__init__(
            name,
            rng,
            period_s=config.period_s,
            latency_s=config.latency_s,
            size=3,
            n_normals=3,
            cov=None,
        )
        self.config = config
        self._sigma = config.sigma_rad
        self._R_b_cam = qrotate_matrix(qnormalize(np.array(config.q_b_cam, dtype=float)))
        self._cos_fov = math.cos(math.radians(config.fov_half_angle_deg))
        self._u_true = np.array([0.0, 0.0, 1.0])

    def truth(self, state: Any) -> np.ndarray:
        """Noise-free unit line of sight, camera axes (whether in view or not)."""
        d = np.asarray(state.r_sb_sun_i, dtype=float) - np.asarray(state.r_sc_sun_i, dtype=float)
        n = portable.norm(d)
        if n == 0.0:
            raise ValueError(f"{self.name}: spacecraft and small body positions coincide")
        R_i_cam = portable.matmul(qrotate_matrix(state.q_i_b), self._R_b_cam)
        return portable.matTvec(R_i_cam, d / n)

    def _truth(self, state: Any, t_s: float, gap: int, normals: np.ndarray, ns: float):
        u = self.truth(state)
        if u[2] < self._cos_fov - 1e-12:
            return None
        sun_cam = portable.matTvec(self._R_b_cam, np.asarray(state.u_sun_b, dtype=float))
        if sun_cam[2] >= self._cos_fov - 1e-12:
            return None
        self._u_true = u
        return np.zeros(3), (ns * self._sigma) * normals, True

    def _output(self, x: np.ndarray) -> np.ndarray:
        u = portable.matvec(qrotate_matrix(qexp(x)), self._u_true)
        return u / portable.norm(u)

    def _cov_of(self, value: np.ndarray) -> np.ndarray:
        uu = np.outer(value, value)
        s2 = self._sigma * self._sigma
        return s2 * (np.eye(3) - uu) + (1e-6 * s2) * uu
