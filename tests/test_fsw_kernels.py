"""The flight software's compiled kernels (awareness.onboard.kernels) against the numpy /
plain-Python forms they replace.

Reference values: the functions ``_ref_*`` below are the implementations of
awareness.onboard.control, .guidance, .pointing, .allocation and awareness.harness.knowledge as
they stood at commit 14f7c05 (before the kernels), copied here verbatim but for names, and
sim.models.attitude.wheel_momentum_b / sim.models.quaternion (unchanged). They are the
independent reference: no kernel's arithmetic is derived from them or shares code with them.
Every kernel (each scalar form and each array-writing wrapper) is held to them on random inputs
to 1e-12 relative (of the largest component) or better; the fused control step
(kernels.control_step_kernel, through FlightSoftware(compiled=True)) is held to the unfused path
through the public functions (FlightSoftware(compiled=False)), state by state and along a
closed loop. ``PINNED`` names, for every kernel of awareness.onboard.kernels, the test that pins
it (test_every_kernel_is_pinned checks that none is missing).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numba.core.dispatcher import Dispatcher
from scipy.optimize import nnls

from awareness.harness.closed_loop import fsw_config
from awareness.harness.knowledge import PERFECT, PerfectKnowledge
from awareness.harness.runner import build
from awareness.onboard import allocation, control, pointing
from awareness.onboard import flight_software as F
from awareness.onboard import guidance as G
from awareness.onboard import kernels as K
from awareness.onboard.allocation import (
    Desaturation,
    ThrusterAllocator,
    WheelAllocator,
    allocate_actuators,
    desat_torque_kernel,
    desat_update_kernel,
    wheel_torques_kernel,
)
from awareness.onboard.control import (
    TrackingController,
    tracking_errors_kernel,
    tracking_torque_kernel,
)
from awareness.onboard.executive import Mode
from awareness.onboard.flight_software import FlightSoftware
from awareness.onboard.guidance import EigenAxisSlew, align_attitude
from awareness.onboard.knowledge import Knowledge
from awareness.onboard.pointing import (
    _wing_parts,
    best_wing_angle_kernel,
    best_wing_angle_rad,
    power_with_best_wings_w,
    target_pointing_attitude,
    wing_kernel_args,
)
from sim.models import attitude as A
from sim.models import quaternion as Q
from sim.models.design import couple_thruster_layout
from sim.models.frames import unit
from sim.scenario import default_scenario

REL = 1e-12
N = 300  # random cases per kernel


def _close(a, b, rel: float = REL) -> None:
    """``a`` equals the reference ``b`` to ``rel`` of its largest component (a zero reference:
    to 1e-300 absolute)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(float(np.max(np.abs(b))), 1e-300) if b.size else 1.0
    np.testing.assert_allclose(a, b, rtol=0.0, atol=rel * scale)


def _rand_quat(rng: np.random.Generator) -> np.ndarray:
    return Q.normalize(rng.standard_normal(4))


@pytest.fixture(scope="module")
def fsw_run():
    """A default-scenario run on perfect knowledge (sensors off), not started."""
    return build(default_scenario(), with_sensors=False, knowledge="perfect")


# --- references: the pre-kernel implementations (commit 14f7c05) ---------------------------
# The independent reference the kernels are pinned to (kept as they were, on purpose: they are
# not the kernels' code, so an error in a kernel cannot hide in them).


