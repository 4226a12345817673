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

import numpy as np

# The compiled kernels (the slew reference, at every control step while a slew lasts, and the
# TRIAD attitude, at every executive step; unchecked: the public functions here validate) and
# the slew state's layout live in awareness.onboard.kernels, beside the flight software's
# control-step kernel that calls them (see that module). Re-exported here, where they were.
from awareness.onboard.kernels import (
    SLEW_ACCEL,
    SLEW_ANGLE,
    SLEW_AXIS,
    SLEW_DURATION,
    SLEW_END_TOL,
    SLEW_PEAK,
    SLEW_Q0,
    SLEW_Q_TARGET,
    SLEW_STATE_SIZE,
    SLEW_T0,
    SLEW_T_ACC,
    SLEW_T_COAST,
    align_attitude_kernel,
    slew_profile_kernel,
    slew_reference_kernel,
)
from sim.models import portable
from sim.models import quaternion as Q
from sim.models.frames import unit


def _vec3(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3-vector, got {x!r}")
    return a


def _quat(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (4,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite quaternion [x, y, z, w], got {x!r}")
    n = portable.norm(a)
    if abs(n - 1.0) > 1e-6:
        raise ValueError(f"{name} must be a unit quaternion (|q| = 1 within 1e-6), got |q| = {n}")
    return Q.normalize(a)


def _positive(name: str, x: float) -> float:
    v = float(x)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {x!r}")
    return v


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
        angle = portable.norm(phi)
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
        state = np.empty(SLEW_STATE_SIZE)  # writable and C-contiguous, as the kernels take it
        state[SLEW_T0] = t0
        state[SLEW_ANGLE] = angle
        state[SLEW_ACCEL] = a_max
        state[SLEW_T_ACC] = t_acc
        state[SLEW_T_COAST] = t_coast
        state[SLEW_PEAK] = peak
        state[SLEW_DURATION] = self.duration_s
        state[SLEW_END_TOL] = self._end_tol_s
        state[SLEW_Q0 : SLEW_Q0 + 4] = q0
        state[SLEW_AXIS : SLEW_AXIS + 3] = axis
        state[SLEW_Q_TARGET : SLEW_Q_TARGET + 4] = qt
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
        t2 = c / portable.norm(c)
        return np.column_stack([p, t2, np.cross(p, t2)])

    return Q.from_matrix(portable.matmul(triad(p_i, s_i), triad(p_b, s_b).T))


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
    E = np.column_stack([rxy * portable.cos(ph), rxy * portable.sin(ph), z])  # (n, 3) unit
    pinv = portable.pinv_rows(A.T)  # (n_w, 3): tau = -pinv u for u = -A^T tau
    # max over e and i of |(A^+ I e)_i|
    worst = float(np.max(np.abs(portable.matmul(portable.matmul(E, I.T), pinv.T))))
    accel = float(torque_margin) * tau / worst
    rate = float(momentum_margin) * hmax / worst
    return rate, accel


__all__ = ["EigenAxisSlew", "align_attitude", "slew_limits"]
