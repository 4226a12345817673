"""Rigid-body attitude kinematics and dynamics with reaction wheels and gimballed wings.

Paper sec:attitude-lf: the state of eq:att-dynamical-system is ``[q_i_b, omega_b, omega_rw, omega_sw]``,
the kinematics are eq:att-kinematics-lf, the dynamics eq:att-dynamics-lf with the torque-form
input eq:att-control-input (Bayard 2010), and the step is eq:att-integrate-lf (RK4, then the
quaternion is normalised and properised).

Conventions of this module
--------------------------
* ``omega_b``: body rate with respect to inertial, body components [rad/s].
* Rotor speeds ``Omega_i`` (wheels, then wings) are **relative to the body** [rad/s], about the
  unit axis ``a_i`` fixed in the body. That is what a wheel tachometer reads and what a wheel's
  speed limit (6500 rpm) applies to. The wheel's *inertial* axial rate is ``a_i . omega_b + Omega_i``.
* ``tau_i`` [N m]: the motor torque applied **on** rotor ``i`` about ``a_i``; its reaction on the
  body is ``-tau_i a_i``. The motor and bearing are the only axial coupling (no friction here).
* ``I_cm`` (``inertia_b``): inertia of the whole spacecraft about its centre of mass, wheels and
  wings included as rigid bodies. ``I_rw,i = I_i a_i a_i^T`` is the axial part of rotor ``i``.
  ``J_cm = I_cm - sum_i I_i a_i a_i^T`` (the torque form of the paper, Bayard 2010).
* External torque ``T_b`` (disturbances + thrusters) is body components, held constant over a step.

Derivation (conservation of angular momentum; Markley & Crassidis 2014, sec. 3.3.5, and
Schaub & Junkins 2018, sec. 4.5, "reaction wheels")
-------------------------------------------------------------------------------------------
Total angular momentum about the centre of mass, body components::

    H = I_cm omega + sum_i I_i a_i Omega_i                         (relative rotor speeds)
      = J_cm omega + sum_i I_i a_i (a_i . omega + Omega_i) = J_cm omega + h_abs.

Euler's law in the rotating body frame: ``dH/dt|_b + omega x H = T_b``. The axial equation of a
symmetric rotor: ``I_i (a_i . omega_dot + Omega_dot_i) = tau_i``. Differentiating the second form
of ``H`` (``a_i`` fixed in the body, ``d h_abs/dt|_b = sum_i a_i tau_i``)::

    J_cm omega_dot = T_b - sum_i a_i tau_i - omega x (J_cm omega + h_abs)
    Omega_dot_i    = tau_i / I_i - a_i . omega_dot

which is eq:att-dynamics-lf with ``u_att = -sum_i a_i tau_i``. Indeed the paper's
eq:att-control-input, ``u_att = -sum_i I_rw,i (a_i Omega_dot_i + omega_dot)`` with
``I_rw,i = I_i a_i a_i^T``, is ``-sum_i a_i I_i (Omega_dot_i + a_i . omega_dot) = -sum_i a_i tau_i``.

Deviation from the paper as printed: eq:att-dynamics-lf writes ``I_cm^-1`` in front; with
``u_att`` the rotor reaction torque (eq:att-control-input, which already contains the
``omega_dot`` terms) the consistent matrix is ``J_cm^-1``, used here. And the paper's
``J_cm omega + h_omega`` is the total momentum only when its ``omega_rw`` are the rotors'
*inertial* axial rates; with relative speeds it is ``I_cm omega + sum I_i a_i Omega_i``. Both
forms give the same ``H`` and the same motion. (With ``I_cm^-1`` and the relative-acceleration
input ``-sum I_i a_i Omega_dot_i`` one gets the equivalent "I_cm form".)

Gimballed wings are treated, as in the paper's low-fidelity model, as further symmetric rotors
(their transverse inertia is frozen in ``I_cm``). A rotor-speed vector of length ``n`` (wheels
only) means the wings are locked to the body; one of length ``n + m`` means the wings are free
rotors driven by their gimbal torques.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numba
import numpy as np

from sim.models import portable
from sim.models import quaternion as Q

#: Axial inertia of one reaction wheel [kg m^2]: solid disc 1/2 m r^2 with m = 0.137 kg and
#: r = 21.5 mm (REFERENCE-PARAMETERS, MuSCAT DART file): 0.5 * 0.137 * 0.0215^2 = 3.1664e-5.
#: A real wheel puts more of its mass in the rim (up to m r^2); the disc is the stated default.
DEFAULT_WHEEL_AXIAL_INERTIA_KG_M2: float = 0.5 * 0.137 * 0.0215**2

#: Elevation [rad] of the wheel axes above the body x-y plane in the standard four-wheel pyramid
#: that makes the momentum envelope isotropic: tan(e) = 1/sqrt(2), e = 35.264 deg, i.e. each axis
#: at 54.736 deg from the pyramid (z) axis and a_i = (+-1, +-1, 1)/sqrt(3). Then
#: A A^T = diag(2 cos^2 e, 2 cos^2 e, 4 sin^2 e) = 4/3 I (Markley & Crassidis 2014, ch. 7,
#: four-wheel pyramid; Wie 2008, sec. 7.3).
PYRAMID_ISOTROPIC_ELEVATION_RAD: float = math.atan(1.0 / math.sqrt(2.0))

_AXIS_TOL = 1e-9
_SYM_TOL = 1e-9


def pyramid_wheel_axes_b(
    elevation_rad: float = PYRAMID_ISOTROPIC_ELEVATION_RAD, azimuth0_rad: float = math.pi / 4.0
) -> np.ndarray:
    """Unit spin axes (4, 3) of the standard four-wheel pyramid about body +z.

    Wheel ``k`` has azimuth ``azimuth0 + k pi/2`` in the body x-y plane (45, 135, 225, 315 deg by
    default) and elevation ``elevation_rad`` above that plane:
    ``a_k = [cos e cos az_k, cos e sin az_k, sin e]``. The default elevation gives the isotropic
    pyramid ``A A^T = 4/3 I`` (see :data:`PYRAMID_ISOTROPIC_ELEVATION_RAD`).
    """
    e = float(elevation_rad)
    if not (0.0 < e < math.pi / 2.0):
        raise ValueError(f"elevation_rad must be in (0, pi/2) so the axes span 3-D, got {e!r}")
    az = float(azimuth0_rad) + np.arange(4) * (math.pi / 2.0)
    return np.column_stack(
        [math.cos(e) * portable.cos(az), math.cos(e) * portable.sin(az), np.full(4, math.sin(e))]
    )


class _RotorSet(NamedTuple):
    """Precomputed matrices for one choice of free rotors (wheels only, or wheels + wings)."""

    axes: np.ndarray  # (k, 3)
    inertia: np.ndarray  # (k,)
    J: np.ndarray  # torque-form inertia (3, 3)
    J_inv: np.ndarray
    # Plain-float copies for the hot loop (see step()).
    axes_t: tuple
    inertia_t: tuple
    inv_inertia_t: tuple
    J_t: tuple  # row-major 9
    J_inv_t: tuple


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _check_axes(name: str, axes, count_name: str) -> np.ndarray:
    a = np.asarray(axes, dtype=float)
    if a.size == 0:
        return np.zeros((0, 3))
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    norms = np.linalg.norm(a, axis=1)
    if np.any(np.abs(norms - 1.0) > _AXIS_TOL):
        raise ValueError(f"{name} rows must be unit vectors (|norm-1| <= 1e-9), norms {norms}")
    return a


def _check_inertias(name: str, values, n: int, axes_name: str) -> np.ndarray:
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.shape != (n,):
        raise ValueError(f"{name} must have one entry per row of {axes_name} ({n}), got {v.shape}")
    if not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        raise ValueError(f"{name} must be finite and > 0 [kg m^2], got {v}")
    return v


def _rotor_set(
    inertia_b: np.ndarray, axes: np.ndarray, inertia: np.ndarray, what: str
) -> _RotorSet:
    J = inertia_b - portable.matmul(axes.T * inertia, axes) if len(inertia) else inertia_b.copy()
    J = 0.5 * (J + J.T)
    if np.min(np.linalg.eigvalsh(J)) <= 0.0:
        raise ValueError(
            f"inertia_b minus the axial inertias of the {what} (J_cm) must be positive definite"
        )
    J_inv = portable.inv3(J)
    J_inv = 0.5 * (J_inv + J_inv.T)
    return _RotorSet(
        axes=_readonly(axes),
        inertia=_readonly(inertia),
        J=_readonly(J),
        J_inv=_readonly(J_inv),
        axes_t=tuple(tuple(float(x) for x in row) for row in axes),
        inertia_t=tuple(float(x) for x in inertia),
        inv_inertia_t=tuple(1.0 / float(x) for x in inertia),
        J_t=tuple(float(x) for x in J.reshape(-1)),
        J_inv_t=tuple(float(x) for x in J_inv.reshape(-1)),
    )


@dataclass(frozen=True, eq=False)  # eq=False: numpy fields; identity equality and hash
class RigidBodyParams:
    """Mass properties of the spacecraft with ``n`` reaction wheels and ``m`` gimballed wings.

    inertia_b: ``I_cm`` (3x3) [kg m^2], total about the centre of mass, body axes, rotors included.
    wheel_axes_b: (n, 3) unit spin axes in body axes. wheel_inertia_kg_m2: (n,) axial inertias.
    wing_axes_b: (m, 3) unit gimbal axes (m may be 0). wing_inertia_kg_m2: (m,) axial inertias.

    Derived, read-only: ``J_cm`` / ``J_cm_inv`` (torque form of eq:att-dynamics-lf, wings free)
    and ``J_locked`` / ``J_locked_inv`` (wings locked to the body: only wheel axial parts removed).
    """

    inertia_b: np.ndarray
    wheel_axes_b: np.ndarray
    wheel_inertia_kg_m2: np.ndarray
    wing_axes_b: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    wing_inertia_kg_m2: np.ndarray = field(default_factory=lambda: np.zeros(0))
    J_cm: np.ndarray = field(init=False, repr=False)
    J_cm_inv: np.ndarray = field(init=False, repr=False)
    J_locked: np.ndarray = field(init=False, repr=False)
    J_locked_inv: np.ndarray = field(init=False, repr=False)
    _free: _RotorSet = field(init=False, repr=False, compare=False)
    _locked: _RotorSet = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        I = np.asarray(self.inertia_b, dtype=float)
        if I.shape != (3, 3) or not np.all(np.isfinite(I)):
            raise ValueError(f"inertia_b must be a finite 3x3 matrix, got shape {I.shape}")
        if np.max(np.abs(I - I.T)) > _SYM_TOL * max(1.0, np.max(np.abs(I))):
            raise ValueError("inertia_b must be symmetric")
        I = 0.5 * (I + I.T)
        if np.min(np.linalg.eigvalsh(I)) <= 0.0:
            raise ValueError("inertia_b must be positive definite")
        wa = _check_axes("wheel_axes_b", self.wheel_axes_b, "n")
        wi = _check_inertias(
            "wheel_inertia_kg_m2", self.wheel_inertia_kg_m2, len(wa), "wheel_axes_b"
        )
        ga = _check_axes("wing_axes_b", self.wing_axes_b, "m")
        gi = _check_inertias("wing_inertia_kg_m2", self.wing_inertia_kg_m2, len(ga), "wing_axes_b")
        locked = _rotor_set(I, wa, wi, "wheels")
        free = _rotor_set(I, np.vstack([wa, ga]), np.concatenate([wi, gi]), "wheels and wings")
        s = object.__setattr__
        s(self, "inertia_b", _readonly(I))
        s(self, "wheel_axes_b", _readonly(wa))
        s(self, "wheel_inertia_kg_m2", _readonly(wi))
        s(self, "wing_axes_b", _readonly(ga))
        s(self, "wing_inertia_kg_m2", _readonly(gi))
        s(self, "J_cm", free.J)
        s(self, "J_cm_inv", free.J_inv)
        s(self, "J_locked", locked.J)
        s(self, "J_locked_inv", locked.J_inv)
        s(self, "_free", free)
        s(self, "_locked", locked)

    @property
    def n_wheels(self) -> int:
        return len(self.wheel_inertia_kg_m2)

    @property
    def n_wings(self) -> int:
        return len(self.wing_inertia_kg_m2)

    def _rotors(self, k: int) -> _RotorSet:
        """Rotor set for a rotor-speed vector of length ``k``: n (wings locked) or n + m."""
        if k == self.n_wheels:
            return self._locked
        if k == self.n_wheels + self.n_wings:
            return self._free
        raise ValueError(
            f"wheel_speeds must have length n_wheels={self.n_wheels} (wings locked) or "
            f"n_wheels + n_wings={self.n_wheels + self.n_wings} (wings free), got {k}"
        )


def _vec(name: str, x, n: int) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{name} must have length {n}, got shape {np.shape(x)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a}")
    return a


def wheel_momentum_b(
    params: RigidBodyParams,
    wheel_speeds_rad_s: np.ndarray,
    wing_rates_rad_s: np.ndarray | None = None,
    omega_b: np.ndarray | None = None,
) -> np.ndarray:
    """Angular momentum of the rotors [N m s], body components (``h_omega`` of eq:att-dynamics-lf).

    Without ``omega_b``: the momentum *relative to the body*, ``h = sum_i I_i a_i Omega_i``, so that
    ``H = I_cm omega + h``. With ``omega_b``: the rotors' momentum with their *inertial* axial rates,
    ``h_abs = sum_i I_i a_i (a_i . omega + Omega_i)``, so that ``H = J_cm omega + h_abs`` (the
    paper's form). ``wing_rates_rad_s`` (relative to the body) default to zero (wings locked).
    """
    speeds = _vec("wheel_speeds_rad_s", wheel_speeds_rad_s, params.n_wheels)
    if wing_rates_rad_s is not None:
        speeds = np.concatenate(
            [speeds, _vec("wing_rates_rad_s", wing_rates_rad_s, params.n_wings)]
        )
    rs = params._rotors(len(speeds))
    if omega_b is not None:
        omega = _vec("omega_b", omega_b, 3)
        if rs is params._locked and params.n_wings:
            # Locked wings are part of the rigid body; use the free set so h_abs pairs with J_cm.
            rs = params._free
            speeds = np.concatenate([speeds, np.zeros(params.n_wings)])
        speeds = speeds + rs.axes @ omega
    return (rs.axes.T * rs.inertia) @ speeds if len(speeds) else np.zeros(3)


def attitude_derivative(
    params: RigidBodyParams,
    q_i_b: np.ndarray,
    omega_b: np.ndarray,
    wheel_speeds_rad_s: np.ndarray,
    wheel_torques_nm: np.ndarray,
    external_torque_b: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``f_att`` of eq:att-dynamical-system: ``(q_dot, omega_dot, wheel_accel)``.

    ``q_dot = 1/2 Xi(q) omega`` (eq:att-kinematics-lf);
    ``omega_dot = J^-1 (T_b - A tau - omega x (I_cm omega + A I Omega))`` (eq:att-dynamics-lf in
    torque form, ``u_att = -A tau``, eq:att-control-input; derivation in the module docstring);
    ``Omega_dot = tau / I - A^T omega_dot`` (relative rotor accelerations).

    ``wheel_speeds_rad_s``/``wheel_torques_nm`` have length n (wings locked) or n + m (wheels then
    wings, wings free). Torques are the motor torques on the rotors [N m].
    """
    q = _vec("q_i_b", q_i_b, 4)
    w = _vec("omega_b", omega_b, 3)
    speeds = np.asarray(wheel_speeds_rad_s, dtype=float).reshape(-1)
    rs = params._rotors(len(speeds))
    speeds = _vec("wheel_speeds_rad_s", speeds, len(speeds))
    tau = _vec("wheel_torques_nm", wheel_torques_nm, len(speeds))
    T = _vec("external_torque_b", external_torque_b, 3)
    A_T = rs.axes.T  # (3, k), columns a_i
    H = params.inertia_b @ w + (A_T * rs.inertia) @ speeds
    wxH = np.array(  # written out: np.cross costs ~10 us on 3-vectors
        (w[1] * H[2] - w[2] * H[1], w[2] * H[0] - w[0] * H[2], w[0] * H[1] - w[1] * H[0])
    )
    omega_dot = rs.J_inv @ (T - A_T @ tau - wxH)
    wheel_accel = tau / rs.inertia - rs.axes @ omega_dot
    return Q.derivative(q, w), omega_dot, wheel_accel


def _floats(x) -> list:
    """Plain Python floats of a small array or sequence (``tolist`` is the fast path)."""
    try:
        return x.tolist()
    except AttributeError:
        return [float(v) for v in x]


def step(
    params: RigidBodyParams,
    q_i_b: np.ndarray,
    omega_b: np.ndarray,
    wheel_speeds_rad_s: np.ndarray,
    wheel_torques_nm: np.ndarray,
    external_torque_b: np.ndarray,
    dt_s: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One RK4 step of eq:att-dynamical-system (eq:att-integrate-lf): ``(q, omega, wheel_speeds)``.

    Torques are held constant over the step. The result is exactly the classical RK4 step of
    :func:`attitude_derivative` on the full ``7 + k`` state, computed more cheaply: because
    ``Omega_dot = tau/I - A^T omega_dot`` is linear, RK4's rotor update is
    ``Omega+ = Omega + dt tau/I - A^T (omega+ - omega)``, and at stage time ``s`` the momentum is
    ``H = J omega + h_abs(0) + A tau s`` (``h_abs`` grows by the motor torques), so only the seven
    attitude states go through the stages. The quaternion is then normalised and properised.

    The arithmetic is :func:`rk4_kernel` (compiled); this wrapper checks its inputs once.
    """
    ws = np.array(_floats(wheel_speeds_rad_s), dtype=float)
    rs = params._rotors(len(ws))
    tau = np.array(_floats(wheel_torques_nm), dtype=float)
    if len(tau) != len(ws):
        raise ValueError(f"wheel_torques_nm must have length {len(ws)}, got {len(tau)}")
    q = np.array(_floats(q_i_b), dtype=float)
    if q.shape != (4,):
        raise ValueError(f"q_i_b must have length 4, got {q_i_b!r}")
    w = np.array(_floats(omega_b), dtype=float)
    if w.shape != (3,):
        raise ValueError(f"omega_b must have length 3, got {omega_b!r}")
    T = np.array(_floats(external_torque_b), dtype=float)
    if T.shape != (3,):
        raise ValueError(f"external_torque_b must have length 3, got {external_torque_b!r}")
    dt = float(dt_s)
    if not dt > 0.0 or not math.isfinite(dt):
        raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
    if not rk4_kernel(q, w, ws, tau, T, rs.J, rs.J_inv, rs.axes, rs.inertia, dt):
        raise ValueError(
            "attitude step produced a non-finite state or a zero quaternion: check q_i_b, "
            "omega_b, wheel_speeds_rad_s, wheel_torques_nm and external_torque_b for NaN/inf"
        )
    return q, w, ws


def step_batch(
    params: RigidBodyParams,
    q_i_b: np.ndarray,
    omega_b: np.ndarray,
    wheel_speeds_rad_s: np.ndarray,
    wheel_torques_nm: np.ndarray,
    external_torque_b: np.ndarray,
    dt_s: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`step` over a leading axis (sigma points, Monte Carlo samples): ``q_i_b`` (N, 4),
    ``omega_b`` (N, 3), ``wheel_speeds_rad_s`` and ``wheel_torques_nm`` (N, k),
    ``external_torque_b`` (N, 3). Each row is bit for bit what :func:`step` gives it."""
    q = np.array(q_i_b, dtype=float, ndmin=2)
    w = np.array(omega_b, dtype=float, ndmin=2)
    ws = np.array(wheel_speeds_rad_s, dtype=float, ndmin=2)
    n = q.shape[0]
    rs = params._rotors(ws.shape[1])
    tau = np.broadcast_to(np.asarray(wheel_torques_nm, dtype=float), ws.shape).copy()
    T = np.broadcast_to(np.asarray(external_torque_b, dtype=float), (n, 3)).copy()
    for name, a, shape in (
        ("q_i_b", q, (n, 4)),
        ("omega_b", w, (n, 3)),
        ("wheel_speeds_rad_s", ws, (n, rs.axes.shape[0])),
    ):
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    dt = float(dt_s)
    if not dt > 0.0 or not math.isfinite(dt):
        raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
    ok = np.empty(n, dtype=np.bool_)
    rk4_batch_kernel(q, w, ws, tau, T, rs.J, rs.J_inv, rs.axes, rs.inertia, dt, ok)
    if not ok.all():
        bad = np.flatnonzero(~ok).tolist()
        raise ValueError(f"attitude step produced a non-finite state in rows {bad[:10]}")
    return q, w, ws


def total_angular_momentum_i(
    params: RigidBodyParams,
    q_i_b: np.ndarray,
    omega_b: np.ndarray,
    wheel_speeds_rad_s: np.ndarray,
) -> np.ndarray:
    """Total angular momentum about the centre of mass [N m s], inertial components.

    ``H_i = R_i_b (I_cm omega + sum_i I_i a_i Omega_i)``; conserved without external torque.
    """
    w = _vec("omega_b", omega_b, 3)
    speeds = np.asarray(wheel_speeds_rad_s, dtype=float).reshape(-1)
    rs = params._rotors(len(speeds))
    speeds = _vec("wheel_speeds_rad_s", speeds, len(speeds))
    H_b = params.inertia_b @ w + (rs.axes.T * rs.inertia) @ speeds
    return Q.to_matrix(Q.normalize(_vec("q_i_b", q_i_b, 4))) @ H_b


def kinetic_energy(
    params: RigidBodyParams, omega_b: np.ndarray, wheel_speeds_rad_s: np.ndarray
) -> float:
    """Rotational kinetic energy [J] of body and rotors.

    ``T = 1/2 omega^T J omega + 1/2 sum_i I_i (a_i . omega + Omega_i)^2``
    ``  = 1/2 omega^T I_cm omega + omega . h_rel + 1/2 sum_i I_i Omega_i^2``.
    Conserved in torque-free motion with free (zero-motor-torque) rotors.
    """
    w = _vec("omega_b", omega_b, 3)
    speeds = np.asarray(wheel_speeds_rad_s, dtype=float).reshape(-1)
    rs = params._rotors(len(speeds))
    speeds = _vec("wheel_speeds_rad_s", speeds, len(speeds))
    abs_rates = rs.axes @ w + speeds
    return float(0.5 * w @ rs.J @ w + 0.5 * np.sum(rs.inertia * abs_rates**2))


__all__ = [
    "DEFAULT_WHEEL_AXIAL_INERTIA_KG_M2",
    "PYRAMID_ISOTROPIC_ELEVATION_RAD",
    "RigidBodyParams",
    "attitude_derivative",
    "kinetic_energy",
    "propagate_kernel",
    "pyramid_wheel_axes_b",
    "rk4_batch_kernel",
    "rk4_kernel",
    "step",
    "step_batch",
    "total_angular_momentum_i",
    "wheel_momentum_b",
    "wheel_torque_kernel",
]


# --- compiled kernels ----------------------------------------------------------------------------
#
# One kernel per model (DESIGN.md, "Fast where it runs often"): unchecked, allocation-free,
# compiled with numba (cached on disk, so a process pays the compile once per machine), called by
# the checking wrappers above (step) and by the World's inner loop, and batched over a leading
# axis (rk4_batch_kernel) so that filters push sigma points through the same arithmetic.


@numba.njit(cache=True)
def _rates(p0, p1, p2, p3, x0, x1, x2, s, J, K, h0, h1, h2, g0, g1, g2, b0, b1, b2):
    """Derivatives of the seven attitude states at stage time ``s`` (see step)."""
    H0 = J[0, 0] * x0 + J[0, 1] * x1 + J[0, 2] * x2 + h0 + g0 * s
    H1 = J[1, 0] * x0 + J[1, 1] * x1 + J[1, 2] * x2 + h1 + g1 * s
    H2 = J[2, 0] * x0 + J[2, 1] * x1 + J[2, 2] * x2 + h2 + g2 * s
    r0 = b0 - (x1 * H2 - x2 * H1)
    r1 = b1 - (x2 * H0 - x0 * H2)
    r2 = b2 - (x0 * H1 - x1 * H0)
    return (
        # q_dot = 1/2 (q_s omega + q_v x omega ; -q_v . omega)   (eq:att-kinematics-lf)
        0.5 * (p3 * x0 + p1 * x2 - p2 * x1),
        0.5 * (p3 * x1 + p2 * x0 - p0 * x2),
        0.5 * (p3 * x2 + p0 * x1 - p1 * x0),
        -0.5 * (p0 * x0 + p1 * x1 + p2 * x2),
        K[0, 0] * r0 + K[0, 1] * r1 + K[0, 2] * r2,
        K[1, 0] * r0 + K[1, 1] * r1 + K[1, 2] * r2,
        K[2, 0] * r0 + K[2, 1] * r1 + K[2, 2] * r2,
    )


@numba.njit(cache=True)
def rk4_kernel(q, w, ws, tau, T, J, K, axes, inertia, dt):
    """One RK4 step (the algorithm of :func:`step`), in place on ``q`` (4,), ``w`` (3,) and
    ``ws`` (k,), with motor torques ``tau`` (k,) and external torque ``T`` (3,) held; ``J`` and
    ``K`` the torque-form inertia and its inverse, ``axes`` (k, 3), ``inertia`` (k,). Returns
    False (state untouched) if the step is not finite or the quaternion vanished."""
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    w0, w1, w2 = w[0], w[1], w[2]
    g0 = g1 = g2 = 0.0
    h0 = h1 = h2 = 0.0
    for i in range(ws.shape[0]):
        a0, a1, a2 = axes[i, 0], axes[i, 1], axes[i, 2]
        g0 += a0 * tau[i]
        g1 += a1 * tau[i]
        g2 += a2 * tau[i]
        m = inertia[i] * (a0 * w0 + a1 * w1 + a2 * w2 + ws[i])
        h0 += a0 * m
        h1 += a1 * m
        h2 += a2 * m
    b0, b1, b2 = T[0] - g0, T[1] - g1, T[2] - g2
    hd = 0.5 * dt
    k1 = _rates(q0, q1, q2, q3, w0, w1, w2, 0.0, J, K, h0, h1, h2, g0, g1, g2, b0, b1, b2)
    k2 = _rates(
        q0 + hd * k1[0], q1 + hd * k1[1], q2 + hd * k1[2], q3 + hd * k1[3],
        w0 + hd * k1[4], w1 + hd * k1[5], w2 + hd * k1[6], hd,
        J, K, h0, h1, h2, g0, g1, g2, b0, b1, b2,
    )  # fmt: skip
    k3 = _rates(
        q0 + hd * k2[0], q1 + hd * k2[1], q2 + hd * k2[2], q3 + hd * k2[3],
        w0 + hd * k2[4], w1 + hd * k2[5], w2 + hd * k2[6], hd,
        J, K, h0, h1, h2, g0, g1, g2, b0, b1, b2,
    )  # fmt: skip
    k4 = _rates(
        q0 + dt * k3[0], q1 + dt * k3[1], q2 + dt * k3[2], q3 + dt * k3[3],
        w0 + dt * k3[4], w1 + dt * k3[5], w2 + dt * k3[6], dt,
        J, K, h0, h1, h2, g0, g1, g2, b0, b1, b2,
    )  # fmt: skip
    c = dt / 6.0
    y0 = q0 + c * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
    y1 = q1 + c * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
    y2 = q2 + c * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
    y3 = q3 + c * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
    y4 = w0 + c * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4])
    y5 = w1 + c * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5])
    y6 = w2 + c * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6])
    dw0, dw1, dw2 = y4 - w0, y5 - w1, y6 - w2
    total = y0 + y1 + y2 + y3 + y4 + y5 + y6
    for i in range(ws.shape[0]):
        total += ws[i] + dt * tau[i] / inertia[i]
    n = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2 + y3 * y3)
    if not math.isfinite(total) or n < 1e-12:
        return False
    # Normalise and properise (paper, after eq:att-integrate-lf; the rule of Q.normalize).
    if y3 < 0.0:
        n = -n
    elif y3 == 0.0:
        first = y0 if y0 != 0.0 else (y1 if y1 != 0.0 else y2)
        if first < 0.0:
            n = -n
    q[0], q[1], q[2], q[3] = y0 / n, y1 / n, y2 / n, y3 / n
    w[0], w[1], w[2] = y4, y5, y6
    for i in range(ws.shape[0]):
        ws[i] = (
            ws[i]
            + dt * tau[i] / inertia[i]
            - (axes[i, 0] * dw0 + axes[i, 1] * dw1 + axes[i, 2] * dw2)
        )
    return True


