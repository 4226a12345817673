"""Measurement functions h(x): pure and noise-free (sensor noise is added in ``sim`` sensors).

The truth sensors call them on the true state and add noise; the onboard filters call them on
their estimate and use the Jacobians. Paper: sec:attitude-lf (star tracker, gyro and sun sensor
feed attitude estimation) and the navigation section's "Instrument and measurement models for
orbit determination" (radiometric range and Doppler from a ground station, optical line of sight
to the small body).

Not here: solar-array current and voltage (the power model, eq:power-solar-lf, gives them) and
C/N0 or data rate (the communications model, eq:carrier-to-noise).

Frames and conventions are those of :mod:`sim.models.frames` and :mod:`sim.models.quaternion`:
``q_i_b`` with ``v_i = R_i_b v_b``; a sensor frame ``s`` mounted on the body is given by
``q_b_s`` (``v_b = R_b_s v_s``). Positions and velocities passed together must share one origin
(for example all Sun-centred, or all solar-system-barycentric) and inertial axes.

Attitude Jacobians are with respect to a small rotation ``phi_b`` in body axes with
``q_true = q_ref (x) exp(phi_b)``, the error of :func:`sim.models.quaternion.error_rotvec` and of
a multiplicative EKF. Then ``v_b,true = exp(-phi_b^x) v_b,ref ~ v_b + v_b^x phi_b``, so
``d v_b / d phi_b = v_b^x``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from sim.models import portable
from sim.models import quaternion as Q
from sim.models.constants import C_M_S

_UNIT_TOL = 1e-6
#: Slack on cone tests so that an angle exactly on the edge (60 deg for a 60 deg cone) is inside
#: despite rounding of the cosine.
_CONE_EPS = 1e-12


def _vec(name: str, x, n: int) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    if not math.isfinite(float(a.sum())):
        raise ValueError(f"{name} must be finite, got {a}")
    return a


def _unit_vec(name: str, x) -> np.ndarray:
    a = _vec(name, x, 3)
    n = portable.norm(a)
    if abs(n - 1.0) > _UNIT_TOL:
        raise ValueError(f"{name} must be a unit vector (|norm - 1| <= 1e-6), norm is {n}")
    return a


def _norm_nonzero(name: str, d: np.ndarray) -> float:
    n = portable.norm(d)
    if n == 0.0:
        raise ValueError(f"{name} is zero: the two positions coincide")
    return n


def _half_angle(name: str, angle: float, max_rad: float = math.pi) -> float:
    a = float(angle)
    if not (0.0 < a <= max_rad):
        raise ValueError(f"{name} must be in (0, {max_rad:.6g}] rad, got {angle!r}")
    return a


# --- attitude sensors ----------------------------------------------------------------------


def star_tracker_quat(q_i_b: np.ndarray, q_b_st: np.ndarray = Q.IDENTITY) -> np.ndarray:
    """Attitude ``q_i_st`` reported by a star tracker mounted at ``q_b_st`` (properised).

    ``R_i_st = R_i_b R_b_st``, i.e. ``q_i_st = q_i_b (x) q_b_st``. With the identity mount the
    tracker reports ``q_i_b`` itself.
    """
    q = _vec("q_i_b", q_i_b, 4)
    m = _vec("q_b_st", q_b_st, 4)
    if m[3] == 1.0 and not m[:3].any():  # identity mount: skip the product
        return Q.normalize(q)
    return Q.normalize(Q.multiply(q, m))


def sun_in_exclusion_cone(
    u_sun_b: np.ndarray, boresight_b: np.ndarray, half_angle_rad: float
) -> bool:
    """True when the Sun is within ``half_angle_rad`` of a sensor boresight (tracker blinded).

    ``u_sun_b``: unit vector spacecraft -> Sun, body axes. ``boresight_b``: unit boresight, body.
    """
    u = _unit_vec("u_sun_b", u_sun_b)
    b = _unit_vec("boresight_b", boresight_b)
    a = _half_angle("half_angle_rad", half_angle_rad)
    return bool(portable.dot(u, b) >= math.cos(a) - _CONE_EPS)


def gyro_rate(omega_b: np.ndarray, bias_b: np.ndarray) -> np.ndarray:
    """Rate-gyro output [rad/s], body axes (identity mount): ``omega_meas = omega_b + bias_b``.

    Angle random walk and bias random walk are the sensor's noise, added in ``sim``.
    """
    return _vec("omega_b", omega_b, 3) + _vec("bias_b", bias_b, 3)


def sun_sensor_cosine(
    u_sun_b: np.ndarray, normal_b: np.ndarray, fov_half_angle_rad: float
) -> float:
    """Coarse (cosine) sun sensor output [-]: ``cos(angle(u_sun, n))`` inside its FOV, else 0.

    ``u_sun_b``: unit spacecraft -> Sun, body axes. ``normal_b``: unit sensor normal, body axes.
    ``fov_half_angle_rad`` in (0, pi/2]: a sun at exactly the edge is inside. The output is the
    photocell current normalised to its value with the Sun on the normal (Lambert's cosine law).
    """
    u = _unit_vec("u_sun_b", u_sun_b)
    n = _unit_vec("normal_b", normal_b)
    fov = _half_angle("fov_half_angle_rad", fov_half_angle_rad, math.pi / 2.0)
    c = portable.dot(u, n)
    return c if c >= math.cos(fov) - _CONE_EPS else 0.0


def _normals(normals_b) -> np.ndarray:
    N = np.asarray(normals_b, dtype=float)
    if N.ndim != 2 or N.shape[1] != 3:
        raise ValueError(f"normals_b must have shape (k, 3), got {N.shape}")
    if not np.all(np.abs(portable.rowdot(N, N) - 1.0) <= 2.0 * _UNIT_TOL):
        raise ValueError("normals_b rows must be finite unit vectors")
    return N


def _lit(N: np.ndarray, u: np.ndarray, fov_half_angle_rad: float) -> tuple[np.ndarray, np.ndarray]:
    fov = _half_angle("fov_half_angle_rad", fov_half_angle_rad, math.pi / 2.0)
    c = portable.matvec(N, u)
    return c, c >= math.cos(fov) - _CONE_EPS


def sun_sensors_cosine(
    u_sun_b: np.ndarray, normals_b: np.ndarray, fov_half_angle_rad: float
) -> np.ndarray:
    """Outputs (k,) of ``k`` cosine sun sensors (6, one per face, by default), see above.

    ``normals_b``: (k, 3) unit normals, body axes.
    """
    c, lit = _lit(_normals(normals_b), _unit_vec("u_sun_b", u_sun_b), fov_half_angle_rad)
    return np.where(lit, c, 0.0)


def sun_sensors_jacobian(
    u_sun_b: np.ndarray, normals_b: np.ndarray, fov_half_angle_rad: float
) -> np.ndarray:
    """Jacobian (k, 3) of :func:`sun_sensors_cosine` wrt the body attitude error ``phi_b``.

    ``y_k = n_k . u_b`` with ``u_b(phi) ~ u_b + u_b^x phi`` (module docstring), so
    ``dy_k/dphi = n_k^T u_b^x = (n_k x u_b)^T`` for a lit sensor, and 0 for a dark one (the output
    is flat there; at the FOV edge it is discontinuous and no Jacobian exists).
    """
    N = _normals(normals_b)
    u = _unit_vec("u_sun_b", u_sun_b)
    _, lit = _lit(N, u, fov_half_angle_rad)
    # n x u for all rows at once (written out: np.cross costs ~40 us on small arrays).
    H = np.column_stack(
        (
            N[:, 1] * u[2] - N[:, 2] * u[1],
            N[:, 2] * u[0] - N[:, 0] * u[2],
            N[:, 0] * u[1] - N[:, 1] * u[0],
        )
    )
    H[~lit] = 0.0
    return H


def sun_vector_b(q_i_b: np.ndarray, r_sc_sun_i: np.ndarray) -> np.ndarray:
    """Unit vector from the spacecraft to the Sun, body axes.

    ``r_sc_sun_i``: spacecraft position from the Sun [m], inertial. ``u_sun_b = R_i_b^T (-r/|r|)``.
    """
    r = _vec("r_sc_sun_i", r_sc_sun_i, 3)
    n = _norm_nonzero("r_sc_sun_i", r)
    return portable.matTvec(Q.to_matrix(_vec("q_i_b", q_i_b, 4)), r * (-1.0 / n))


def wheel_speed(wheel_speeds_rad_s: np.ndarray) -> np.ndarray:
    """Wheel tachometers [rad/s]: each wheel's speed relative to the body (a copy)."""
    w = np.array(wheel_speeds_rad_s, dtype=float).reshape(-1)
    if not np.all(np.isfinite(w)):
        raise ValueError(f"wheel_speeds_rad_s must be finite, got {w}")
    return w


# --- radiometric navigation ----------------------------------------------------------------

Trajectory = Callable[[float], np.ndarray]


def light_time_range(
    r_tx_at: Trajectory,
    t_rx_s: float,
    r_rx_at: Trajectory,
    tol_s: float = 1e-9,
    max_iter: int = 20,
) -> tuple[float, float]:
    """One-way light-time solution: ``(range_m, t_tx_s)``.

    Solves ``|r_rx(t_rx) - r_tx(t_tx)| = c (t_rx - t_tx)`` by fixed-point iteration on the light
    time (Newtonian; Moyer 2000, JPL DESCANSO Monograph 2, ch. 8; Montenbruck & Gill 2000,
    sec. 6.2.2). ``r_tx_at``/``r_rx_at`` map a time [s] to a position [m] (same origin, inertial
    axes): for a downlink the spacecraft transmits and the station receives. The iteration
    contracts by about |v|/c ~ 1e-4 per step, so stopping when a step changes the light time by
    ``tol_s`` leaves an error of about ``tol_s |v|/c``: 1e-13 s (3e-5 m) at the default 1e-9 s.
    A tighter ``tol_s`` can fail: near t = 1e9 s a time resolves only to ~1.2e-7 s, in which
    the Earth moves 3.6 mm, so the light time jitters at 1e-11 s (a 1e-11 s default failed in
    about 1 in 10^4 calls). Relativistic (Shapiro) delay and media delays are not modelled.
    ``range_m`` is the geometric distance between the two events.
    """
    t_rx = float(t_rx_s)
    if not math.isfinite(t_rx):
        raise ValueError(f"t_rx_s must be finite, got {t_rx_s!r}")
    r_rx = _vec("r_rx_at(t_rx_s)", r_rx_at(t_rx), 3)
    tau = 0.0
    for _ in range(max_iter):
        d = r_rx - _vec("r_tx_at(t)", r_tx_at(t_rx - tau), 3)
        rho = _norm_nonzero("transmitter-receiver separation", d)
        tau_new = rho / C_M_S
        if abs(tau_new - tau) <= tol_s:
            return rho, t_rx - tau_new
        tau = tau_new
    raise ValueError(
        f"light-time iteration did not converge to tol_s={tol_s} in max_iter={max_iter} "
        "(is a trajectory moving near the speed of light?)"
    )


def _leg_rate(r_R, v_R, r_T, v_T) -> float:
    """d(rho)/d(t_R) of one light-time leg: ``n.(v_R - v_T) / (1 - n.v_T / c)``."""
    d = r_R - r_T
    n = d / _norm_nonzero("leg", d)
    return portable.dot(n, v_R - v_T) / (1.0 - portable.dot(n, v_T) / C_M_S)


def two_way_range_and_rate(
    r_sc_at: Trajectory,
    v_sc_at: Trajectory,
    t_rx_s: float,
    r_gs_at: Trajectory,
    v_gs_at: Trajectory,
    tol_s: float = 1e-9,
) -> tuple[float, float, float, float]:
    """Two-way range and range-rate with light time: ``(range_m, range_rate_m_s, t_bounce_s, t_tx_s)``.

    The station transmits at ``t_tx``, the spacecraft transponds at ``t_bounce``, the same station
    receives at ``t_rx_s``. ``range_m = (rho_up + rho_down) / 2`` (half the round-trip light path)
    and ``range_rate_m_s`` is its derivative wrt the reception time, chaining the two legs'
    rates ``d rho / d t_R = n.(v_R - v_T) / (1 - n.v_T/c)`` (Moyer 2000, ch. 13, Newtonian part).
    Positive when receding. Callables give position [m] / velocity [m/s] at a time [s].
    """
    rho_dn, t_b = light_time_range(r_sc_at, t_rx_s, r_gs_at, tol_s)
    rho_up, t_tx = light_time_range(r_gs_at, t_b, r_sc_at, tol_s)
    t_rx = float(t_rx_s)
    r_sc_b = _vec("r_sc_at(t_bounce)", r_sc_at(t_b), 3)
    v_sc_b = _vec("v_sc_at(t_bounce)", v_sc_at(t_b), 3)
    rate_dn = _leg_rate(
        _vec("r_gs_at(t_rx)", r_gs_at(t_rx), 3),
        _vec("v_gs_at(t_rx)", v_gs_at(t_rx), 3),
        r_sc_b,
        v_sc_b,
    )
    dtb_dtrx = 1.0 - rate_dn / C_M_S
    rate_up = _leg_rate(
        r_sc_b,
        v_sc_b,
        _vec("r_gs_at(t_tx)", r_gs_at(t_tx), 3),
        _vec("v_gs_at(t_tx)", v_gs_at(t_tx), 3),
    )
    return 0.5 * (rho_up + rho_dn), 0.5 * (rate_up * dtb_dtrx + rate_dn), t_b, t_tx


def range_and_rate(
    r_sc_i: np.ndarray, v_sc_i: np.ndarray, r_gs_i: np.ndarray, v_gs_i: np.ndarray
) -> tuple[float, float]:
    """Instantaneous geometric range [m] and range-rate [m/s] (no light time).

    ``rho = |r_sc - r_gs|``, ``rho_dot = (r_sc - r_gs).(v_sc - v_gs) / rho``: positive when
    receding. All four vectors share one origin and inertial axes.
    """
    r_sc, r_gs = _vec("r_sc_i", r_sc_i, 3), _vec("r_gs_i", r_gs_i, 3)
    _norm_nonzero("r_sc_i - r_gs_i", r_sc - r_gs)
    out = range_and_rate_rows(
        r_sc[None, :], _vec("v_sc_i", v_sc_i, 3)[None, :], r_gs, _vec("v_gs_i", v_gs_i, 3)
    )[0]
    return float(out[0]), float(out[1])


def range_and_rate_rows(
    r_sc_i: np.ndarray, v_sc_i: np.ndarray, r_gs_i: np.ndarray, v_gs_i: np.ndarray
) -> np.ndarray:
    """:func:`range_and_rate` of N states at once, unchecked (the kernel behind it, for sigma
    points): ``r_sc_i``, ``v_sc_i`` (N, 3), the station's (3,) -> (N, 2) [m, m/s]."""
    d = r_sc_i - r_gs_i
    rho = np.sqrt(portable.rowdot(d, d))
    return np.column_stack((rho, portable.rowdot(d, v_sc_i - v_gs_i) / rho))


def range_and_rate_jacobian(
    r_sc_i: np.ndarray, v_sc_i: np.ndarray, r_gs_i: np.ndarray, v_gs_i: np.ndarray
) -> np.ndarray:
    """Jacobian (2, 6) of :func:`range_and_rate` wrt the spacecraft state ``[r_sc_i, v_sc_i]``.

    With ``u = d/rho``: ``d rho/dr = u^T``, ``d rho/dv = 0``,
    ``d rho_dot/dr = (dv - rho_dot u)^T / rho``, ``d rho_dot/dv = u^T``.
    """
    d = _vec("r_sc_i", r_sc_i, 3) - _vec("r_gs_i", r_gs_i, 3)
    dv = _vec("v_sc_i", v_sc_i, 3) - _vec("v_gs_i", v_gs_i, 3)
    rho = _norm_nonzero("r_sc_i - r_gs_i", d)
    u = d / rho
    rho_dot = portable.dot(u, dv)
    H = np.zeros((2, 6))
    H[0, :3] = u
    H[1, :3] = (dv - rho_dot * u) / rho
    H[1, 3:] = u
    return H


# --- optical navigation --------------------------------------------------------------------


def _R_cam_i(q_i_b: np.ndarray, q_b_cam: np.ndarray | None) -> np.ndarray:
    R_i_cam = Q.to_matrix(_vec("q_i_b", q_i_b, 4))
    if q_b_cam is not None:
        R_i_cam = portable.matmul(R_i_cam, Q.to_matrix(_vec("q_b_cam", q_b_cam, 4)))
    return R_i_cam.T


def line_of_sight_b(
    r_sc_i: np.ndarray, r_target_i: np.ndarray, q_i_b: np.ndarray, q_b_cam: np.ndarray | None = None
) -> np.ndarray:
    """Unit line of sight from the spacecraft to the target (small body), camera axes.

    ``los_cam = R_b_cam^T R_i_b^T (r_target - r_sc)/|r_target - r_sc|``. ``q_b_cam`` is the camera
    mount; ``None`` (identity) makes camera axes = body axes, hence the name. Positions share one
    origin, inertial axes. Aberration and light time (~1 ms at 300 km) are neglected.
    """
    r_t, r_sc = _vec("r_target_i", r_target_i, 3), _vec("r_sc_i", r_sc_i, 3)
    _norm_nonzero("r_target_i - r_sc_i", r_t - r_sc)
    return line_of_sight_rows(r_sc[None, :], r_t[None, :], _R_cam_i(q_i_b, q_b_cam).T)[0]


def line_of_sight_rows(
    r_sc_i: np.ndarray, r_target_i: np.ndarray, R_i_cam: np.ndarray
) -> np.ndarray:
    """:func:`line_of_sight_b` of N states at once, unchecked (the kernel behind it, for sigma
    points): ``r_sc_i``, ``r_target_i`` (N, 3), ``R_i_cam`` (3, 3) the camera-to-inertial matrix
    -> (N, 3) unit lines of sight in camera axes (rows ``d/|d| @ R_i_cam``)."""
    d = r_target_i - r_sc_i
    return portable.matmul(d / np.sqrt(portable.rowdot(d, d))[:, None], R_i_cam)


def line_of_sight_jacobian_position(
    r_sc_i: np.ndarray, r_target_i: np.ndarray, q_i_b: np.ndarray, q_b_cam: np.ndarray | None = None
) -> np.ndarray:
    """Jacobian (3, 3) of :func:`line_of_sight_b` wrt ``r_sc_i`` [1/m].

    ``d(d/|d|)/dd = (I - u u^T)/|d|`` and ``dd/dr_sc = -I``, so ``-R_cam_i (I - u u^T)/|d|``.
    Rank 2 (a unit vector has two degrees of freedom): a filter should use two components or
    a projected 2x2 noise.
    """
    d = _vec("r_target_i", r_target_i, 3) - _vec("r_sc_i", r_sc_i, 3)
    n = _norm_nonzero("r_target_i - r_sc_i", d)
    u = d / n
    return portable.matmul(_R_cam_i(q_i_b, q_b_cam), (np.outer(u, u) - np.eye(3)) / n)


def in_camera_fov(los_cam: np.ndarray, boresight_cam: np.ndarray, half_angle_rad: float) -> bool:
    """True when the unit line of sight is within ``half_angle_rad`` of the camera boresight."""
    u = _unit_vec("los_cam", los_cam)
    b = _unit_vec("boresight_cam", boresight_cam)
    a = _half_angle("half_angle_rad", half_angle_rad)
    return bool(portable.dot(u, b) >= math.cos(a) - _CONE_EPS)


__all__ = [
    "gyro_rate",
    "in_camera_fov",
    "light_time_range",
    "line_of_sight_b",
    "line_of_sight_jacobian_position",
    "range_and_rate",
    "range_and_rate_jacobian",
    "star_tracker_quat",
    "sun_in_exclusion_cone",
    "sun_sensor_cosine",
    "sun_sensors_cosine",
    "sun_sensors_jacobian",
    "sun_vector_b",
    "two_way_range_and_rate",
    "wheel_speed",
]