def _ref_core(lam, q_i_b, omega_b, q_ref_i_b, omega_ref_b, omega_dot_ref_b):
    """TrackingController._core of commit 14f7c05 (plain Python floats)."""
    x, y, z, w0 = (float(v) for v in q_i_b)
    a, b, c, d = (float(v) for v in q_ref_i_b)
    w1, w2, w3 = (float(v) for v in omega_b)
    r1, r2, r3 = (float(v) for v in omega_ref_b)
    d1, d2, d3 = (float(v) for v in omega_dot_ref_b)
    pa, pb, pc, pd = -a, -b, -c, d
    ex = pd * x + w0 * pa + pb * z - pc * y
    ey = pd * y + w0 * pb + pc * x - pa * z
    ez = pd * z + w0 * pc + pa * y - pb * x
    es = pd * w0 - pa * x - pb * y - pc * z
    n = math.sqrt(ex * ex + ey * ey + ez * ez + es * es)
    if es < 0.0:
        n = -n
    ex, ey, ez, es = ex / n, ey / n, ez / n, es / n
    sh = math.sqrt(ex * ex + ey * ey + ez * ez)
    k = 2.0 if sh < 1e-12 else 2.0 * math.atan2(sh, es) / sh
    e1, e2, e3 = k * ex, k * ey, k * ez
    ang = sh * k

    def rt(v1, v2, v3):
        t1 = ey * v3 - ez * v2
        t2 = ez * v1 - ex * v3
        t3 = ex * v2 - ey * v1
        return (
            v1 + 2.0 * ((ey * t3 - ez * t2) - es * t1),
            v2 + 2.0 * ((ez * t1 - ex * t3) - es * t2),
            v3 + 2.0 * ((ex * t2 - ey * t1) - es * t3),
        )

    wd1, wd2, wd3 = rt(r1, r2, r3)
    a1, a2, a3 = rt(d1, d2, d3)
    we1, we2, we3 = w1 - wd1, w2 - wd2, w3 - wd3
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
    w_r = (wd1 - lam * e1, wd2 - lam * e2, wd3 - lam * e3)
    w_r_dot = (
        a1 + (wd2 * w3 - wd3 * w2) - lam * g1,
        a2 + (wd3 * w1 - wd1 * w3) - lam * g2,
        a3 + (wd1 * w2 - wd2 * w1) - lam * g3,
    )
    s = (we1 + lam * e1, we2 + lam * e2, we3 + lam * e3)
    return (e1, e2, e3), (we1, we2, we3), s, w_r, w_r_dot


def _ref_torque(ctrl, q, w, h, q_ref, w_ref, wdot_ref):
    """TrackingController.torque of commit 14f7c05."""
    _, _, s, o, p = _ref_core(ctrl.lambda_per_s, q, w, q_ref, w_ref, wdot_ref)
    J, K = ctrl.J_b.reshape(-1).tolist(), ctrl.K_nms.reshape(-1).tolist()
    H = [J[3 * i] * w[0] + J[3 * i + 1] * w[1] + J[3 * i + 2] * w[2] + h[i] for i in range(3)]
    cross = (H[1] * o[2] - H[2] * o[1], H[2] * o[0] - H[0] * o[2], H[0] * o[1] - H[1] * o[0])
    return np.array(
        [
            J[3 * i] * p[0] + J[3 * i + 1] * p[1] + J[3 * i + 2] * p[2] - cross[i]
            - (K[3 * i] * s[0] + K[3 * i + 1] * s[1] + K[3 * i + 2] * s[2])
            for i in range(3)
        ]
    )  # fmt: skip


def _ref_profile(slew: EigenAxisSlew, t_s: float):
    """EigenAxisSlew.profile of commit 14f7c05."""
    t = float(t_s) - slew.t0_s
    a, ta, tc, w = slew.max_accel_rad_s2, slew.t_acc_s, slew.t_coast_s, slew.peak_rate_rad_s
    if t <= 0.0 or slew.angle_rad == 0.0:
        return 0.0, 0.0, 0.0
    if t < ta:
        return 0.5 * a * t * t, a * t, a
    theta_acc = 0.5 * a * ta * ta
    if t < ta + tc:
        return theta_acc + w * (t - ta), w, 0.0
    r = slew.duration_s - t
    if r > slew._end_tol_s:
        return slew.angle_rad - 0.5 * a * r * r, a * r, -a
    return slew.angle_rad, 0.0, 0.0


def _ref_reference(slew: EigenAxisSlew, t_s: float):
    """EigenAxisSlew.reference of commit 14f7c05."""
    theta, rate, accel = _ref_profile(slew, t_s)
    e = slew.axis_b
    if theta >= slew.angle_rad:
        q_ref = slew.q_target.copy()
    else:
        q_ref = Q.normalize(Q.multiply(slew.q0, Q.from_rotvec(theta * e)))
    return q_ref, rate * e, accel * e


def _ref_align(primary_b, primary_target_i, secondary_b, secondary_target_i):
    """align_attitude of commit 14f7c05 (valid inputs)."""
    p_b, p_i, s_b, s_i = (unit(np.asarray(v, dtype=float)) for v in
                          (primary_b, primary_target_i, secondary_b, secondary_target_i))  # fmt: skip

    def triad(p, s):
        c = np.cross(p, s)
        t2 = c / float(np.linalg.norm(c))
        return np.column_stack([p, t2, np.cross(p, t2)])

    return Q.from_matrix(triad(p_i, s_i) @ triad(p_b, s_b).T)


