"""Nonlinear attitude tracking control with exponential convergence (paper, sec:experiments).

The paper tracks the guidance attitude "using a nonlinear attitude controller that converges
exponentially (in the presence of modeling uncertainties and disturbances)", citing
Bandyopadhyay, Chung & Hadaegh, "Nonlinear attitude control of spacecraft with a large captured
object", JGCD 39(4), 2016, whose design model is the torque-form rigid body of Bayard 2010 (the
paper's eq:att-dynamics-lf with eq:att-control-input). That controller is of the Slotine-Li
(composite-variable, passivity-based) family (Slotine & Li 1987, IJRR 6(3); Slotine & Li,
"Applied Nonlinear Control", 1991, sec. 9.2-9.3), which is what is implemented here:

Law
---
Error coordinates (body axes): ``q_e = conj(q_ref) (x) q``, ``R_e = R(q_e)`` (body to reference),
``e = log(q_e)`` the rotation vector (angle in [0, pi], the short way), ``omega_d = R_e^T
omega_ref`` the reference rate in body axes, ``omega_e = omega - omega_d``. Then::

    omega_r     = omega_d - lambda e                                       (reference rate)
    omega_r_dot = R_e^T omega_dot_ref + omega_d x omega - lambda G(e) omega_e
    s           = omega - omega_r = omega_e + lambda e                     (composite variable)
    u           = J omega_r_dot - (J omega + h) x omega_r - K s

with ``G(e) = I + 1/2 e^x + (1/|e|^2 - (1 + cos|e|)/(2 |e| sin|e|)) (e^x)^2`` the exact
rotation-vector kinematics ``e_dot = G(e) omega_e`` (the inverse right Jacobian of SO(3);
Bortz 1971, "A new mathematical formulation for strapdown inertial navigation"), ``J`` the torque-form
inertia ``J_cm`` and ``h`` the rotors' momentum with their inertial axial rates, so that
``J omega + h`` is the total angular momentum ``H`` (sim.models.attitude.wheel_momentum_b with
``omega_b``; equivalently ``I_cm omega + h_rel``: pass ``h_b = H - J omega``).

Proof sketch (exponential convergence)
--------------------------------------
Dynamics (eq:att-dynamics-lf, torque form): ``J omega_dot = u + T_d - omega x H``. With the law,
``J s_dot = J omega_dot - J omega_r_dot = H x omega - H x omega_r - K s + T_d = H x s - K s + T_d``.
Take ``V = 1/2 s^T J s``: ``V_dot = s^T (H x s) - s^T K s + s^T T_d = -s^T K s + s^T T_d``
(the gyroscopic term is skew: it does no work on ``s``). With ``T_d = 0``,
``V_dot <= -2 (k_min / j_max) V``, so ``|s(t)| <= sqrt(j_max / j_min) |s(0)| exp(-k_min t / j_max)``:
exponential convergence of ``s`` at rate ``k_min / j_max`` (with ``K = k J`` it is exactly ``k``
in the J-norm). Then ``e_dot = G(e) omega_e = G(e)(s - lambda e) = -lambda e + G(e) s``, because
``G(e) e = e``. Hence ``d|e|/dt = -lambda |e| + e^T G(e) s / |e|`` and ``|e^T G(e) s| / |e| = |e^T
s|/|e| <= |s|`` (``e^T G(e) = e^T``): ``|e|`` is the output of a stable first-order filter with
pole ``-lambda`` driven by an exponentially vanishing input, and converges exponentially at rate
``min(lambda, k)`` (hierarchical combination, as in contraction analysis, Lohmiller & Slotine
1998 and Chung et al.'s proofs). Valid for ``|e| < pi`` (all attitudes but the half-turn set,
where the shortest-path error flips sign: almost global). A bounded disturbance ``|T_d| <= d``
leaves ``|s| <= d / k_min`` and ``|e| <= d / (k_min lambda)`` ultimately: robust, as the paper
states. In the linear regime (small ``e``, ``omega_d = 0``) the closed-loop poles are exactly
``-lambda`` (triple) and ``-k`` (triple) when ``K = k J``.

Gains
-----
:meth:`TrackingController.from_bandwidths` builds ``K = k J`` (a rate loop of bandwidth ``k``
on every axis) and ``lambda``. Defaults ``lambda = 0.05 /s`` (attitude time constant 20 s) and
``k = 0.1 /s`` (rate loop 10 s): slow against the 10 Hz control rate (stable discretisation,
``k dt = 0.01``), fast against the eigen-axis guidance (a slew of the 178 kg spacecraft takes
tens of minutes), and low enough that star-tracker noise (2e-4 rad) and gyro noise
(1e-4 rad/s) give torque noise ``K (lambda sigma_q + sigma_w) ~ 1e-4 N m``, a few percent of the
wheels' 3.2e-3 N m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np


def _mat3(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape == (3,):
        a = np.diag(a)
    if a.shape != (3, 3) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3x3 matrix (or a 3-vector diagonal)")
    if np.max(np.abs(a - a.T)) > 1e-9 * max(1.0, float(np.max(np.abs(a)))):
        raise ValueError(f"{name} must be symmetric")
    a = 0.5 * (a + a.T)
    if float(np.min(np.linalg.eigvalsh(a))) <= 0.0:
        raise ValueError(f"{name} must be positive definite")
    a.setflags(write=False)
    return a


def _v3(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3-vector, got {x!r}")
    return a


_V3 = "3-vector"
_QUAT = "quaternion [x, y, z, w]"


def _vec(name: str, x, n: int, what: str) -> np.ndarray:
    """``x`` as a new writable float64 array of shape ``(n,)`` (the kernels' one signature),
    refused unless finite."""
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite {what}, got {x!r}") from None
    if a.shape != (n,) or not all(map(math.isfinite, a.tolist())):
        raise ValueError(f"{name} must be a finite {what}, got {x!r}")
    return a


# --- compiled kernels ---------------------------------------------------------------------
# The law runs at every control step for simulated days: as numpy on 3-vectors (about 1 us a
# call) it cost tens of microseconds, as plain Python floats about 9 us; compiled it is well
# under a microsecond. The kernels are unchecked (the public methods validate their inputs) and
# write into arrays they are handed. awareness.onboard.flight_software fuses a copy of this law
# into its control-step kernel (a numba kernel calling another module's kernels is not
# re-cached when that module changes); tests/test_fsw_kernels.py pins the two together.


@numba.njit(cache=True)
def tracking_errors_kernel(q, w, q_ref, w_ref, wdot_ref, lam, out):
    """Error coordinates of the law (module docstring) into ``out`` (5, 3): rows ``e``,
    ``omega_e``, ``s``, ``omega_r``, ``omega_r_dot`` (body axes; rad, rad/s, rad/s^2).

    ``q``, ``q_ref``: (4,) scalar-last ``q_i_b``; ``w``, ``w_ref``, ``wdot_ref``: (3,) body
    rates [rad/s] and reference acceleration [rad/s^2] (reference body axes); ``lam`` [1/s].
    Raises ValueError when the error quaternion has no direction (non-unit inputs)."""
    x, y, z, w0 = q[0], q[1], q[2], q[3]
    a, b, c, d = q_ref[0], q_ref[1], q_ref[2], q_ref[3]
    w1, w2, w3 = w[0], w[1], w[2]
    r1, r2, r3 = w_ref[0], w_ref[1], w_ref[2]
    d1, d2, d3 = wdot_ref[0], wdot_ref[1], wdot_ref[2]
    # q_e = conj(q_ref) (x) q  (Hamilton, scalar last), normalised with q_s >= 0.
    pa, pb, pc, pd = -a, -b, -c, d
    ex = pd * x + w0 * pa + pb * z - pc * y
    ey = pd * y + w0 * pb + pc * x - pa * z
    ez = pd * z + w0 * pc + pa * y - pb * x
    es = pd * w0 - pa * x - pb * y - pc * z
    n = math.sqrt(ex * ex + ey * ey + ez * ez + es * es)
    if not n > 1e-12 or not math.isfinite(n):
        raise ValueError("q_i_b and q_ref_i_b must be unit quaternions")
    if es < 0.0:
        n = -n
    ex, ey, ez, es = ex / n, ey / n, ez / n, es / n
    # Rotation vector e = log(q_e) (angle in [0, pi]).
    sh = math.sqrt(ex * ex + ey * ey + ez * ez)
    k = 2.0 if sh < 1e-12 else 2.0 * math.atan2(sh, es) / sh
    e1, e2, e3 = k * ex, k * ey, k * ez
    ang = sh * k
    # R_e^T v (reference axes -> body axes) = v + 2 q_v x (q_v x v) - 2 q_s (q_v x v).
    t1 = ey * r3 - ez * r2
    t2 = ez * r1 - ex * r3
    t3 = ex * r2 - ey * r1
    wd1 = r1 + 2.0 * ((ey * t3 - ez * t2) - es * t1)
    wd2 = r2 + 2.0 * ((ez * t1 - ex * t3) - es * t2)
    wd3 = r3 + 2.0 * ((ex * t2 - ey * t1) - es * t3)
    t1 = ey * d3 - ez * d2
    t2 = ez * d1 - ex * d3
    t3 = ex * d2 - ey * d1
    a1 = d1 + 2.0 * ((ey * t3 - ez * t2) - es * t1)
    a2 = d2 + 2.0 * ((ez * t1 - ex * t3) - es * t2)
    a3 = d3 + 2.0 * ((ex * t2 - ey * t1) - es * t3)
    we1, we2, we3 = w1 - wd1, w2 - wd2, w3 - wd3
    # G(e) w_e = w_e + 1/2 e x w_e + c e x (e x w_e).
    if ang < 1e-4:
        cg = 1.0 / 12.0 + ang * ang / 720.0
    else:
        cg = 1.0 / (ang * ang) - (1.0 + math.cos(ang)) / (2.0 * ang * math.sin(ang))
    c1 = e2 * we3 - e3 * we2
    c2 = e3 * we1 - e1 * we3
    c3 = e1 * we2 - e2 * we1
    g1 = we1 + 0.5 * c1 + cg * (e2 * c3 - e3 * c2)
    g2 = we2 + 0.5 * c2 + cg * (e3 * c1 - e1 * c3)
    g3 = we3 + 0.5 * c3 + cg * (e1 * c2 - e2 * c1)
    out[0, 0], out[0, 1], out[0, 2] = e1, e2, e3
    out[1, 0], out[1, 1], out[1, 2] = we1, we2, we3
    out[2, 0], out[2, 1], out[2, 2] = we1 + lam * e1, we2 + lam * e2, we3 + lam * e3
    out[3, 0], out[3, 1], out[3, 2] = wd1 - lam * e1, wd2 - lam * e2, wd3 - lam * e3
    out[4, 0] = a1 + (wd2 * w3 - wd3 * w2) - lam * g1
    out[4, 1] = a2 + (wd3 * w1 - wd1 * w3) - lam * g2
    out[4, 2] = a3 + (wd1 * w2 - wd2 * w1) - lam * g3


@numba.njit(cache=True)
def tracking_torque_kernel(q, w, h, q_ref, w_ref, wdot_ref, J, K, lam, u):
    """Control torque of the law into ``u`` (3,) [N m, body axes]:
    ``u = J omega_r_dot - (J omega + h) x omega_r - K s``.

    Inputs as :func:`tracking_errors_kernel`, plus ``h`` (3,) the rotors' momentum with their
    inertial axial rates [N m s] and ``J``, ``K`` (3, 3) [kg m^2, N m s]."""
    err = np.empty((5, 3))
    tracking_errors_kernel(q, w, q_ref, w_ref, wdot_ref, lam, err)
    s1, s2, s3 = err[2, 0], err[2, 1], err[2, 2]
    o1, o2, o3 = err[3, 0], err[3, 1], err[3, 2]
    p1, p2, p3 = err[4, 0], err[4, 1], err[4, 2]
    w1, w2, w3 = w[0], w[1], w[2]
    H1 = J[0, 0] * w1 + J[0, 1] * w2 + J[0, 2] * w3 + h[0]
    H2 = J[1, 0] * w1 + J[1, 1] * w2 + J[1, 2] * w3 + h[1]
    H3 = J[2, 0] * w1 + J[2, 1] * w2 + J[2, 2] * w3 + h[2]
    u[0] = (
        J[0, 0] * p1 + J[0, 1] * p2 + J[0, 2] * p3 - (H2 * o3 - H3 * o2)
        - (K[0, 0] * s1 + K[0, 1] * s2 + K[0, 2] * s3)
    )  # fmt: skip
    u[1] = (
        J[1, 0] * p1 + J[1, 1] * p2 + J[1, 2] * p3 - (H3 * o1 - H1 * o3)
        - (K[1, 0] * s1 + K[1, 1] * s2 + K[1, 2] * s3)
    )  # fmt: skip
    u[2] = (
        J[2, 0] * p1 + J[2, 1] * p2 + J[2, 2] * p3 - (H1 * o2 - H2 * o1)
        - (K[2, 0] * s1 + K[2, 1] * s2 + K[2, 2] * s3)
    )  # fmt: skip


def rotvec_kinematics_matrix(e: np.ndarray) -> np.ndarray:
    """``G(e)`` with ``e_dot = G(e) omega_e`` for ``q_e = exp(e)``, ``q_e_dot = 1/2 q_e (x) omega_e``.

    ``G = I + 1/2 e^x + c (e^x)^2``, ``c = 1/|e|^2 - (1 + cos|e|) / (2 |e| sin|e|)`` (Bortz 1971;
    the inverse right Jacobian of SO(3)); ``c -> 1/12`` as ``|e| -> 0`` (series used below
    1e-4 rad, where the closed form loses digits). Singular at ``|e| = 2 pi`` only; here
    ``|e| <= pi``.
    """
    e = _v3("e", e)
    a = float(math.sqrt(e @ e))
    if a < 1e-4:
        c = 1.0 / 12.0 + a * a / 720.0
    else:
        c = 1.0 / (a * a) - (1.0 + math.cos(a)) / (2.0 * a * math.sin(a))
    ex = np.array([[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]])
    return np.eye(3) + 0.5 * ex + c * (ex @ ex)


@dataclass(frozen=True)
class TrackingErrors:
    """Tracking errors of one control evaluation (body axes).

    ``e_rad`` rotation vector of ``conj(q_ref) (x) q``; ``omega_e_rad_s`` = omega - R_e^T
    omega_ref; ``s_rad_s`` composite variable ``omega_e + lambda e``; ``omega_r_rad_s`` reference
    rate; ``omega_r_dot_rad_s2`` its derivative.
    """

    e_rad: np.ndarray
    omega_e_rad_s: np.ndarray
    s_rad_s: np.ndarray
    omega_r_rad_s: np.ndarray
    omega_r_dot_rad_s2: np.ndarray

    @property
    def angle_rad(self) -> float:
        """Attitude error angle |e| [rad]."""
        return float(np.linalg.norm(self.e_rad))


@dataclass(frozen=True)
class TrackingController:
    """Slotine-Li / Bandyopadhyay 2016 nonlinear tracking law (see the module docstring).

    ``J_b``: torque-form inertia ``J_cm`` (3x3, body, kg m^2; ``RigidBodyParams.J_locked`` for
    wheels only). ``lambda_per_s``: attitude-error gain (the error converges at this rate once
    ``s = 0``). ``K_nms``: 3x3 symmetric positive definite rate gain [N m s].
    """

    J_b: np.ndarray
    lambda_per_s: float = 0.05
    K_nms: np.ndarray = field(default=None)  # type: ignore[assignment]
    _J_k: np.ndarray = field(init=False, repr=False, compare=False)
    _K_k: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        J = _mat3("J_b", self.J_b)
        lam = float(self.lambda_per_s)
        if not math.isfinite(lam) or lam <= 0.0:
            raise ValueError(f"lambda_per_s must be finite and > 0, got {self.lambda_per_s!r}")
        K = 0.1 * np.array(J) if self.K_nms is None else self.K_nms
        object.__setattr__(self, "J_b", J)
        object.__setattr__(self, "lambda_per_s", lam)
        object.__setattr__(self, "K_nms", _mat3("K_nms", K))
        # Writable copies for the kernels: every kernel argument is a writable float64 array, so
        # that each kernel has one signature (numba compiles read-only arrays apart, and a deep
        # copy or a pickle of a read-only array, as a forked run or a worker has, is writable).
        object.__setattr__(self, "_J_k", np.array(J))
        object.__setattr__(self, "_K_k", np.array(self.K_nms))

    @classmethod
    def from_bandwidths(
        cls, J_b: np.ndarray, lambda_per_s: float = 0.05, k_per_s: float = 0.1
    ) -> TrackingController:
        """``K = k J``: rate-loop convergence rate ``k`` and attitude rate ``lambda`` [1/s]."""
        k = float(k_per_s)
        if not math.isfinite(k) or k <= 0.0:
            raise ValueError(f"k_per_s must be finite and > 0, got {k_per_s!r}")
        J = _mat3("J_b", J_b)
        return cls(J_b=J, lambda_per_s=lambda_per_s, K_nms=k * np.array(J))

    @property
    def convergence_rate_per_s(self) -> float:
        """Guaranteed exponential rate ``min(lambda, k_min / j_max)`` [1/s] (proof sketch above)."""
        k = float(np.min(np.linalg.eigvalsh(self.K_nms)))
        j = float(np.max(np.linalg.eigvalsh(self.J_b)))
        return min(self.lambda_per_s, k / j)

    def errors(
        self,
        q_i_b: np.ndarray,
        omega_b: np.ndarray,
        q_ref_i_b: np.ndarray,
        omega_ref_b: np.ndarray,
        omega_dot_ref_b: np.ndarray,
    ) -> TrackingErrors:
        """Error coordinates, reference rate and its derivative (module docstring).

        ``q_i_b``, ``q_ref_i_b``: scalar-last quaternions (normalised by the law); ``omega_b``
        [rad/s] body axes; ``omega_ref_b`` [rad/s], ``omega_dot_ref_b`` [rad/s^2] in the
        reference body axes. Results in body axes.
        """
        out = np.empty((5, 3))
        tracking_errors_kernel(
            _vec("q_i_b", q_i_b, 4, _QUAT),
            _vec("omega_b", omega_b, 3, _V3),
            _vec("q_ref_i_b", q_ref_i_b, 4, _QUAT),
            _vec("omega_ref_b", omega_ref_b, 3, _V3),
            _vec("omega_dot_ref_b", omega_dot_ref_b, 3, _V3),
            self.lambda_per_s,
            out,
        )
        return TrackingErrors(out[0], out[1], out[2], out[3], out[4])

    def torque(
        self,
        q_i_b: np.ndarray,
        omega_b: np.ndarray,
        h_b: np.ndarray,
        q_ref_i_b: np.ndarray,
        omega_ref_b: np.ndarray,
        omega_dot_ref_b: np.ndarray,
    ) -> np.ndarray:
        """Desired body control torque ``u_b`` [N m] (``u_att`` of eq:att-dynamics-lf).

        ``q_i_b``, ``omega_b``: estimated attitude and body rate. ``h_b``: rotor momentum with
        inertial axial rates (``H = J omega + h``) [N m s], body axes. Reference in the
        reference body axes (as :meth:`awareness.onboard.guidance.EigenAxisSlew.reference`
        returns it).
        """
        q = _vec("q_i_b", q_i_b, 4, _QUAT)
        w = _vec("omega_b", omega_b, 3, _V3)
        q_ref = _vec("q_ref_i_b", q_ref_i_b, 4, _QUAT)
        w_ref = _vec("omega_ref_b", omega_ref_b, 3, _V3)
        wdot_ref = _vec("omega_dot_ref_b", omega_dot_ref_b, 3, _V3)
        h = _vec("h_b", h_b, 3, _V3)
        u = np.empty(3)
        tracking_torque_kernel(
            q, w, h, q_ref, w_ref, wdot_ref, self._J_k, self._K_k, self.lambda_per_s, u
        )
        return u


__all__ = [
    "TrackingController",
    "TrackingErrors",
    "rotvec_kinematics_matrix",
    "tracking_errors_kernel",
    "tracking_torque_kernel",
]
