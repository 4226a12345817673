"""The flight software's compiled kernels, all in this one module.

Why together: the fused :func:`control_step_kernel` calls them all, and they share the slew
state's layout. (They were first put together because numba's on-disk cache keys a kernel on
its own source file only, so that a kernel calling another module's kernel ran stale code after
an edit; sim.jit now caches every kernel under a hash of all the kernel modules, so calls
across modules are safe, and the reason left is that they belong together.) Each model's
arithmetic is written once: a scalar form (floats and
tuples of floats in, a tuple out) that the array-writing kernel of the model wraps and that the
fused :func:`control_step_kernel` calls, or (the allocation kernels, whose wheel count varies)
an array kernel that control_step_kernel calls as it is.

Compile time and speed: numba compiles every function apart (0.05 to 0.1 s each, cold), and a
compiled call with array arguments costs reference counting at each step. So the small kernels
that control_step_kernel calls once (slew_profile_kernel, tracking_errors, the allocation
kernels, best_wing_angle) are ``inline="always"``: numba inlines their code into the caller
(called from Python, they compile as any kernel). The larger or shared ones (qnormalize,
slew_reference, tracking_torque, angle_between) are called: their arguments are floats, tuples
of floats and the flight software's own writable C-contiguous arrays, whoever the caller, so
one specialisation serves all (slew_reference_kernel and control_step_kernel, or
tracking_torque_kernel and control_step_kernel, compile that arithmetic once in a process).

The models keep their public functions and re-export their kernels from their modules
(:mod:`awareness.onboard.guidance`, :mod:`.control`, :mod:`.allocation`, :mod:`.pointing`,
:mod:`.flight_software`), which validate the inputs: the kernels here are unchecked.

The kernels, by model:

* Guidance (:class:`awareness.onboard.guidance.EigenAxisSlew`, ``align_attitude``):
  :func:`qnormalize` (sim.models.quaternion.normalize, scalar form),
  :func:`slew_profile_kernel` (EigenAxisSlew.profile), :func:`slew_reference` (scalar form of
  EigenAxisSlew.reference) and :func:`slew_reference_kernel` (its array-writing wrapper), on the
  slew state of the ``SLEW_*`` layout; :func:`_triad` and :func:`align_attitude_kernel`
  (the TRIAD attitude of ``align_attitude``).
* Control (:class:`awareness.onboard.control.TrackingController`): :func:`tracking_errors`
  (error coordinates of the law) and :func:`tracking_torque` (its torque), scalar forms, and
  their wrappers :func:`tracking_errors_kernel` and :func:`tracking_torque_kernel`.
* Allocation (:mod:`awareness.onboard.allocation`): :func:`wheel_torques_kernel`
  (WheelAllocator.allocate), :func:`desat_update_kernel` (Desaturation.update) and
  :func:`desat_torque_kernel` (Desaturation.torque_b).
* Pointing (:func:`awareness.onboard.pointing.best_wing_angle_rad`): :func:`best_wing_angle`
  (scalar form) and its wrapper :func:`best_wing_angle_kernel`.
* Telemetry: :func:`angle_between` (sim.models.quaternion.angle_between, scalar form).
* The flight software's control step (:class:`awareness.onboard.flight_software.FlightSoftware`):
  :func:`control_step_kernel`, calling the scalar forms and kernels above, on the arrays of the
  ``CFG_*`` layout that flight_software._ControlStepArrays makes.

tests/test_fsw_kernels.py pins every kernel here to an independent reference (the Python forms
these replaced) and the fused step to the unfused path through the models' public functions.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# --- layouts ---------------------------------------------------------------------------------
# A global's value is compiled into the cached kernels that read it: the layouts live here, with
# their readers, and the Python code building the arrays imports them from here.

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

#: Size of Desaturation._params: (start, stop, gain, max torque, h_target (3)).
DESAT_PARAMS_SIZE = 7

#: Layout of the control step's ``cfg`` (float64; flight_software._ControlStepArrays): the
#: controller's lambda, J and K (row-major), the wheels' torque and speed limits and axial
#: inertia, the Desaturation's parameters, the wings' degeneracy threshold, the antenna
#: boresight (body), then the axial inertias of the body's rotors (n_rotors) and the weights
#: of the wings (n_wings).
CFG_LAMBDA = 0
CFG_J = 1  # (9)
CFG_K = 10  # (9)
CFG_TAU_MAX = 19
CFG_SPEED_MAX = 20
CFG_WHEEL_INERTIA = 21
CFG_DESAT = 22  # (DESAT_PARAMS_SIZE)
CFG_WING_TOL = CFG_DESAT + DESAT_PARAMS_SIZE
CFG_ANTENNA = CFG_WING_TOL + 1  # (3)
CFG_ROTOR_INERTIA = CFG_ANTENNA + 3  # (n_rotors), then the wings' weights (n_wings)

_PARALLEL_SIN_TOL = 1e-9  # align_attitude: |p x s| below this is "parallel"


# --- guidance: quaternions, the eigen-axis slew, the TRIAD attitude ----------------------------
# The slew reference is evaluated at every control step while a slew lasts (hours of a day),
# and the SCIENCE target (align_attitude) at every executive step: as numpy and scipy on
# 3-vectors they cost some 6 us and 250 us a call. The quaternion arithmetic is
# sim.models.quaternion's (multiply, from_rotvec, normalize with its tie-break) written out in
# scalar form, because a kernel cannot call those Python functions.


@numba.njit(cache=True)
def qnormalize(x, y, z, w):
    """Q.normalize: unit, scalar part >= 0; at w == 0 the first non-zero vector component > 0."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if w < 0.0:
        n = -n
    elif w == 0.0:
        first = x if x != 0.0 else (y if y != 0.0 else z)
        if first < 0.0:
            n = -n
    return x / n, y / n, z / n, w / n