def _ref_best_wing(arrays, u_sun_b) -> float:
    """best_wing_angle_rad of commit 14f7c05."""
    u = unit(np.asarray(u_sun_b, dtype=float))
    Aw, Bw, _ = _wing_parts(arrays)
    w = arrays.aep_m2 * arrays.gimballed
    a = float(w @ (Aw @ u))
    b = float(w @ (Bw @ u))
    if math.hypot(a, b) <= 1e-12 * max(1.0, float(np.sum(w))):
        return 0.0
    return math.atan2(b, a)


def _ref_target_pointing(arrays, boresight_b, u_target_i, u_sun_i, n_roll):
    """target_pointing_attitude of commit 14f7c05 (its align_attitude: _ref_align)."""
    bs, ut, us = (unit(np.asarray(v, dtype=float)) for v in (boresight_b, u_target_i, u_sun_i))
    helper = np.eye(3)[int(np.argmin(np.abs(bs)))]
    helper_i = np.eye(3)[int(np.argmin(np.abs(ut)))]
    q0 = _ref_align(bs, ut, helper, helper_i)
    u0_b = Q.rotate_inverse(q0, us)
    rolls = np.linspace(0.0, 2.0 * math.pi, int(n_roll), endpoint=False)
    c, s = np.cos(rolls)[:, None], np.sin(rolls)[:, None]
    par = bs * float(bs @ u0_b)
    U = c * (u0_b - par) - s * np.cross(bs, u0_b)[None, :] + par
    p, _ = power_with_best_wings_w(arrays, U / np.linalg.norm(U, axis=1)[:, None], 1.0)
    r = float(rolls[int(np.argmax(p))])
    return Q.normalize(Q.multiply(q0, Q.from_rotvec(r * bs)))


def _ref_wheel_torques(wheels: WheelAllocator, u):
    """WheelAllocator.allocate's torques and scale of commit 14f7c05."""
    tau = -(wheels.A_pinv @ u)
    peak = float(np.max(np.abs(tau)))
    scale = 1.0
    if peak > wheels.max_torque_nm:
        scale = wheels.max_torque_nm / peak
        tau = tau * scale
    return tau, scale


def _ref_desat_update(desat: Desaturation, active, wheels: WheelAllocator, w) -> bool:
    """Desaturation.update of commit 14f7c05."""
    lim = wheels.max_speed_rad_s
    if not active:
        return bool(np.max(np.abs(w)) > desat.start_fraction * lim)
    excess = wheels.wheel_inertia_kg_m2 * (wheels.A @ w) - np.asarray(desat.h_target_b)
    speeds = (wheels.A_pinv @ excess) / wheels.wheel_inertia_kg_m2
    return not bool(np.max(np.abs(speeds)) < desat.stop_fraction * lim)


def _ref_desat_torque(desat: Desaturation, wheels: WheelAllocator, w):
    """Desaturation.torque_b of commit 14f7c05."""
    h = wheels.wheel_inertia_kg_m2 * (wheels.A @ w)
    T = -desat.gain_per_s * (h - np.asarray(desat.h_target_b))
    n = float(np.linalg.norm(T))
    return T * (desat.max_torque_nm / n) if n > desat.max_torque_nm else T


def _ref_actuators(u, w, active, wheels, thrusters, desat):
    """allocate_actuators of commit 14f7c05 (wheel torques, thrusts, state)."""
    T = np.zeros(3)
    forces = np.zeros(thrusters.n)
    new = _ref_desat_update(desat, active, wheels, w)
    if new:
        Treq = _ref_desat_torque(desat, wheels, w)
        f, _ = nnls(thrusters._M, np.concatenate([Treq, np.zeros(3)]))
        peak = float(np.max(f))
        if peak > thrusters.max_thrust_n:
            f = f * (thrusters.max_thrust_n / peak)
        forces = np.clip(f, 0.0, thrusters.max_thrust_n)
        T = thrusters.B @ forces
    tau, _ = _ref_wheel_torques(wheels, u - T)
    return tau, forces, new


# --- the models' kernels ------------------------------------------------------------------