@numba.njit(cache=True)
def rk4_batch_kernel(q, w, ws, tau, T, J, K, axes, inertia, dt, ok):
    """:func:`rk4_kernel` over a leading axis: ``q`` (N, 4), ``w`` (N, 3), ``ws`` (N, k),
    ``tau`` (N, k), ``T`` (N, 3), in place; ``ok`` (N,) bool out."""
    for j in range(q.shape[0]):
        ok[j] = rk4_kernel(q[j], w[j], ws[j], tau[j], T[j], J, K, axes, inertia, dt)


@numba.njit(cache=True)
def wheel_torque_kernel(cmd, speeds, limits, friction, alive, max_speed, out):
    """Torque on each wheel [N m]: the command clipped to its limit, zero when failed, zero in the
    direction that would push a wheel at its speed limit further (back-EMF), less viscous
    friction ``c Omega`` (sim.actuators.ReactionWheels)."""
    for i in range(cmd.shape[0]):
        c = cmd[i]
        lim = limits[i]
        tau = (lim if c > lim else (-lim if c < -lim else c)) * alive[i]
        w = speeds[i]
        if tau * w > 0.0 and abs(w) >= max_speed:
            tau = 0.0
        out[i] = tau - friction[i] * w


@numba.njit(cache=True)
def propagate_kernel(
    n,
    dt,
    q,
    w,
    ws,
    cmd,
    limits,
    friction,
    alive,
    max_speed,
    T,
    J,
    K,
    axes,
    inertia,
    tau_out,
    q_hist,
    w_hist,
    h0,
):
    """``n`` attitude ticks with the wheels' torque law evaluated at every tick and the external
    torque ``T`` held (the World's inner loop between its slow updates). In place; ``tau_out``
    holds the last tick's wheel torques; with ``h0 >= 0`` each tick's ``q`` and ``w`` are kept in
    rows ``h0, h0 + 1, ...`` of ``q_hist`` (.., 4) and ``w_hist`` (.., 3) (what the fast sensors
    sample). Returns the number of ticks done (< n if one was not finite: the state is then that
    of the last good tick)."""
    for k in range(n):
        wheel_torque_kernel(cmd, ws, limits, friction, alive, max_speed, tau_out)
        if not rk4_kernel(q, w, ws, tau_out, T, J, K, axes, inertia, dt):
            return k
        if h0 >= 0:
            for i in range(4):
                q_hist[h0 + k, i] = q[i]
            for i in range(3):
                w_hist[h0 + k, i] = w[i]
    return n