@numba.njit(cache=True, inline="always")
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
def slew_reference(state, t_s):
    """EigenAxisSlew.reference at ``t_s`` [s] as one 10-tuple: ``q_ref_i_b`` (4, scalar last),
    ``omega_ref_b`` [rad/s] and ``omega_dot_ref_b`` [rad/s^2] (reference body axes)."""
    theta, rate, accel = slew_profile_kernel(state, t_s)
    ex, ey, ez = state[SLEW_AXIS], state[SLEW_AXIS + 1], state[SLEW_AXIS + 2]
    if theta >= state[SLEW_ANGLE]:
        qx, qy = state[SLEW_Q_TARGET], state[SLEW_Q_TARGET + 1]
        qz, qw = state[SLEW_Q_TARGET + 2], state[SLEW_Q_TARGET + 3]
    else:
        # q0 (x) exp(theta e), normalised (Q.from_rotvec, Q.multiply, Q.normalize).
        x, y, z = theta * ex, theta * ey, theta * ez
        ang = math.sqrt(x * x + y * y + z * z)
        if ang < 1e-8:
            bx, by, bz, bw = qnormalize(0.5 * x, 0.5 * y, 0.5 * z, 1.0 - ang * ang / 8.0)
        else:
            sa = math.sin(0.5 * ang) / ang
            bx, by, bz, bw = sa * x, sa * y, sa * z, math.cos(0.5 * ang)
        px, py = state[SLEW_Q0], state[SLEW_Q0 + 1]
        pz, pw = state[SLEW_Q0 + 2], state[SLEW_Q0 + 3]
        qx, qy, qz, qw = qnormalize(
            pw * bx + bw * px + py * bz - pz * by,
            pw * by + bw * py + pz * bx - px * bz,
            pw * bz + bw * pz + px * by - py * bx,
            pw * bw - px * bx - py * by - pz * bz,
        )
    return (
        qx, qy, qz, qw,
        rate * ex, rate * ey, rate * ez,
        accel * ex, accel * ey, accel * ez,
    )  # fmt: skip