#: Every compiled kernel of awareness.onboard.kernels and the test here that pins it.
PINNED = {
    "qnormalize": "test_quaternion_kernels_match_sim_models_quaternion",
    "angle_between": "test_quaternion_kernels_match_sim_models_quaternion",
    "slew_profile_kernel": "test_slew_kernels_match_the_numpy_reference",
    "slew_reference": "test_slew_kernels_match_the_numpy_reference",
    "slew_reference_kernel": "test_slew_kernels_match_the_numpy_reference",
    "_triad": "test_align_attitude_kernel_matches_triad_and_scipy",
    "align_attitude_kernel": "test_align_attitude_kernel_matches_triad_and_scipy",
    "_to_body": "test_tracking_kernels_match_the_float_law",
    "tracking_errors": "test_tracking_kernels_match_the_float_law",
    "tracking_torque": "test_tracking_kernels_match_the_float_law",
    "tracking_errors_kernel": "test_tracking_kernels_match_the_float_law",
    "tracking_torque_kernel": "test_tracking_kernels_match_the_float_law",
    "wheel_torques_kernel": "test_allocation_kernels_match_the_numpy_forms",
    "desat_update_kernel": "test_allocation_kernels_match_the_numpy_forms",
    "desat_torque_kernel": "test_allocation_kernels_match_the_numpy_forms",
    "best_wing_angle": "test_wing_angle_kernel_matches_the_numpy_form",
    "best_wing_angle_kernel": "test_wing_angle_kernel_matches_the_numpy_form",
    "control_step_kernel": "test_fused_step_matches_the_unfused_path_state_by_state",
}


def test_every_kernel_is_pinned():
    """A kernel added to awareness.onboard.kernels needs a test here (and a line in PINNED)."""
    kernels = {name for name, v in vars(K).items() if isinstance(v, Dispatcher)}
    assert kernels == set(PINNED)
    assert all(callable(globals()[test]) for test in PINNED.values())


def test_models_reexport_their_kernels():
    """The kernels stay importable from the models that use them (one object: no copy)."""
    for module, names in (
        (G, ("slew_profile_kernel", "slew_reference_kernel", "align_attitude_kernel")),
        (control, ("tracking_errors_kernel", "tracking_torque_kernel")),
        (allocation, ("wheel_torques_kernel", "desat_update_kernel", "desat_torque_kernel")),
        (pointing, ("best_wing_angle_kernel",)),
        (F, ("control_step_kernel",)),
    ):
        for name in names:
            assert getattr(module, name) is getattr(K, name), (module.__name__, name)
    slew = EigenAxisSlew(Q.IDENTITY, Q.IDENTITY, 0.0, 1.0, 1.0)
    assert G.SLEW_STATE_SIZE == K.SLEW_STATE_SIZE == slew._state.size


def test_quaternion_kernels_match_sim_models_quaternion():
    rng = np.random.default_rng(9)
    cases = [rng.standard_normal(4) * 10.0 ** rng.uniform(-3, 3) for _ in range(N)]
    cases += [np.array(c, dtype=float) for c in (  # half-turns: the tie-break at w == 0
        (1.0, 2.0, 3.0, 0.0), (-1.0, 2.0, 3.0, 0.0), (0.0, -2.0, 3.0, 0.0), (0.0, 0.0, -3.0, 0.0),
        (0.0, 2.0, -3.0, -0.0), (-1.0, -2.0, -3.0, -4.0))]  # fmt: skip
    for q in cases:
        np.testing.assert_array_equal(np.array(K.qnormalize(*q)), Q.normalize(q))
    for i in range(N):
        p, q = cases[i], cases[(7 * i + 3) % len(cases)]
        if i % 4 == 0:  # nearly equal attitudes, where the atan2 form matters
            q = Q.multiply(Q.normalize(p), Q.from_rotvec(1e-9 * rng.standard_normal(3)))
        assert K.angle_between(*p, *q) == pytest.approx(Q.angle_between(p, q), rel=REL, abs=1e-300)


