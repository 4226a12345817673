"""Attitude guidance: eigen-axis slews and target-attitude builders (paper, sec:experiments).

The paper's onboard attitude guidance is "based on the eigen-axis method (Wertz 2012), where
quaternion multiplication is used to compute the unique rotation axis and angle for the minimum
path maneuver". Here:

* :class:`EigenAxisSlew`: rest-to-rest slew from ``q0`` to ``q_target`` about the single
  eigen-axis of ``q_err = conj(q0) (x) q_target`` (body axes of the start attitude; the axis is
  fixed in the body *and* in inertial space during the slew), with the angle following a
  bang-coast-bang (trapezoidal-rate) profile bounded by a maximum rate and a maximum angular
  acceleration (Wertz, Everett & Puschell 2011/2012, "Space Mission Engineering", sec. 19.1;
  Wie 2008, "Space Vehicle Dynamics and Control", sec. 7.3, eigen-axis rotation). The
  reference is ``q_ref(t) = q0 (x) exp(theta(t) e / 2)``, ``omega_ref = theta_dot e``,
  ``omega_dot_ref = theta_ddot e`` (body components of the reference frame; ``e`` is invariant
  under rotations about itself).
* :func:`align_attitude`: the two-vector (TRIAD) attitude that puts a primary body axis exactly
  on a primary inertial direction and a secondary body axis as close as possible to a
  secondary direction (Markley & Crassidis 2014, sec. 5.2.1; Wertz 1978, sec. 12.2). Used to
  point the camera at the small body, the antenna (body +x) at Earth, the SEP thrust axis along
  a delta-v, the arrays at the Sun.
* :func:`slew_limits`: rate and acceleration limits consistent with the reaction wheels'
  torque and momentum envelope.

Quaternions follow :mod:`sim.models.quaternion` (scalar last, ``q_i_b`` maps body to inertial).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from sim.models import quaternion as Q
from sim.models.frames import unit

_PARALLEL_SIN_TOL = 1e-9


def _vec3(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3-vector, got {x!r}")
    return a


def _quat(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (4,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite quaternion [x, y, z, w], got {x!r}")
    n = float(np.linalg.norm(a))
    if abs(n - 1.0) > 1e-6:
        raise ValueError(f"{name} must be a unit quaternion (|q| = 1 within 1e-6), got |q| = {n}")
    return Q.normalize(a)


def _positive(name: str, x: float) -> float:
    v = float(x)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {x!r}")
    return v


# --- compiled kernels ---------------------------------------------------------------------
# The slew reference is evaluated at every control step while a slew lasts (hours of a day),
# and the SCIENCE target (align_attitude) at every executive step: as numpy and scipy on
# 3-vectors they cost some 6 us and 250 us a call. The kernels are unchecked: the public
# functions validate once. The quaternion arithmetic is sim.models.quaternion's (multiply,
# from_rotvec, normalize with its tie-break) written out in scalar form, because a kernel cannot
# call those Python functions; awareness.onboard.flight_software fuses a copy of the reference
# into its control-step kernel (a numba kernel calling another module's kernels is not
# re-cached when that module changes). tests/test_fsw_kernels.py pins them to the originals.

#: Layout of EigenAxisSlew's kernel state (float64, see EigenAxisSlew._state).
SLEW_T0 = 0  # start time [s]
SLEW_ANGLE = 1  # slew angle [rad]
SLEW_ACCEL = 2  # max_accel_rad_s2
SLEW_T_ACC = 3  # t_acc_s
SLEW_T_COAST = 4  # t_coast_s
SLEW_PEAK = 5  # peak_rate_rad_s
SLEW_DURATION = 6  # duration_s
SLEW_END_TOL = 7  # _end_tol_s
SLEW_Q0 = 8  # q0 (4)
SLEW_AXIS = 12  # axis_b (3)
SLEW_Q_TARGET = 15  # q_target (4)
SLEW_STATE_SIZE = 19


@numba.njit(cache=True)
def _qnormalize(x, y, z, w):
    """Q.normalize: unit, scalar part >= 0; at w == 0 the first non-zero vector component > 0."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if w < 0.0:
        n = -n
    elif w == 0.0:
        first = x if x != 0.0 else (y if y != 0.0 else z)
        if first < 0.0:
            n = -n
    return x / n, y / n, z / n, w / n