@numba.njit(cache=True)
def _remainder_2pi(x):
    """math.remainder(x, 2 pi), exactly (fmod is exact; the correction is exact by Sterbenz)."""
    r = np.fmod(x, 2.0 * math.pi)
    if r > math.pi:
        r -= 2.0 * math.pi
    elif r < -math.pi:
        r += 2.0 * math.pi
    return r


@numba.njit(cache=True)
def gimbal_slew_kernel(n, angle, command, step_max):
    """``n`` ticks of a continuous-rotation gimbal slewing towards ``command`` at most
    ``step_max`` [rad] per tick, the short way round, the angle kept in [-pi, pi]. Returns the
    new angle (tick by tick, so that any split of the ticks gives the same bits)."""
    for _ in range(n):
        err = _remainder_2pi(command - angle)
        if err == 0.0:
            break
        step = max(-step_max, min(step_max, err))
        angle = _remainder_2pi(angle + step)
    return angle


@numba.njit(cache=True)
def propellant_kernel(n, dm_thrusters, dm_sep, masses):
    """``n`` ticks of propellant use: ``masses`` = [spacecraft mass, SEP propellant left,
    thruster propellant used] [kg], in place; the SEP's per-tick ``dm_sep`` is capped by what is
    left (tick by tick, as the World did)."""
    for _ in range(n):
        if dm_thrusters > 0.0:
            masses[2] += dm_thrusters
            masses[0] -= dm_thrusters
        if dm_sep > 0.0:
            dm = min(dm_sep, masses[1])
            masses[1] -= dm
            masses[0] -= dm