def test_tracking_kernels_match_the_float_law():
    rng = np.random.default_rng(1)
    J = np.diag([36.9, 23.5, 32.4]) + 0.01 * np.ones((3, 3))
    ctrl = TrackingController.from_bandwidths(J, 0.07, 0.2)
    for i in range(N):
        q, q_ref = _rand_quat(rng), _rand_quat(rng)
        if i % 3 == 0:  # near the reference, where the series branches apply
            q_ref = Q.normalize(
                Q.multiply(q, Q.from_rotvec(10.0 ** rng.uniform(-9, -3) * rng.standard_normal(3)))
            )
        if Q.angle_between(q, q_ref) > math.pi - 1e-3:
            continue  # the shortest-path error is discontinuous at the half-turn
        w, wr = 0.05 * rng.standard_normal(3), 0.01 * rng.standard_normal(3)
        wdr, h = 1e-3 * rng.standard_normal(3), 0.05 * rng.standard_normal(3)
        out = np.empty((5, 3))
        tracking_errors_kernel(q, w, q_ref, wr, wdr, 0.07, out)
        for row, ref in zip(out, _ref_core(0.07, q, w, q_ref, wr, wdr), strict=True):
            _close(row, ref)
        tup = tuple(q), tuple(w), tuple(q_ref), tuple(wr), tuple(wdr)
        for row, ref in zip(K.tracking_errors(*tup, 0.07), _ref_core(0.07, *tup), strict=True):
            _close(row, ref)
        u = np.empty(3)
        tracking_torque_kernel(q, w, h, q_ref, wr, wdr, ctrl._J_k, ctrl._K_k, 0.07, u)
        u_ref = _ref_torque(ctrl, q, w, h, q_ref, wr, wdr)
        _close(u, u_ref)
        J9, K9 = tuple(ctrl.J_b.reshape(-1)), tuple(ctrl.K_nms.reshape(-1))
        u_t = K.tracking_torque(tuple(q), tuple(w), tuple(h), *tup[2:], J9, K9, 0.07)
        _close(u_t, u_ref)
        _close(ctrl.torque(q, w, h, q_ref, wr, wdr), u_ref)
        _close(
            ctrl.errors(q, w, q_ref, wr, wdr).omega_r_dot_rad_s2,
            _ref_core(0.07, q, w, q_ref, wr, wdr)[4],
        )
    with pytest.raises(ValueError, match="unit quaternions"):
        ctrl.torque(np.zeros(4), np.zeros(3), np.zeros(3), Q.IDENTITY, np.zeros(3), np.zeros(3))


def test_slew_kernels_match_the_numpy_reference():
    rng = np.random.default_rng(2)
    for _ in range(60):
        q0, q1 = _rand_quat(rng), _rand_quat(rng)
        if rng.uniform() < 0.2:
            q1 = Q.normalize(Q.multiply(q0, Q.from_rotvec(1e-9 * rng.standard_normal(3))))
        t0 = rng.uniform(0.0, 1e9)
        slew = EigenAxisSlew(q0, q1, t0, rng.uniform(1e-4, 1e-2), rng.uniform(1e-5, 1e-3))
        ts = t0 + np.concatenate(
            [
                [-1.0, 0.0, slew.t_acc_s, slew.duration_s],
                rng.uniform(-10.0, slew.duration_s + 10.0, 8),
            ]
        )
        for t in ts:
            assert slew.profile(t) == pytest.approx(_ref_profile(slew, t), rel=REL, abs=1e-300)
            out = np.empty(10)
            G.slew_reference_kernel(slew._state, t, out)
            ref = _ref_reference(slew, t)
            _close(out[:4], ref[0])
            _close(out[4:7], ref[1])
            _close(out[7:], ref[2])
            # The scalar form the array-writing kernel and the control step call.
            _close(K.slew_reference(slew._state, t), np.concatenate(ref))
    null = EigenAxisSlew(Q.IDENTITY, Q.IDENTITY, 5.0, 1e-3, 1e-4)
    np.testing.assert_array_equal(null.reference(10.0)[0], Q.IDENTITY)


def test_align_attitude_kernel_matches_triad_and_scipy():
    rng = np.random.default_rng(3)
    for _ in range(N):
        v = [rng.standard_normal(3) * 10.0 ** rng.uniform(-3, 12) for _ in range(4)]
        q = align_attitude(*v)
        _close(q, _ref_align(*v))
        out = np.empty(4)
        assert G.align_attitude_kernel(*v, out) == 0
        np.testing.assert_array_equal(out, q)
        p, s = unit(v[0]), unit(v[2])  # the body pair's triad, as _ref_align's triad makes it
        M = np.empty((3, 3))
        assert K._triad(p, s, M)
        t2 = np.cross(p, s) / float(np.linalg.norm(np.cross(p, s)))
        _close(M, np.column_stack([p, t2, np.cross(p, t2)]))
    # Half-turns (q_s = 0 after rounding or exactly): the properised representation agrees.
    x = np.array([1.0, 0.0, 0.0])
    y = np.array([0.0, 1.0, 0.0])
    assert not K._triad(x, -3.0 * x, np.empty((3, 3)))  # parallel: no triad
    for args in ((x, -x, y, y), (x, x, y, -y), (y, -y, x, x)):
        _close(align_attitude(*args), _ref_align(*args))
    with pytest.raises(ValueError, match="primary_b must be non-zero"):
        align_attitude(np.zeros(3), x, y, y)
    with pytest.raises(ValueError, match="secondary_target_i must be a finite"):
        align_attitude(x, x, y, [0.0, math.inf, 0.0])