@numba.njit(cache=True)
def slew_profile_kernel(state, t_s):
    """Angle [rad], rate [rad/s] and acceleration [rad/s^2] about the eigen-axis at ``t_s`` [s]
    (EigenAxisSlew.profile) from the slew's ``state`` (SLEW_* layout)."""
    t = t_s - state[SLEW_T0]
    a, ta, tc, w = state[SLEW_ACCEL], state[SLEW_T_ACC], state[SLEW_T_COAST], state[SLEW_PEAK]
    angle = state[SLEW_ANGLE]
    if t <= 0.0 or angle == 0.0:
        return 0.0, 0.0, 0.0
    if t < ta:
        return 0.5 * a * t * t, a * t, a
    theta_acc = 0.5 * a * ta * ta
    if t < ta + tc:
        return theta_acc + w * (t - ta), w, 0.0
    r = state[SLEW_DURATION] - t  # time to go
    if r > state[SLEW_END_TOL]:
        return angle - 0.5 * a * r * r, a * r, -a
    return angle, 0.0, 0.0


@numba.njit(cache=True)
def slew_reference_kernel(state, t_s, out):
    """EigenAxisSlew.reference at ``t_s`` [s] into ``out`` (10,): ``q_ref_i_b`` (4, scalar
    last), ``omega_ref_b`` [rad/s] and ``omega_dot_ref_b`` [rad/s^2] (reference body axes)."""
    theta, rate, accel = slew_profile_kernel(state, t_s)
    ex, ey, ez = state[SLEW_AXIS], state[SLEW_AXIS + 1], state[SLEW_AXIS + 2]
    if theta >= state[SLEW_ANGLE]:
        for i in range(4):
            out[i] = state[SLEW_Q_TARGET + i]
    else:
        # q0 (x) exp(theta e), normalised (Q.from_rotvec, Q.multiply, Q.normalize).
        x, y, z = theta * ex, theta * ey, theta * ez
        ang = math.sqrt(x * x + y * y + z * z)
        if ang < 1e-8:
            bx, by, bz, bw = _qnormalize(0.5 * x, 0.5 * y, 0.5 * z, 1.0 - ang * ang / 8.0)
        else:
            sa = math.sin(0.5 * ang) / ang
            bx, by, bz, bw = sa * x, sa * y, sa * z, math.cos(0.5 * ang)
        px, py = state[SLEW_Q0], state[SLEW_Q0 + 1]
        pz, pw = state[SLEW_Q0 + 2], state[SLEW_Q0 + 3]
        out[0], out[1], out[2], out[3] = _qnormalize(
            pw * bx + bw * px + py * bz - pz * by,
            pw * by + bw * py + pz * bx - px * bz,
            pw * bz + bw * pz + px * by - py * bx,
            pw * bw - px * bx - py * by - pz * bz,
        )
    out[4], out[5], out[6] = rate * ex, rate * ey, rate * ez
    out[7], out[8], out[9] = accel * ex, accel * ey, accel * ez


@numba.njit(cache=True)
def _triad(p, s, M):
    """Columns of ``M`` (3, 3): ``p``, ``t2 = p x s / |p x s|``, ``p x t2``; False when
    ``|p x s| < _PARALLEL_SIN_TOL`` (np.cross's component order)."""
    c0 = p[1] * s[2] - p[2] * s[1]
    c1 = p[2] * s[0] - p[0] * s[2]
    c2 = p[0] * s[1] - p[1] * s[0]
    n = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    if n < _PARALLEL_SIN_TOL:
        return False
    t0, t1, t2 = c0 / n, c1 / n, c2 / n
    M[0, 0], M[1, 0], M[2, 0] = p[0], p[1], p[2]
    M[0, 1], M[1, 1], M[2, 1] = t0, t1, t2
    M[0, 2] = p[1] * t2 - p[2] * t1
    M[1, 2] = p[2] * t0 - p[0] * t2
    M[2, 2] = p[0] * t1 - p[1] * t0
    return True