@numba.njit(cache=True)
def slew_reference_kernel(state, t_s, out):
    """:func:`slew_reference` into ``out`` (10,): ``q_ref_i_b`` (4), ``omega_ref_b`` (3),
    ``omega_dot_ref_b`` (3)."""
    ref = slew_reference(state, t_s)
    for i in range(10):
        out[i] = ref[i]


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
    """TRIAD attitude of ``align_attitude`` into ``q`` (4,) (``q_i_b``, scalar last,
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
    q[0], q[1], q[2], q[3] = qnormalize(q[0] / n, q[1] / n, q[2] / n, q[3] / n)
    return 0


# --- control: the tracking law ---------------------------------------------------------------
# The law runs at every control step for simulated days: as numpy on 3-vectors (about 1 us a
# call) it cost tens of microseconds, as plain Python floats about 9 us; compiled it is well
# under a microsecond. The law (awareness.onboard.control's module docstring) in scalar form:
# quaternions are 4-tuples (scalar last), vectors 3-tuples, J and K row-major 9-tuples.


@numba.njit(cache=True, inline="always")
def _to_body(ex, ey, ez, es, v1, v2, v3):
    """``R_e^T v`` (reference axes -> body axes) for the unit error quaternion ``q_e`` =
    (ex, ey, ez, es), scalar last: ``v + 2 q_v x (q_v x v) - 2 q_s (q_v x v)``."""
    t1 = ey * v3 - ez * v2
    t2 = ez * v1 - ex * v3
    t3 = ex * v2 - ey * v1
    return (
        v1 + 2.0 * ((ey * t3 - ez * t2) - es * t1),
        v2 + 2.0 * ((ez * t1 - ex * t3) - es * t2),
        v3 + 2.0 * ((ex * t2 - ey * t1) - es * t3),
    )


@numba.njit(cache=True, inline="always")
def tracking_errors(q, w, q_ref, w_ref, wdot_ref, lam):
    """Error coordinates of the law: ``(e, omega_e, s, omega_r, omega_r_dot)``, 3-tuples in
    body axes (rad, rad/s, rad/s^2).

    ``q``, ``q_ref``: ``q_i_b`` (4-tuples, scalar last); ``w``, ``w_ref``, ``wdot_ref``: body
    rates [rad/s] and reference acceleration [rad/s^2] (3-tuples, reference body axes);
    ``lam`` [1/s]. Raises ValueError when the error quaternion has no direction (non-unit
    inputs)."""
    x, y, z, w0 = q
    a, b, c, d = q_ref
    w1, w2, w3 = w
    r1, r2, r3 = w_ref
    d1, d2, d3 = wdot_ref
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
    # The reference rate and acceleration in body axes (R_e^T, _to_body).
    wd1, wd2, wd3 = _to_body(ex, ey, ez, es, r1, r2, r3)
    a1, a2, a3 = _to_body(ex, ey, ez, es, d1, d2, d3)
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
    return (
        (e1, e2, e3),
        (we1, we2, we3),
        (we1 + lam * e1, we2 + lam * e2, we3 + lam * e3),
        (wd1 - lam * e1, wd2 - lam * e2, wd3 - lam * e3),
        (
            a1 + (wd2 * w3 - wd3 * w2) - lam * g1,
            a2 + (wd3 * w1 - wd1 * w3) - lam * g2,
            a3 + (wd1 * w2 - wd2 * w1) - lam * g3,
        ),
    )


@numba.njit(cache=True)
def tracking_torque(q, w, h, q_ref, w_ref, wdot_ref, J, K, lam):
    """Control torque of the law, ``u = J omega_r_dot - (J omega + h) x omega_r - K s``
    [N m, body axes], as a 3-tuple.

    Inputs as :func:`tracking_errors`, plus ``h`` (3-tuple) the rotors' momentum with their
    inertial axial rates [N m s] and ``J``, ``K`` (row-major 9-tuples) [kg m^2, N m s]."""
    _, _, s, o, p = tracking_errors(q, w, q_ref, w_ref, wdot_ref, lam)
    s1, s2, s3 = s
    o1, o2, o3 = o
    p1, p2, p3 = p
    w1, w2, w3 = w
    J00, J01, J02, J10, J11, J12, J20, J21, J22 = J
    K00, K01, K02, K10, K11, K12, K20, K21, K22 = K
    H1 = J00 * w1 + J01 * w2 + J02 * w3 + h[0]
    H2 = J10 * w1 + J11 * w2 + J12 * w3 + h[1]
    H3 = J20 * w1 + J21 * w2 + J22 * w3 + h[2]
    return (
        J00 * p1 + J01 * p2 + J02 * p3 - (H2 * o3 - H3 * o2) - (K00 * s1 + K01 * s2 + K02 * s3),
        J10 * p1 + J11 * p2 + J12 * p3 - (H3 * o1 - H1 * o3) - (K10 * s1 + K11 * s2 + K12 * s3),
        J20 * p1 + J21 * p2 + J22 * p3 - (H1 * o2 - H2 * o1) - (K20 * s1 + K21 * s2 + K22 * s3),
    )


@numba.njit(cache=True)
def tracking_errors_kernel(q, w, q_ref, w_ref, wdot_ref, lam, out):
    """:func:`tracking_errors` into ``out`` (5, 3): rows ``e``, ``omega_e``, ``s``,
    ``omega_r``, ``omega_r_dot``. ``q``, ``q_ref``: (4,); ``w``, ``w_ref``, ``wdot_ref``: (3,)."""
    rows = tracking_errors(
        (q[0], q[1], q[2], q[3]),
        (w[0], w[1], w[2]),
        (q_ref[0], q_ref[1], q_ref[2], q_ref[3]),
        (w_ref[0], w_ref[1], w_ref[2]),
        (wdot_ref[0], wdot_ref[1], wdot_ref[2]),
        lam,
    )
    for r in range(5):
        out[r, 0], out[r, 1], out[r, 2] = rows[r]


@numba.njit(cache=True)
def tracking_torque_kernel(q, w, h, q_ref, w_ref, wdot_ref, J, K, lam, u):
    """:func:`tracking_torque` into ``u`` (3,). Arrays: ``q``, ``q_ref`` (4,); ``w``, ``h``,
    ``w_ref``, ``wdot_ref`` (3,); ``J``, ``K`` (3, 3)."""
    u[0], u[1], u[2] = tracking_torque(
        (q[0], q[1], q[2], q[3]),
        (w[0], w[1], w[2]),
        (h[0], h[1], h[2]),
        (q_ref[0], q_ref[1], q_ref[2], q_ref[3]),
        (w_ref[0], w_ref[1], w_ref[2]),
        (wdot_ref[0], wdot_ref[1], wdot_ref[2]),
        (J[0, 0], J[0, 1], J[0, 2], J[1, 0], J[1, 1], J[1, 2], J[2, 0], J[2, 1], J[2, 2]),
        (K[0, 0], K[0, 1], K[0, 2], K[1, 0], K[1, 1], K[1, 2], K[2, 0], K[2, 1], K[2, 2]),
        lam,
    )


# --- allocation: wheels and momentum management -----------------------------------------------
# Allocation runs at every control step: as numpy on 3- and 4-vectors (a dozen calls of about
# 1 us each, and the validation) it cost some 40 us a step. The number of wheels varies, so
# these take arrays; they write into arrays they are handed.


@numba.njit(cache=True, inline="always")
def wheel_torques_kernel(A_pinv, max_torque_nm, u_b, tau):
    """Motor torques ``tau = -A^+ u`` [N m] into ``tau`` (n,), scaled uniformly to
    ``max_torque_nm``; returns the scale in (0, 1]. ``A_pinv`` (n, 3), ``u_b`` (3,) [N m, body]."""
    peak = 0.0
    for i in range(tau.shape[0]):
        tau[i] = -(A_pinv[i, 0] * u_b[0] + A_pinv[i, 1] * u_b[1] + A_pinv[i, 2] * u_b[2])
        peak = max(peak, abs(tau[i]))
    scale = 1.0
    if peak > max_torque_nm:
        scale = max_torque_nm / peak
        for i in range(tau.shape[0]):
            tau[i] = tau[i] * scale
    return scale


@numba.njit(cache=True, inline="always")
def desat_update_kernel(active, axes_b, A_pinv, inertia, max_speed, params, w):
    """Desaturation.update: the new state of the hysteresis. ``axes_b`` (n, 3), ``A_pinv``
    (n, 3), ``inertia`` [kg m^2] and ``max_speed`` [rad/s] of the wheels; ``params`` the
    Desaturation's (start, stop, gain, max torque, h_target (3)); ``w`` (n,) speeds [rad/s]."""
    n = w.shape[0]
    if not active:
        peak = 0.0
        for i in range(n):
            peak = max(peak, abs(w[i]))
        return peak > params[0] * max_speed
    # Momentum still to remove, h - h_target with h = I_w A w, carried by minimum-norm speeds.
    e0 = e1 = e2 = 0.0
    for i in range(n):
        e0 += axes_b[i, 0] * w[i]
        e1 += axes_b[i, 1] * w[i]
        e2 += axes_b[i, 2] * w[i]
    e0, e1, e2 = inertia * e0 - params[4], inertia * e1 - params[5], inertia * e2 - params[6]
    peak = 0.0
    for i in range(n):
        peak = max(peak, abs((A_pinv[i, 0] * e0 + A_pinv[i, 1] * e1 + A_pinv[i, 2] * e2) / inertia))
    return not peak < params[1] * max_speed