def test_wing_angle_kernel_matches_the_numpy_form(fsw_run):
    arrays = fsw_run.world.design.arrays
    rng = np.random.default_rng(4)
    Aw, Bw, w, tol = wing_kernel_args(arrays)
    for i in range(N):
        u = unit(rng.standard_normal(3))
        if i % 10 == 0:
            u = np.array([1.0, 0.0, 0.0])  # along the wing shaft (+x here): degenerate, 0
        ref = _ref_best_wing(arrays, u)
        assert best_wing_angle_rad(arrays, u) == pytest.approx(ref, rel=REL, abs=1e-300)
        assert best_wing_angle_kernel(Aw, Bw, w, tol, u) == pytest.approx(ref, rel=REL, abs=1e-300)
        scaled = 10.0 ** rng.uniform(-6, 12) * u  # the scalar form normalises
        assert K.best_wing_angle(Aw, Bw, w, tol, *scaled) == pytest.approx(ref, rel=REL, abs=1e-300)
    assert math.isnan(K.best_wing_angle(Aw, Bw, w, tol, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="u_sun_b must be non-zero"):
        best_wing_angle_rad(arrays, np.zeros(3))


def test_target_pointing_attitude_matches_its_numpy_form(fsw_run):
    """Its roll search is unchanged numpy (only its checks and its cross product moved): the
    same attitude, to the rounding of the TRIAD base attitude."""
    arrays = fsw_run.world.design.arrays
    rng = np.random.default_rng(7)
    for _ in range(60):
        b, t, u = (rng.standard_normal(3) for _ in range(3))
        _close(
            target_pointing_attitude(arrays, b, t, u, 72), _ref_target_pointing(arrays, b, t, u, 72)
        )


def test_allocation_kernels_match_the_numpy_forms():
    axes = A.pyramid_wheel_axes_b(math.radians(35.26438968))
    wheels = WheelAllocator(axes, 3.2e-3, 680.7, 3.1664125e-05)
    thrusters = ThrusterAllocator(*couple_thruster_layout(0.4), 0.1)
    desat = Desaturation(h_target_b=(1e-3, -2e-3, 5e-4))
    rng = np.random.default_rng(5)
    for _ in range(N):
        u = 10.0 ** rng.uniform(-6, -2) * rng.standard_normal(3)  # within and past the limit
        w = rng.uniform(-1.0, 1.0) * 680.7 * rng.uniform(-1.0, 1.0, 4)
        tau = np.empty(4)
        tau_ref, scale_ref = _ref_wheel_torques(wheels, u)
        assert wheel_torques_kernel(wheels._pinv_k, wheels.max_torque_nm, u, tau) == pytest.approx(
            scale_ref, rel=REL
        )
        _close(tau, tau_ref)
        _close(wheels.allocate(u, w).torques_nm, tau_ref)
        for active in (False, True):
            ref = _ref_desat_update(desat, active, wheels, w)
            assert desat.update(active, wheels, w) is ref
            assert (
                desat_update_kernel(
                    active,
                    wheels._axes_k,
                    wheels._pinv_k,
                    wheels.wheel_inertia_kg_m2,
                    680.7,
                    desat._params,
                    w,
                )
                is ref
            )
            a_tau, a_f, a_new = _ref_actuators(u, w, active, wheels, thrusters, desat)
            act = allocate_actuators(u, w, active, wheels, thrusters, desat)
            assert act.desat_active is a_new
            _close(act.wheel_torques_nm, a_tau)
            _close(act.thruster_forces_n, a_f)
        T = np.empty(3)
        desat_torque_kernel(wheels._axes_k, wheels.wheel_inertia_kg_m2, desat._params, w, T)
        _close(T, _ref_desat_torque(desat, wheels, w))
        _close(desat.torque_b(wheels, w), _ref_desat_torque(desat, wheels, w))


def test_perfect_knowledge_read_is_the_truth_copied(fsw_run):
    world = fsw_run.world
    k = PerfectKnowledge(world).read()
    st = world.state
    assert k.source == PERFECT
    assert k.soc == float(np.mean(st.battery_soc))  # as before (numpy's mean)
    for name in ("q_i_b", "omega_b", "wheel_speeds_rad_s", "r_sc_sun_i", "v_sc_sun_i",
                 "r_sb_sun_i", "v_sb_sun_i", "r_earth_sun_i"):  # fmt: skip
        a = getattr(k, name)
        np.testing.assert_array_equal(a, getattr(st, name))
        assert a is not getattr(st, name)
    assert (k.t_s, k.mass_kg, k.data_stored_bytes, k.sep_propellant_kg) == (
        st.t_s, st.mass_kg, st.data_stored_bytes, st.sep_propellant_kg)  # fmt: skip
    assert k.gyro_bias_rad_s is None and k.P_attitude is None and k.health == {}


# --- the fused control step ---------------------------------------------------------------


class _Replay:
    """A knowledge source handing out the Knowledge it is given (the twins see the same)."""

    label = "replay"

    def __init__(self) -> None:
        self.k: Knowledge | None = None

    def update(self, t_s, measurements=(), last_commands=()) -> Knowledge:
        return self.k


def _twins(run):
    src_c, src_p = _Replay(), _Replay()
    cfg = fsw_config(run.world.scenario, run.world.design, run.world.t0_s)
    return FlightSoftware(cfg, src_c), FlightSoftware(cfg, src_p, compiled=False), src_c, src_p


def _assert_same_commands(cc, cp, what: str) -> None:
    assert [(c.t_s, c.target) for c in cc] == [(c.t_s, c.target) for c in cp], what
    for a, b in zip(cc, cp, strict=True):
        if isinstance(b.value, np.ndarray):
            assert isinstance(a.value, np.ndarray) and a.value.shape == b.value.shape, what
            _close(a.value, b.value)
        elif isinstance(b.value, float):
            assert type(a.value) is float, what
            assert a.value == pytest.approx(b.value, rel=REL, abs=1e-300), what
        else:
            assert a.value == b.value, what


def _knowledge(rng, t_s, base: Knowledge, speeds_scale: float) -> Knowledge:
    return Knowledge(
        t_s, "test", _rand_quat(rng), 2e-3 * rng.standard_normal(3),
        speeds_scale * rng.uniform(-1.0, 1.0, 4), base.r_sc_sun_i * rng.uniform(0.5, 2.0),
        base.v_sc_sun_i, base.r_sb_sun_i, base.v_sb_sun_i, base.r_earth_sun_i, 0.8,
        base.mass_kg, base.data_stored_bytes, base.sep_propellant_kg,
    )  # fmt: skip


def test_fused_step_matches_the_unfused_path_state_by_state(fsw_run):
    """Random attitudes, rates and wheel speeds (desaturation off and on), with a slew under
    way or a held target, in SCIENCE and DOWNLINK (antenna on Earth or not): the same commands,
    desaturation state, transmitter state and telemetry."""
    rng = np.random.default_rng(6)
    fc, fp, sc, sp = _twins(fsw_run)
    base = PerfectKnowledge(fsw_run.world).read()
    t = base.t_s
    sc.k = sp.k = base
    fc.step(t, [])
    fp.step(t, [])
    seen = {"transmitter": 0, "desat": 0, "slewing": 0}
    for i in range(N):
        t += 1.0
        k = _knowledge(rng, t, base, 680.7 * (0.3 if i % 2 else 0.95))
        mode = Mode.DOWNLINK if i % 4 == 0 else Mode.SCIENCE
        if i % 8 == 0:  # the antenna on Earth: the transmitter goes on
            q_e = align_attitude(
                fc._antenna_b, k.r_earth_sun_i - k.r_sc_sun_i, [0, 0, 1], [0, 0, 1]
            )
            k = Knowledge(t, "test", q_e, *(getattr(k, n) for n in (
                "omega_b", "wheel_speeds_rad_s", "r_sc_sun_i", "v_sc_sun_i", "r_sb_sun_i",
                "v_sb_sun_i", "r_earth_sun_i", "soc", "mass_kg", "data_stored_bytes",
                "sep_propellant_kg")))  # fmt: skip
        for f in (fc, fp):
            f.mode = mode
            f.desat_active = bool(i % 3 == 0)
            if i % 5 == 0:  # a new target: a slew from the current reference
                f._set_target(_rand_quat(np.random.default_rng(i)), k)
        cc, cp = [], []
        fc._control_step(k, cc)
        cp += fp._mode_actions(k)
        cp += fp._attitude_control(k)
        _assert_same_commands(cc, cp, f"case {i}")
        assert fc.desat_active is fp.desat_active and fc.transmit is fp.transmit
        for key in ("pointing_error_deg", "tracking_error_deg"):  # atan2 of tiny angles: abs
            assert fc._last[key] == pytest.approx(fp._last[key], rel=1e-9, abs=1e-12)
        _close(fc._last["u_b"], fp._last["u_b"])
        seen["transmitter"] += any(c.target == "transmitter" for c in cc)
        seen["desat"] += fc.desat_active
        seen["slewing"] += not fc.slew.done(t)
    assert min(seen.values()) > 10, seen  # every branch was taken


def test_fused_step_with_wing_rotors_in_the_body(fsw_run):
    """A body whose wings are rotors too (RigidBodyParams with wing axes): the momentum of the
    control law is then the free rotor set's (wheel_momentum_b with omega_b), as unfused."""
    cfg = fsw_config(fsw_run.world.scenario, fsw_run.world.design, fsw_run.world.t0_s)
    b = cfg.design.body
    body = A.RigidBodyParams(
        b.inertia_b, b.wheel_axes_b, b.wheel_inertia_kg_m2,
        wing_axes_b=np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]),
        wing_inertia_kg_m2=np.array([0.05, 0.07]),
    )  # fmt: skip
    cfg = dataclasses.replace(cfg, design=dataclasses.replace(cfg.design, body=body))
    sc, sp = _Replay(), _Replay()
    fc, fp = FlightSoftware(cfg, sc), FlightSoftware(cfg, sp, compiled=False)
    assert fc._step_arrays.n_rotors == 6
    base = PerfectKnowledge(fsw_run.world).read()
    sc.k = sp.k = base
    _assert_same_commands(fc.step(base.t_s, []), fp.step(base.t_s, []), "first step")
    rng = np.random.default_rng(8)
    for i in range(50):
        k = _knowledge(rng, base.t_s + 1.0 + i, base, 300.0)
        cc: list = []
        fc._control_step(k, cc)
        _assert_same_commands(cc, fp._mode_actions(k) + fp._attitude_control(k), f"case {i}")