@numba.njit(cache=True)
def align_attitude_kernel(primary_b, primary_i, secondary_b, secondary_i, q):
    """TRIAD attitude of :func:`align_attitude` into ``q`` (4,) (``q_i_b``, scalar last,
    properised). Returns 0, or 10 + k / 20 + k when input k (0..3, in the order of the
    arguments) is not finite / zero, 30 / 31 when the secondary is parallel to the primary in
    body / inertial axes, 40 when ``R_i_b`` is not orthogonal to scipy's tolerance (the caller
    then converts it with scipy, whose orthogonalisation this kernel does not do).

    ``R_i_b = M_i M_b^T`` goes to a quaternion as scipy's Rotation.from_matrix does it (Markley
    2008, "Unit quaternion from rotation matrix", JGCD 31(2): the largest of the diagonal and
    the trace picks the formula), normalised, then Q.normalize'd."""
    V = np.empty((4, 3))
    given = (primary_b, primary_i, secondary_b, secondary_i)
    for k in range(4):
        v = given[k]
        n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        if not (math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])):
            return 10 + k
        if not math.isfinite(n) or n == 0.0:
            return 20 + k
        for i in range(3):
            V[k, i] = v[i] / n
    Mb = np.empty((3, 3))
    Mi = np.empty((3, 3))
    if not _triad(V[0], V[2], Mb):
        return 30
    if not _triad(V[1], V[3], Mi):
        return 31
    R = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            R[r, c] = Mi[r, 0] * Mb[c, 0] + Mi[r, 1] * Mb[c, 1] + Mi[r, 2] * Mb[c, 2]
    # scipy's test: R R^T close to I (atol 1e-12, rtol 1e-5); else it orthogonalises by SVD.
    for r in range(3):
        for c in range(3):
            g = R[r, 0] * R[c, 0] + R[r, 1] * R[c, 1] + R[r, 2] * R[c, 2]
            eye = 1.0 if r == c else 0.0
            if not abs(g - eye) <= 1e-12 + 1e-5 * eye:
                return 40
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    choice = 0
    best = R[0, 0]
    for i in range(1, 3):
        if R[i, i] > best:
            choice, best = i, R[i, i]
    if tr > best:
        choice = 3
    if choice != 3:
        i = choice
        j = (i + 1) % 3
        k = (j + 1) % 3
        q[i] = 1.0 - tr + 2.0 * R[i, i]
        q[j] = R[j, i] + R[i, j]
        q[k] = R[k, i] + R[i, k]
        q[3] = R[k, j] - R[j, k]
    else:
        q[0] = R[2, 1] - R[1, 2]
        q[1] = R[0, 2] - R[2, 0]
        q[2] = R[1, 0] - R[0, 1]
        q[3] = 1.0 + tr
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    q[0], q[1], q[2], q[3] = _qnormalize(q[0] / n, q[1] / n, q[2] / n, q[3] / n)
    return 0