@numba.njit(cache=True, inline="always")
def desat_torque_kernel(axes_b, inertia, params, w, T):
    """Desaturation.torque_b into ``T`` (3,): ``-gain (h - h_target)`` [N m], magnitude-limited
    (arguments as :func:`desat_update_kernel`)."""
    h0 = h1 = h2 = 0.0
    for i in range(w.shape[0]):
        h0 += axes_b[i, 0] * w[i]
        h1 += axes_b[i, 1] * w[i]
        h2 += axes_b[i, 2] * w[i]
    g = params[2]
    T[0] = -g * (inertia * h0 - params[4])
    T[1] = -g * (inertia * h1 - params[5])
    T[2] = -g * (inertia * h2 - params[6])
    n = math.sqrt(T[0] * T[0] + T[1] * T[1] + T[2] * T[2])
    if n > params[3]:
        c = params[3] / n
        T[0], T[1], T[2] = T[0] * c, T[1] * c, T[2] * c


# --- pointing: the wings' best gimbal angle -----------------------------------------------------
# The wings are commanded at every control step (as numpy on 3-vectors this cost about 15 us a
# call).


@numba.njit(cache=True, inline="always")
def best_wing_angle(A, B, w, tol, u0, u1, u2):
    """best_wing_angle_rad for the wing_kernel_args ``A``, ``B`` (J, 3), ``w`` (J,), ``tol`` of
    the arrays and a finite Sun direction ``(u0, u1, u2)`` in body axes (normalised here); NaN
    when it is zero."""
    n = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    if not n > 0.0 or not math.isfinite(n):
        return math.nan
    u0, u1, u2 = u0 / n, u1 / n, u2 / n
    a = 0.0
    b = 0.0
    for j in range(w.shape[0]):  # w @ (A @ u), w @ (B @ u)
        a += w[j] * (A[j, 0] * u0 + A[j, 1] * u1 + A[j, 2] * u2)
        b += w[j] * (B[j, 0] * u0 + B[j, 1] * u1 + B[j, 2] * u2)
    if math.hypot(a, b) <= tol:
        return 0.0
    return math.atan2(b, a)