def test_control_step_kernel_has_one_signature(fsw_run):
    """Read-only or strided knowledge arrays (the estimators hand some over) convert to the
    kernel's one explicit signature: no second compilation of the largest kernel."""
    fc, _, sc, _ = _twins(fsw_run)
    k = PerfectKnowledge(fsw_run.world).read()
    sc.k = k
    fc.step(k.t_s, [])
    ro = {n: getattr(k, n).copy() for n in ("q_i_b", "omega_b", "r_sc_sun_i")}
    for a in ro.values():
        a.setflags(write=False)
    strided = np.repeat(k.wheel_speeds_rad_s, 2)[::2]
    k2 = Knowledge(k.t_s + 1.0, "test", ro["q_i_b"], ro["omega_b"], strided, ro["r_sc_sun_i"],
                   k.v_sc_sun_i, k.r_sb_sun_i, k.v_sb_sun_i, k.r_earth_sun_i, k.soc, k.mass_kg,
                   k.data_stored_bytes, k.sep_propellant_kg)  # fmt: skip
    cmds: list = []
    fc._control_step(k2, cmds)
    assert [c.target for c in cmds] == ["wings", "wheels", "thrusters"]
    assert len(F.control_step_kernel.signatures) == 1


def test_fused_step_matches_the_unfused_path_in_closed_loop(fsw_run):
    """40 minutes of the default scenario (the initial SCIENCE slew, executive steps every
    10 s): a compiled FlightSoftware flies, its unfused twin sees the same knowledge; every
    step's commands agree."""
    run = build(default_scenario(), with_sensors=False, knowledge="perfect")
    run.onboard.controls_only = False  # every step a full one (tests/test_step_controls.py)
    fsw = run.onboard.fsw
    cfg = fsw.config
    src = _Replay()
    twin = FlightSoftware(cfg, src, compiled=False)
    inner = fsw.step
    n = [0]

    def step(t_s, measurements):
        cmds = inner(t_s, measurements)
        src.k = fsw.last_knowledge
        _assert_same_commands(cmds, twin.step(t_s, measurements), f"t = {t_s}")
        assert twin.desat_active is fsw.desat_active and twin.mode == fsw.mode
        n[0] += 1
        return cmds

    fsw.step = step
    duration = 2400.0
    run.start(duration)
    run.advance_to(round(duration / run.world.clock.dt_s))
    assert n[0] == 2401
    assert fsw.slew is not None and fsw.slew.duration_s > 600.0  # a slew was flown