@dataclass(frozen=True)
class EigenAxisSlew:
    """Rest-to-rest eigen-axis slew with a bang-coast-bang angle profile.

    ``q0`` start attitude ``q_i_b``; ``q_target`` final attitude; ``t0_s`` start time [s];
    ``max_rate_rad_s`` bound on ``|theta_dot|``; ``max_accel_rad_s2`` bound on ``|theta_ddot|``.

    Profile (angle ``theta_f`` = principal angle of ``q_err``, in [0, pi], so the path is the
    shortest): accelerate at ``a`` for ``t_acc``, coast at ``w_peak`` for ``t_coast``, decelerate
    for ``t_acc``. If ``theta_f >= w_max^2 / a`` then ``t_acc = w_max / a``,
    ``t_coast = theta_f / w_max - w_max / a`` (trapezoid); otherwise ``t_acc = sqrt(theta_f/a)``,
    ``t_coast = 0`` (triangle, peak rate ``sqrt(a theta_f) < w_max``). This is the time-optimal
    rest-to-rest profile about a fixed axis under those two bounds.

    Derived (read-only): ``axis_b`` (unit eigen-axis, zero for a null slew), ``angle_rad``,
    ``t_acc_s``, ``t_coast_s``, ``peak_rate_rad_s``, ``duration_s``.
    """

    q0: np.ndarray
    q_target: np.ndarray
    t0_s: float
    max_rate_rad_s: float
    max_accel_rad_s2: float
    axis_b: np.ndarray = field(init=False, repr=False)
    angle_rad: float = field(init=False)
    t_acc_s: float = field(init=False)
    t_coast_s: float = field(init=False)
    peak_rate_rad_s: float = field(init=False)
    duration_s: float = field(init=False)
    #: The slew for the kernels (SLEW_* layout), made once here: what the flight software's
    #: control-step kernel reads at every step of the slew.
    _state: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        q0 = _quat("q0", self.q0)
        qt = _quat("q_target", self.q_target)
        t0 = float(self.t0_s)
        if not math.isfinite(t0):
            raise ValueError(f"t0_s must be finite, got {self.t0_s!r}")
        w_max = _positive("max_rate_rad_s", self.max_rate_rad_s)
        a_max = _positive("max_accel_rad_s2", self.max_accel_rad_s2)
        phi = Q.to_rotvec(Q.multiply(Q.conjugate(q0), qt))  # eigen-axis times angle, [0, pi]
        angle = float(np.linalg.norm(phi))
        axis = phi / angle if angle > 0.0 else np.zeros(3)
        if angle == 0.0:
            t_acc = t_coast = peak = 0.0
        elif angle >= w_max * w_max / a_max:
            t_acc, peak = w_max / a_max, w_max
            t_coast = angle / w_max - t_acc
        else:
            t_acc = math.sqrt(angle / a_max)
            peak, t_coast = a_max * t_acc, 0.0
        s = object.__setattr__
        for name, value in (("q0", q0), ("q_target", qt), ("axis_b", axis)):
            value.setflags(write=False)
            s(self, name, value)
        s(self, "t0_s", t0)
        s(self, "max_rate_rad_s", w_max)
        s(self, "max_accel_rad_s2", a_max)
        s(self, "angle_rad", angle)
        s(self, "t_acc_s", t_acc)
        s(self, "t_coast_s", t_coast)
        s(self, "peak_rate_rad_s", peak)
        s(self, "duration_s", 2.0 * t_acc + t_coast)
        state = np.empty(SLEW_STATE_SIZE)
        state[:SLEW_Q0] = (t0, angle, a_max, t_acc, t_coast, peak, self.duration_s, self._end_tol_s)
        state[SLEW_Q0:SLEW_AXIS] = q0
        state[SLEW_AXIS:SLEW_Q_TARGET] = axis
        state[SLEW_Q_TARGET:] = qt  # writable, as every kernel argument (see control.py)
        s(self, "_state", state)

    def profile(self, t_s: float) -> tuple[float, float, float]:
        """Angle [rad], rate [rad/s] and acceleration [rad/s^2] about the eigen-axis at ``t_s``.

        Before ``t0_s`` the slew has not started (0, 0, 0); after the end it holds the final
        angle at rest.
        """
        t = float(t_s)
        if not math.isfinite(t - self.t0_s):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        return slew_profile_kernel(self._state, t)

    def reference(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q_ref_i_b, omega_ref_b, omega_dot_ref_b)`` at ``t_s`` for the tracking controller.

        ``omega_ref_b`` and ``omega_dot_ref_b`` are in the reference body axes (the frame of
        ``q_ref_i_b``), the convention of :class:`awareness.onboard.control.TrackingController`.
        """
        t = float(t_s)
        if not math.isfinite(t - self.t0_s):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        out = np.empty(10)
        slew_reference_kernel(self._state, t, out)
        return out[:4], out[4:7], out[7:]

    def done(self, t_s: float) -> bool:
        """True once the profile has ended (``t_s >= t0_s + duration_s``)."""
        return self.duration_s - (float(t_s) - self.t0_s) <= self._end_tol_s

    @property
    def _end_tol_s(self) -> float:
        # Rounding of (t0 + duration) - t0: the end instant itself counts as the end.
        return 1e-12 * max(1.0, abs(self.t0_s) + self.duration_s)


def align_attitude(
    primary_b: np.ndarray,
    primary_target_i: np.ndarray,
    secondary_b: np.ndarray,
    secondary_target_i: np.ndarray,
) -> np.ndarray:
    """Attitude ``q_i_b`` putting ``primary_b`` on ``primary_target_i`` exactly (TRIAD).

    The secondary body vector is brought as close as possible to ``secondary_target_i``: into
    the half-plane spanned by the primary target and the secondary target (Markley & Crassidis
    2014, eq. 5.25, with the primary pair exact). Vectors need not be unit. Raises ValueError
    when a vector is zero or the primary and secondary are parallel (in body or in inertial
    axes), where the roll about the primary is undefined: choose another secondary.
    """
    names = ("primary_b", "primary_target_i", "secondary_b", "secondary_target_i")
    given = (primary_b, primary_target_i, secondary_b, secondary_target_i)
    vecs = []
    for name, v in zip(names, given, strict=True):
        try:
            a = np.array(v, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a finite 3-vector, got {v!r}") from None
        if a.shape != (3,):
            raise ValueError(f"{name} must be a finite 3-vector, got {v!r}")
        vecs.append(a)
    q = np.empty(4)
    status = align_attitude_kernel(vecs[0], vecs[1], vecs[2], vecs[3], q)
    if status == 0:
        return q
    if status < 20:
        k = status - 10
        raise ValueError(f"{names[k]} must be a finite 3-vector, got {given[k]!r}")
    if status < 30:
        k = status - 20
        raise ValueError(f"{names[k]} must be non-zero, got {given[k]!r}")
    if status < 40:
        what = "_b" if status == 30 else "_target_i"
        raise ValueError(
            f"secondary{what} is parallel to primary{what}: the roll about the primary axis "
            "is undefined; choose another secondary vector"
        )
    return _align_attitude_scipy(*(unit(a) for a in vecs))  # not orthogonal to 1e-12: by SVD


def _align_attitude_scipy(p_b, p_i, s_b, s_i) -> np.ndarray:
    """align_attitude through numpy and scipy (its form before the kernel), for unit vectors
    known not to be parallel: the fallback where scipy orthogonalises ``R_i_b``."""

    def triad(p: np.ndarray, s: np.ndarray) -> np.ndarray:
        c = np.cross(p, s)
        t2 = c / float(np.linalg.norm(c))
        return np.column_stack([p, t2, np.cross(p, t2)])

    return Q.from_matrix(triad(p_i, s_i) @ triad(p_b, s_b).T)


def slew_limits(
    inertia_b: np.ndarray,
    wheel_axes_b: np.ndarray,
    max_wheel_torque_nm: float,
    max_wheel_momentum_nms: float,
    torque_margin: float = 0.5,
    momentum_margin: float = 0.5,
) -> tuple[float, float]:
    """``(max_rate_rad_s, max_accel_rad_s2)`` that the wheels can deliver about any axis.

    About a unit eigen-axis ``e`` the slew needs the torque ``I e theta_ddot`` and the momentum
    ``I e theta_dot``. With the minimum-norm wheel allocation ``tau = -A^+ u`` (as in
    :mod:`awareness.onboard.allocation`) the limits ``|tau_i| <= tau_max``, ``|h_i| <= h_max``
    give ``theta_ddot <= tau_max / max_i |(A^+ I e)_i|`` and likewise for the rate. The worst
    axis is taken over a Fibonacci sphere of 2000 directions and multiplied by the margins,
    which leave room for the gyroscopic term, disturbances and tracking corrections.
    Called once at configuration time (not per step).
    """
    I = np.asarray(inertia_b, dtype=float)
    if I.shape != (3, 3) or not np.all(np.isfinite(I)):
        raise ValueError(f"inertia_b must be a finite 3x3 matrix, got shape {I.shape}")
    A = np.asarray(wheel_axes_b, dtype=float)
    if A.ndim != 2 or A.shape[1] != 3 or np.linalg.matrix_rank(A) < 3:
        raise ValueError("wheel_axes_b must have shape (n, 3) and span 3-D")
    tau = _positive("max_wheel_torque_nm", max_wheel_torque_nm)
    hmax = _positive("max_wheel_momentum_nms", max_wheel_momentum_nms)
    for name, m in (("torque_margin", torque_margin), ("momentum_margin", momentum_margin)):
        if not 0.0 < float(m) <= 1.0:
            raise ValueError(f"{name} must be in (0, 1], got {m!r}")
    n = 2000
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    ph = math.pi * (1.0 + math.sqrt(5.0)) * k
    rxy = np.sqrt(1.0 - z * z)
    E = np.column_stack([rxy * np.cos(ph), rxy * np.sin(ph), z])  # (n, 3) unit directions
    pinv = np.linalg.pinv(A.T)  # (n_w, 3): tau = -pinv u for u = -A^T tau
    worst = float(np.max(np.abs(E @ I.T @ pinv.T)))  # max over e and i of |(A^+ I e)_i|
    accel = float(torque_margin) * tau / worst
    rate = float(momentum_margin) * hmax / worst
    return rate, accel


__all__ = ["EigenAxisSlew", "align_attitude", "slew_limits"]