@numba.njit(cache=True)
def best_wing_angle_kernel(A, B, w, tol, u_sun_b):
    """:func:`best_wing_angle` for the Sun direction ``u_sun_b`` (3,) in body axes."""
    return best_wing_angle(A, B, w, tol, u_sun_b[0], u_sun_b[1], u_sun_b[2])


# --- telemetry ---------------------------------------------------------------------------------


@numba.njit(cache=True)
def angle_between(px, py, pz, pw, qx, qy, qz, qw):
    """Q.angle_between [rad] (the properising sign of Q.normalize cannot change it)."""
    n = math.sqrt(px * px + py * py + pz * pz + pw * pw)
    px, py, pz, pw = -px / n, -py / n, -pz / n, pw / n  # conj(normalize(p))
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    dx = pw * qx + qw * px + py * qz - pz * qy
    dy = pw * qy + qw * py + pz * qx - px * qz
    dz = pw * qz + qw * pz + px * qy - py * qx
    dw = pw * qw - px * qx - py * qy - pz * qz
    return 2.0 * math.atan2(math.sqrt(dx * dx + dy * dy + dz * dz), abs(dw))


# --- the flight software's control step ----------------------------------------------------------
# At 1 Hz for simulated days the control step is the flight software's inner loop: through the
# models' public functions (each validating its inputs, numpy on 3-vectors at about 1 us a call)
# it cost some 150-250 us a step. control_step_kernel does the whole per-step arithmetic in one
# compiled call, on arrays prepared once (flight_software._ControlStepArrays): the guidance
# reference (slew_reference, or the held target), the rotor momentum
# (sim.models.attitude.wheel_momentum_b with omega_b, written out), the tracking law
# (tracking_torque), the desaturation hysteresis and dumping torque and the wheel allocation
# (desat_update_kernel, desat_torque_kernel, wheel_torques_kernel), the wing angle
# (best_wing_angle of the Sun in body axes), the antenna's angle to Earth, and the two error
# angles of the telemetry (angle_between).
#
# One explicit signature, compiled (or loaded from the cache) at import: the knowledge inputs
# are read-only, any-layout arrays, so that whatever arrays a knowledge source hands over (the
# estimators' are partly read-only, or strided) convert to it instead of compiling another
# specialisation of the largest kernel. The slew state, cfg, geom and out are the flight
# software's own writable C-contiguous arrays (EigenAxisSlew._state, _ControlStepArrays): typed
# so, slew_reference has the one specialisation that slew_reference_kernel uses too (and the
# slices handed to the inlined kernels are C-contiguous, as the models' own arrays).
_RO1 = numba.types.Array(numba.types.float64, 1, "A", readonly=True)
_C1 = numba.types.Array(numba.types.float64, 1, "C")
_C2 = numba.types.Array(numba.types.float64, 2, "C")
_B, _F8, _I8 = numba.types.boolean, numba.types.float64, numba.types.int64
_CONTROL_STEP_SIG = numba.types.Tuple((_B, _F8, _F8, _F8, _F8))(
    _F8, _RO1, _RO1, _RO1, _RO1, _RO1, _C1, _B, _RO1, _B, _C1, _C2, _I8, _I8, _C1,
)  # fmt: skip


