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

import numpy as np

# The law's compiled kernels (at every control step for simulated days: as numpy on 3-vectors
# it cost tens of microseconds, compiled well under one) live in awareness.onboard.kernels,
# beside the flight software's control-step kernel that calls the same arithmetic (numba's
# cache keys a kernel on its own source file: see that module). They are unchecked (the public
# methods here validate their inputs) and write into arrays they are handed. Re-exported here.
from awareness.onboard.kernels import tracking_errors_kernel, tracking_torque_kernel
from sim.models import portable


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


def rotvec_kinematics_matrix(e: np.ndarray) -> np.ndarray:
    """``G(e)`` with ``e_dot = G(e) omega_e`` for ``q_e = exp(e)``, ``q_e_dot = 1/2 q_e (x) omega_e``.

    ``G = I + 1/2 e^x + c (e^x)^2``, ``c = 1/|e|^2 - (1 + cos|e|) / (2 |e| sin|e|)`` (Bortz 1971;
    the inverse right Jacobian of SO(3)); ``c -> 1/12`` as ``|e| -> 0`` (series used below
    1e-4 rad, where the closed form loses digits). Singular at ``|e| = 2 pi`` only; here
    ``|e| <= pi``.
    """
    e = _v3("e", e)
    a = portable.norm(e)
    if a < 1e-4:
        c = 1.0 / 12.0 + a * a / 720.0
    else:
        c = 1.0 / (a * a) - (1.0 + math.cos(a)) / (2.0 * a * math.sin(a))
    ex = np.array([[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]])
    return np.eye(3) + 0.5 * ex + c * portable.matmul(ex, ex)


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
        return portable.norm(self.e_rad)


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