@numba.njit(_CONTROL_STEP_SIG, cache=True)
def control_step_kernel(
    t_s,
    q,
    w,
    speeds,
    r_sc_sun_i,
    r_earth_sun_i,
    slew,
    has_slew,
    q_target,
    desat_active,
    cfg,
    geom,
    n_rotors,
    n_wings,
    out,
):
    """One control step's arithmetic (see the section comment); unchecked.

    Knowledge: ``t_s`` [s], ``q`` (4,) ``q_i_b`` scalar last, ``w`` (3,) body rate [rad/s],
    ``speeds`` (n,) wheel speeds relative to the body [rad/s], ``r_sc_sun_i`` and
    ``r_earth_sun_i`` (3,) [m] (inertial). Guidance: ``slew`` the EigenAxisSlew state (SLEW_*
    layout, used while ``has_slew`` and the slew has not ended), else the held ``q_target``
    (4,). ``desat_active``: the hysteresis state. ``cfg`` (CFG_* layout), ``geom`` (rows of 3:
    the wheels' A^+ (n rows), their axes (n), the rotor axes (n_rotors), the wings' Rodrigues
    parts A and B (n_wings each)), ``n_rotors``, ``n_wings``: flight_software._ControlStepArrays.

    Writes ``out`` (6 + n): the control torque ``u_b`` [N m, body], the desaturation torque
    request [N m, body] (when the desaturation is active) and the wheel motor torques [N m]
    (when it is not: with the thrusters firing the wheels take ``u_b`` minus what the
    thrusters achieve, allocated by the caller). Returns ``(desat_active, wing_angle_rad,
    pointing_error_rad, tracking_error_rad, cos_antenna_earth)``; the wing angle and the
    cosine are NaN when the Sun or Earth direction is undefined (zero vector).
    """
    n = speeds.shape[0]
    # 1. Guidance: the slew's reference while it lasts (EigenAxisSlew.done), else the held
    # target at rest.
    if has_slew and not slew[SLEW_DURATION] - (t_s - slew[SLEW_T0]) <= slew[SLEW_END_TOL]:
        ref = slew_reference(slew, t_s)
    else:
        ref = (
            q_target[0], q_target[1], q_target[2], q_target[3],
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        )  # fmt: skip
    # 2. Rotor momentum with inertial axial rates (wheel_momentum_b with omega_b): the body's
    # rotors (wheels, then locked wings at zero relative speed), h = sum I_r a_r (a_r . w + s_r).
    w1, w2, w3 = w[0], w[1], w[2]
    h1 = h2 = h3 = 0.0
    r0 = 2 * n
    for r in range(n_rotors):
        a0, a1, a2 = geom[r0 + r, 0], geom[r0 + r, 1], geom[r0 + r, 2]
        sr = (speeds[r] if r < n else 0.0) + (a0 * w1 + a1 * w2 + a2 * w3)
        ir = cfg[CFG_ROTOR_INERTIA + r]
        h1 += a0 * ir * sr
        h2 += a1 * ir * sr
        h3 += a2 * ir * sr
    # 3. Tracking law.
    J, K = CFG_J, CFG_K
    u1, u2, u3 = tracking_torque(
        (q[0], q[1], q[2], q[3]),
        (w1, w2, w3),
        (h1, h2, h3),
        (ref[0], ref[1], ref[2], ref[3]),
        (ref[4], ref[5], ref[6]),
        (ref[7], ref[8], ref[9]),
        (cfg[J], cfg[J + 1], cfg[J + 2], cfg[J + 3], cfg[J + 4],
         cfg[J + 5], cfg[J + 6], cfg[J + 7], cfg[J + 8]),
        (cfg[K], cfg[K + 1], cfg[K + 2], cfg[K + 3], cfg[K + 4],
         cfg[K + 5], cfg[K + 6], cfg[K + 7], cfg[K + 8]),
        cfg[CFG_LAMBDA],
    )  # fmt: skip
    out[0], out[1], out[2] = u1, u2, u3
    # 4. Desaturation hysteresis and dumping torque; the wheel allocation when the thrusters
    # are off.
    A_pinv, axes = geom[:n], geom[n : 2 * n]
    I_w, params = cfg[CFG_WHEEL_INERTIA], cfg[CFG_DESAT : CFG_DESAT + DESAT_PARAMS_SIZE]
    active = desat_update_kernel(
        desat_active, axes, A_pinv, I_w, cfg[CFG_SPEED_MAX], params, speeds
    )
    if active:
        desat_torque_kernel(axes, I_w, params, speeds, out[3:6])
    else:
        out[3] = out[4] = out[5] = 0.0
        wheel_torques_kernel(A_pinv, cfg[CFG_TAU_MAX], out[:3], out[6:])
    # 5. The Sun in body axes, R_i_b^T unit(-r_sc_sun_i), and the wings' best angle.
    x, y, z, qw = q[0], q[1], q[2], q[3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = qw * x, qw * y, qw * z
    R00, R01, R02 = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
    R10, R11, R12 = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
    R20, R21, R22 = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
    rn = math.sqrt(r_sc_sun_i[0] ** 2 + r_sc_sun_i[1] ** 2 + r_sc_sun_i[2] ** 2)
    v0, v1, v2 = -r_sc_sun_i[0] / rn, -r_sc_sun_i[1] / rn, -r_sc_sun_i[2] / rn
    ga, gb = 2 * n + n_rotors, 2 * n + n_rotors + n_wings
    jw = CFG_ROTOR_INERTIA + n_rotors
    wing = best_wing_angle(
        geom[ga:gb],
        geom[gb : gb + n_wings],
        cfg[jw : jw + n_wings],
        cfg[CFG_WING_TOL],
        R00 * v0 + R10 * v1 + R20 * v2,
        R01 * v0 + R11 * v1 + R21 * v2,
        R02 * v0 + R12 * v1 + R22 * v2,
    )
    # 6. The antenna boresight's cosine to Earth (R_i_b antenna_b . unit(r_earth - r_sc)).
    ab0, ab1, ab2 = cfg[CFG_ANTENNA], cfg[CFG_ANTENNA + 1], cfg[CFG_ANTENNA + 2]
    e0 = r_earth_sun_i[0] - r_sc_sun_i[0]
    e1 = r_earth_sun_i[1] - r_sc_sun_i[1]
    e2 = r_earth_sun_i[2] - r_sc_sun_i[2]
    en = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    cos_beam = math.nan
    if en > 0.0 and math.isfinite(en):
        cos_beam = (
            (R00 * ab0 + R01 * ab1 + R02 * ab2) * (e0 / en)
            + (R10 * ab0 + R11 * ab1 + R12 * ab2) * (e1 / en)
            + (R20 * ab0 + R21 * ab1 + R22 * ab2) * (e2 / en)
        )
    # 7. Telemetry: the angles to the mode's target and to the guidance reference.
    perr = angle_between(x, y, z, qw, q_target[0], q_target[1], q_target[2], q_target[3])
    terr = angle_between(x, y, z, qw, ref[0], ref[1], ref[2], ref[3])
    return active, wing, perr, terr, cos_beam
