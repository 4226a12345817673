"""The onboard orbit filters (awareness.onboard.estimation.orbit): EKF and UKF on one model.

Truth: the default scenario's approach to Bennu (sim/scenarios/default.toml: epoch 2031-03-06,
spacecraft 300 km from the body along ``direction_i``, closing at 0.5 m/s; the ephemerides as
sim.world.World builds them), integrated here by scipy's DOP853 (rtol 1e-12) on sim.models'
accelerations, independently of the filters' RK4 kernel. Measurements from sim.models' h(x)
with seeded noise: two-way range and range-rate every 60 s (inside the first 8 h pass, which
starts at TDB midnight = the epoch), camera line of sight every 60 s, 30 s before each range.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import scipy.linalg
from scipy import stats
from scipy.integrate import solve_ivp

from awareness.onboard.estimation import orbit as O
from awareness.onboard.estimation.core import EstimatorInputError
from sim.models import measurements as M
from sim.models import quaternion as Q
from sim.models.constants import (
    AU_M,
    C_M_S,
    DAY_S,
    GM_SUN_M3_S2,
    J2000_JD,
    SOLAR_IRRADIANCE_1AU_W_M2,
)
from sim.models.environment import EARTH_J2000, Ephemeris, KeplerElements
from sim.models.gravity import point_mass_acceleration
from sim.models.interfaces import Measurement
from sim.models.orbit import nav_acceleration_i, rk4_step
from sim.scenario import default_scenario, design_of

SCENARIO = default_scenario()
SB = SCENARIO.small_body
EPH = Ephemeris(  # as sim.world.World builds it
    EARTH_J2000,
    KeplerElements.from_ecliptic_deg(
        SB.a_au, SB.e, SB.i_deg, SB.raan_deg, SB.argp_deg, SB.mean_anomaly_deg,
        SB.elements_epoch_jd_tdb,
    ),
)  # fmt: skip
GM_SB = SB.gm_m3_s2
T0 = (SCENARIO.run.epoch_jd_tdb - J2000_JD) * DAY_S
MASS_KG = SCENARIO.spacecraft.wet_mass_kg
SIG_RR = np.array([1.0, 1e-4])  # sim.sensors.config.RadiometricConfig defaults [m, m/s]
SIG_CAM = 2e-5  # sim.sensors.config.NavCameraConfig default [rad]
Q_B_CAM = Q.from_rotvec([0.0, math.pi / 2, 0.0])  # a mount that is not the identity: +z_cam = +x_b
LEAD_S = 1200.0  # the truth starts before T0: the two-way light time reaches back ~310 s
NO_NOISE = O.OrbitProcessNoise(0.0, 0.0, 0.0)


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _x0_true() -> np.ndarray:
    r_sb, v_sb = EPH.small_body_state_i(T0)
    d = _unit(SCENARIO.initial.direction_i)
    ini = SCENARIO.initial
    return np.concatenate([r_sb + ini.range_m * d, v_sb - ini.approach_speed_m_s * d, r_sb, v_sb])


def _rhs(force_i):
    def f(t, y):
        a_sc = nav_acceleration_i(y[0:3], GM_SUN_M3_S2, [(y[6:9], GM_SB)], force_i, MASS_KG)
        return np.concatenate(
            [y[3:6], a_sc, y[9:12], point_mass_acceleration(y[6:9], GM_SUN_M3_S2)]
        )

    return f


@functools.cache
def truth(duration_s: float, force_i: tuple = (0.0, 0.0, 0.0)):
    """Dense truth over [T0 - LEAD_S, T0 + duration_s]; ``force_i`` [N] held."""
    f = _rhs(np.array(force_i))
    kw = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-6}
    back = solve_ivp(f, (T0, T0 - LEAD_S), _x0_true(), **kw)
    return solve_ivp(f, (T0 - LEAD_S, T0 + duration_s), back.y[:, -1], dense_output=True, **kw).sol


def _q_pointing(u_i) -> np.ndarray:
    """q_i_b with the camera boresight (+z_cam) along ``u_i``."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, u_i)
    q_i_cam = Q.from_rotvec(_unit(axis) * math.acos(float(z @ u_i)))
    return Q.normalize(Q.multiply(q_i_cam, Q.conjugate(Q_B_CAM)))


X_T0 = _x0_true()
Q_I_B = _q_pointing(_unit(X_T0[6:9] - X_T0[0:3]))


@functools.cache
def clean(duration_s: float, force_i: tuple = (0.0, 0.0, 0.0)):
    """Noise-free (t_s, sensor_id, value): range and rate (two-way, light time, sim.models) and
    the line of sight in body axes at the attitude Q_I_B."""
    sol = truth(duration_s, force_i)
    earth = EPH.earth_state_i
    out = []
    for k in range(1, int(duration_s // 60) + 1):
        t = T0 + 60.0 * k
        rho, rate, _, _ = M.two_way_range_and_rate(
            lambda s: sol(s)[0:3],
            lambda s: sol(s)[3:6],
            t,
            lambda s: earth(s)[0],
            lambda s: earth(s)[1],
            tol_s=1e-9,  # orbit._LIGHT_TIME_TOL_S: 1e-11 s is below the resolution at t ~ 1e9 s
        )
        y = sol(t - 30.0)
        out.append((t - 30.0, "nav_camera", M.line_of_sight_b(y[0:3], y[6:9], Q_I_B)))
        out.append((t, "radiometric", np.array([rho, rate])))
    return out


def noisy(meas, rng, sigma_att: float = 0.0) -> list[Measurement]:
    """Measurements as sim.sensors.nav_sensors makes them: range/rate plus Gaussian noise; the
    camera's line of sight at the true attitude ``Q_I_B (x) exp(phi_b)``, phi_b ~ N(0,
    sigma_att^2 I), rotated by a camera-axes error ~ N(0, SIG_CAM^2 I), its cov
    ``sigma^2 (I - u u^T) + 1e-6 sigma^2 u u^T`` at the measured u (NavCamera._cov_of)."""
    R_b_cam = Q.to_matrix(Q_B_CAM)
    out = []
    for t, sid, v in meas:
        if sid == "radiometric":
            out.append(Measurement(t, sid, v + SIG_RR * rng.normal(size=2), np.diag(SIG_RR**2)))
            continue
        u_b = Q.rotate_inverse(Q.from_rotvec(sigma_att * rng.normal(size=3)), v)
        u = _unit(Q.rotate(Q.from_rotvec(SIG_CAM * rng.normal(size=3)), R_b_cam.T @ u_b))
        cov = SIG_CAM**2 * (np.eye(3) - np.outer(u, u)) + 1e-6 * SIG_CAM**2 * np.outer(u, u)
        out.append(Measurement(t, sid, u, cov))
    return out


def prior(sig_sc_r, sig_sc_v, sig_sb_r, sig_sb_v):
    return O.prior_with_ephemeris(
        EPH, T0, X_T0[0:6], np.diag([sig_sc_r**2] * 3 + [sig_sc_v**2] * 3), sig_sb_r, sig_sb_v
    )[1]


def make(cls, x0, P0, sigma_att: float = 0.0, **kw):
    kw.setdefault("process_noise", NO_NOISE)
    f = cls(T0, x0, P0, EPH, GM_SB, q_b_cam=Q_B_CAM, **kw)
    f.set_attitude(Q_I_B, sigma_att**2 * np.eye(3))
    return f


def model(**kw) -> O.OrbitModel:
    return make(O.OrbitEKF, X_T0, prior(10, 1e-3, 10, 1e-3), **kw).model


# --- the model: kernel, Jacobians, process noise, measurement functions ---------------------


def test_kernel_is_sim_models_dynamics():
    """The compiled right-hand side equals sim.models' accelerations (nav_acceleration_i with
    the small body as perturber; the small body's two-body), and one RK4 step equals
    sim.models.orbit.rk4_step on them; batched rows equal single rows bit for bit."""
    m = model()
    force = np.array([0.03, -0.01, 0.02])
    x = truth(3600.0)(T0 + 1000.0)
    ref = _rhs(force)(0.0, x)
    np.testing.assert_allclose(m.derivative(x, force / MASS_KG), ref, rtol=1e-12, atol=1e-22)
    step = m.propagate(x[None, :], 60.0, force / MASS_KG)[0]
    np.testing.assert_allclose(step, rk4_step(_rhs(force), 0.0, x, 60.0), rtol=0, atol=1e-4)
    X = x + np.outer(np.arange(5), np.r_[np.ones(6) * [1e3, 1e3, 1e3, 1, 1, 1], np.zeros(6)])
    batch = m.propagate(X, 600.0, force / MASS_KG)
    for j in range(5):
        np.testing.assert_array_equal(
            batch[j], m.propagate(X[j : j + 1], 600.0, force / MASS_KG)[0]
        )


def test_rk4_small_body_against_kepler():
    """A day of the small body by 60 s RK4 steps lands on its Kepler conic (Vallado 2013,
    Algorithm 2: sim.models.environment.state_at) within 1 cm and 1e-9 m/s."""
    x = _x0_true()
    x1 = model().propagate(x[None, :], DAY_S, np.zeros(3))[0]
    r, v = EPH.small_body_state_i(T0 + DAY_S)
    assert np.linalg.norm(x1[O.SB_R] - r) < 1e-2
    assert np.linalg.norm(x1[O.SB_V] - v) < 1e-9


def test_dynamics_jacobian_against_differences():
    """A = d x_dot / d x against central differences of the kernel's right-hand side."""
    m = model()
    x = truth(3600.0)(T0 + 500.0)
    A = m.jacobian(x)
    steps = np.r_[np.full(3, 100.0), np.full(3, 1e-3), np.full(3, 100.0), np.full(3, 1e-3)]
    num = np.column_stack(
        [
            (m.derivative(x + e * s, np.zeros(3)) - m.derivative(x - e * s, np.zeros(3))) / (2 * s)
            for e, s in zip(np.eye(12), steps, strict=True)
        ]
    )
    np.testing.assert_allclose(num, A, rtol=1e-5, atol=1e-20)
    assert np.abs(A[O.SC_V, O.SB_R]).max() > 1e-17  # the small body's pull is in it


def test_stm_against_differences():
    """The EKF's transition matrix over 30 min against central differences of the propagation
    (all 24 perturbed states in one batched call)."""
    m = model()
    x = truth(3600.0)(T0)
    _, Phi = m.propagate_with_stm(x, 1800.0, np.zeros(3))
    steps = np.r_[np.full(3, 100.0), np.full(3, 1e-3), np.full(3, 100.0), np.full(3, 1e-3)]
    D = np.diag(steps)
    out = m.propagate(np.vstack([x + D, x - D]), 1800.0, np.zeros(3))
    num = (out[:12] - out[12:]).T / 2  # d x(t) for each +/- step, (12 outputs, 12 inputs)
    # floors: the rounding of a heliocentric state, 3e-5 m and 4e-12 m/s, a few times over
    floor = np.r_[np.full(3, 1e-4), np.full(3, 1e-10), np.full(3, 1e-4), np.full(3, 1e-10)]
    assert np.all(np.abs(num - Phi @ D) <= 1e-6 * np.abs(Phi @ D) + floor[:, None])
    assert np.abs(num[3:6, 0:3]).max() > 1e-9  # the gravity gradient over 30 min: 100 floors


def test_error_states_jacobians_against_differences():
    """With the error states (thrust e_T, SRP e_S) and thrust and cannonball SRP on: the
    dynamics' A, the transition matrix over 10 min and the radiometric H (whose e_T partial is
    the light time's |acc| tau) against central differences of the kernel and of h."""
    m = model()
    acc = np.array([1.5e-4, -1e-4, 8e-5])
    srp_gm = 1.6e15
    x = np.r_[truth(3600.0)(T0 + 500.0), 0.05, -0.02, 0.01, 0.2, -0.1, 0.05]
    steps = np.r_[np.full(3, 100.0), np.full(3, 1e-3), np.full(3, 100.0), np.full(3, 1e-3)]
    steps = np.r_[steps, np.full(6, 1e-3)]
    D = np.diag(steps)
    num = np.column_stack(
        [
            (m.derivative(x + d, acc, srp_gm) - m.derivative(x - d, acc, srp_gm)) / (2 * s)
            for d, s in zip(D, steps, strict=True)
        ]
    )
    np.testing.assert_allclose(num, m.jacobian(x, acc, srp_gm), rtol=1e-5, atol=1e-19)
    _, Phi = m.propagate_with_stm(x, 600.0, acc, srp_gm)
    out = m.propagate(np.vstack([x + D, x - D]), 600.0, acc, srp_gm)
    numP = (out[:18] - out[18:]).T / 2
    floor = np.r_[np.full(3, 1e-4), np.full(3, 1e-10), np.full(3, 1e-4), np.full(3, 1e-10)]
    floor = np.r_[floor, np.full(6, 1e-12)]
    assert np.all(np.abs(numP - Phi @ D) <= 1e-6 * np.abs(Phi @ D) + floor[:, None])
    t = T0 + 600.0
    mm = m.radiometric(x, t, acc, np.zeros(2), np.eye(2), srp_gm)
    H = mm.jacobian(x)
    # steps that move the range (1e11 m, rounding 1.5e-5 m) by metres: 1 m, 1 cm/s, 1 (e)
    steps = np.r_[np.full(3, 1.0), np.full(3, 1e-2), np.full(3, 1.0), np.full(3, 1e-2)]
    steps = np.r_[steps, np.full(6, 1.0)]
    D = np.diag(steps)
    Z = mm.h_rows(np.vstack([x + D, x - D]))
    numH = (Z[:18] - Z[18:]).T / (2 * steps)
    np.testing.assert_allclose(numH, H, rtol=1e-5, atol=1e-6 * np.abs(H).max())
    tau = -float(H[0, 3:6] @ H[0, 0:3])
    a_t = float(np.linalg.norm(acc))
    # range-rate's e_T partial: -tau |acc| along the line of sight (and a second-order part)
    assert np.linalg.norm(H[1, O.THRUST_ERR]) == pytest.approx(tau * a_t, rel=0.02)
    # and the light-time solution at a state with the error states set equals the full one
    xe = x + 0.3 * np.eye(18)[12]
    full = m.radiometric(xe, t, acc, np.zeros(2), np.eye(2), srp_gm).h_rows(xe[None, :])[0]
    lin = mm.h_rows(xe[None, :])[0]
    assert abs(full[0] - lin[0]) < 1e-3 and abs(full[1] - lin[1]) < 1e-6  # noise: 1 m, 1e-4 m/s


def _van_loan(F: np.ndarray, Qc: np.ndarray, T: float) -> np.ndarray:
    """The discrete Q of x_dot = F x + w, E[w w^T] = Qc (Van Loan 1978, IEEE TAC 23(3))."""
    n = F.shape[0]
    vl = scipy.linalg.expm(np.block([[-F, Qc], [np.zeros((n, n)), F.T]]) * T)
    return vl[n:, n:].T @ vl[:n, n:]


def test_process_noise_reference_values():
    """The white SRP's CWNA Q equals Van Loan's integral for x_dot = [v, w], E[w w^T] = q I; the
    SRP error's block ([r, v, e_S] with v_dot = g e_S) equals Van Loan's integral of that chain
    when its correlation time is long, and its own variance is the exact Gauss-Markov
    sigma^2 (1 - exp(-2 T / tau)) at any tau; the thrust error has no noise (it is constant over
    a burn) but while the bus cannot power the thruster, when its along-thrust walk enters with
    the gain |acc|; the default SRP figure is P(1 au) A / m = 1361 / c * 2.8 / 178 = 7.14e-8
    m/s^2."""
    psd, frac, T, acc = 3e-12, 0.05, 300.0, np.array([2e-4, 0.0, 0.0])
    r = np.array([1.0, 2.0, -0.5]) * AU_M / np.sqrt(5.25)
    m = model(process_noise=O.OrbitProcessNoise(psd, frac, 0.0, srp_sigma_frac=0.0))
    Qd = m.process_noise(T, acc, None)
    F = np.zeros((6, 6))
    F[0:3, 3:6] = np.eye(3)
    G = np.vstack([np.zeros((3, 3)), np.eye(3)])
    np.testing.assert_allclose(Qd[0:6, 0:6], _van_loan(F, G @ G.T * psd, T), rtol=1e-9)
    assert not Qd[6:15, :].any() and not Qd[:, 6:15].any()  # small body, thrust error: none
    # the SRP error: sigma 0.3 along the Sun line, 0.1 of its variance across
    sig, cross, srp_gm = 0.3, 0.1, 1.6e15
    g = srp_gm / float(r @ r)
    for tau in (1e12, 3600.0):
        nz = O.OrbitProcessNoise(0.0, frac, 0.0, cross, srp_sigma_frac=sig, srp_correlation_s=tau)
        m = model(process_noise=nz)
        Qd = m.process_noise(T, None, r, srp_gm)
        S = m.srp_error_cov(r)
        s = r / np.linalg.norm(r)
        assert float(s @ S @ s) == pytest.approx(sig**2, rel=1e-12)
        idx = np.r_[0:6, 15:18]
        Qe = Qd[np.ix_(idx, idx)]
        np.testing.assert_allclose(Qe[6:, 6:], S * -np.expm1(-2 * T / tau), rtol=1e-12)
        if tau > 1e9:
            F = np.zeros((9, 9))
            F[0:3, 3:6] = np.eye(3)
            F[3:6, 6:9] = g * np.eye(3)
            Qc = np.zeros((9, 9))
            Qc[6:, 6:] = 2.0 * S / tau
            ref = _van_loan(F, Qc, T)
            scale = np.sqrt(np.outer(np.diag(ref), np.diag(ref)))
            assert np.max(np.abs(Qe - ref) / scale) < 1e-9
    # the thrust error's walk while the bus cannot power the thruster
    m = model(process_noise=O.OrbitProcessNoise(0.0, frac, 0.0, sigma_thrust_limited_frac=0.3))
    Ql = m.process_noise(T, acc, r, 0.0, limited=True)
    q = 0.3**2 / O._LIMITED_WALK_S
    assert Ql[12, 12] == pytest.approx(q * T, rel=1e-12)
    assert Ql[3, 12] == pytest.approx(2e-4 * q * T**2 / 2, rel=1e-12)
    assert not Ql[13:15, :].any()  # along the thrust (x) only
    assert not m.process_noise(T, acc, r, 0.0)[12:15, :].any()
    sigma_a = SOLAR_IRRADIANCE_1AU_W_M2 / C_M_S * 2.8 / 178.0
    assert sigma_a == pytest.approx(7.14e-8, rel=2e-3)
    assert O.DEFAULT_PSD_SRP_M2_S3 == pytest.approx(sigma_a**2 * 3600.0, rel=1e-12)


def test_batched_measurement_functions_are_sim_models():
    """The sigma-point (batched) range/rate and line of sight equal sim.models' one-state
    functions row by row; the light-time prediction at the truth equals two_way_range_and_rate
    on the truth trajectory (the filter runs its own RK4 back over the light time)."""
    sol = truth(3600.0)
    t = T0 + 1800.0
    x = sol(t)
    X = x + np.outer(
        np.linspace(-1, 1, 7), np.r_[np.full(3, 5e3), np.full(3, 0.1), np.full(3, 5e3), np.zeros(3)]
    )
    r_gs, v_gs = EPH.earth_state_i(t)
    R_i_cam = Q.to_matrix(Q_I_B) @ Q.to_matrix(Q_B_CAM)
    for xr, rr, u in zip(
        X, O._range_and_rate_rows(X, r_gs, v_gs), O._los_rows(X, R_i_cam), strict=True
    ):
        np.testing.assert_allclose(rr, M.range_and_rate(xr[0:3], xr[3:6], r_gs, v_gs), rtol=1e-14)
        np.testing.assert_allclose(
            u, M.line_of_sight_b(xr[0:3], xr[6:9], Q_I_B, Q_B_CAM), atol=1e-15
        )
    mm = model().radiometric(x, t, np.zeros(3), np.zeros(2), np.eye(2))
    earth = EPH.earth_state_i
    ref = M.two_way_range_and_rate(
        lambda s: sol(s)[0:3], lambda s: sol(s)[3:6], t,
        lambda s: earth(s)[0], lambda s: earth(s)[1], tol_s=1e-9,
    )[:2]  # fmt: skip
    pred = mm.h_rows(x[None, :])[0]
    assert abs(pred[0] - ref[0]) < 1e-3 and abs(pred[1] - ref[1]) < 1e-8
    assert (
        abs(pred[0] - M.range_and_rate(x[0:3], x[3:6], r_gs, v_gs)[0]) > 1e3
    )  # light time matters


@pytest.mark.parametrize("sensor", ["radiometric", "nav_camera"])
def test_measurement_jacobians_against_differences(sensor):
    """H of each measurement model against central differences of its (batched) h."""
    m = model()
    x = truth(3600.0)(T0 + 600.0)
    if sensor == "radiometric":
        mm = m.radiometric(x, T0 + 600.0, np.zeros(3), np.zeros(2), np.eye(2))
    else:
        mm = m.camera(
            x, Q_I_B, np.zeros((3, 3)), M.line_of_sight_b(x[0:3], x[6:9], Q_I_B, Q_B_CAM), np.eye(3)
        )
    # velocity steps of 1 cm/s: the range (1e11 m) moves by metres through the light time, far
    # above its rounding
    steps = np.r_[np.full(3, 1.0), np.full(3, 1e-2), np.full(3, 1.0), np.full(3, 1e-2)]
    D = np.diag(steps)
    Z = mm.h_rows(np.vstack([x + D, x - D]))
    num = (Z[:12] - Z[12:]).T / (2 * steps)
    H = mm.jacobian(x)
    np.testing.assert_allclose(num, H, rtol=1e-5, atol=1e-6 * np.abs(H).max())


def test_attitude_uncertainty_enters_camera_noise():
    """R of the camera grows by E^T J P_att J^T E with J = d u_cam / d phi_b taken by central
    differences of sim.models.measurements.line_of_sight_b at q_i_b (x) exp(phi_b)."""
    m = model()
    x = truth(3600.0)(T0)
    u = M.line_of_sight_b(x[0:3], x[6:9], Q_I_B, Q_B_CAM)
    P_att = np.diag([1.0, 4.0, 9.0]) * 1e-10  # anisotropic, body axes: a wrong frame shows
    R0 = m.camera(x, Q_I_B, np.zeros((3, 3)), u, np.eye(3) * 1e-10).R
    R1 = m.camera(x, Q_I_B, P_att, u, np.eye(3) * 1e-10).R
    h = 1e-6

    def los(phi):
        return M.line_of_sight_b(x[0:3], x[6:9], Q.multiply(Q_I_B, Q.from_rotvec(phi)), Q_B_CAM)

    J = np.column_stack([(los(h * e) - los(-h * e)) / (2 * h) for e in np.eye(3)])
    E = O._perpendicular_axes(u)
    np.testing.assert_allclose(R1 - R0, E.T @ J @ P_att @ J.T @ E, rtol=1e-6, atol=1e-17)
    assert abs(np.linalg.det(R1 - R0)) > 1e-21  # both axes see it


# --- the filters ---------------------------------------------------------------------------


def test_ekf_and_ukf_agree_on_a_near_linear_case():
    """Short arc (30 min), small prior, SEP thrust as control and default process noise: the two
    linearisations agree (means within 3 % of sigma, covariances within 2 %)."""
    force = (0.02, -0.03, 0.01)  # [N], ~0.039 N: the SEP thruster's maximum
    P0 = prior(10.0, 1e-3, 30.0, 1e-3)
    rng = np.random.default_rng(11)
    x0 = truth(1800.0, force)(T0) + np.linalg.cholesky(P0) @ rng.normal(size=12)
    ms = noisy(clean(1800.0, force), rng)
    u = (np.array(force), MASS_KG)
    fs = [
        make(cls, x0, P0, process_noise=O.OrbitProcessNoise()) for cls in (O.OrbitEKF, O.OrbitUKF)
    ]
    for m in ms:
        recs = [f.update(m, u) for f in fs]
        assert all(r.accepted for r in recs)
        assert recs[0].nis == pytest.approx(recs[1].nis, rel=0.05, abs=0.02)
    e, k = fs[0].estimate, fs[1].estimate
    assert np.max(np.abs(e.x - k.x) / e.sigma) < 0.03
    L = np.linalg.cholesky(e.P)
    W = np.linalg.solve(L, np.linalg.solve(L, k.P - e.P).T)  # whitened difference
    assert np.max(np.abs(np.linalg.eigvalsh(W))) < 0.02
    err = e.x[:12] - truth(1800.0, force)(e.t_s)
    assert err @ np.linalg.solve(e.P[:12, :12], err) < stats.chi2.ppf(0.999, 12)


def _monte_carlo(cls_kw, n_runs, duration_s, P0, sigma_att, seed):
    """NEES at the end of the arc and the NIS sum and dof of each run."""
    meas = clean(duration_s)
    x_end = truth(duration_s)(max(t for t, _, _ in meas))
    nees, nis, dof = [], 0.0, 0
    L = np.linalg.cholesky(P0)
    for run in range(n_runs):
        rng = np.random.default_rng([seed, run])
        cls, kw = cls_kw
        f = make(cls, X_T0 + L @ rng.normal(size=12), P0, sigma_att, **kw)
        for m in noisy(meas, rng, sigma_att):
            rec = f.update(m)
            assert rec.accepted, rec.detail
            nis += rec.nis
            dof += rec.dof
        err = f.estimate.x[:12] - x_end
        nees.append(err @ np.linalg.solve(f.estimate.P[:12, :12], err))
    return np.array(nees), nis, dof


@pytest.mark.slow
@pytest.mark.parametrize("cls", [O.OrbitEKF, O.OrbitUKF])
def test_nees_and_nis_consistent(cls):
    """Seeded Monte Carlo (truth fixed, initial estimate ~ N(x, P0), fresh noise, attitude known
    to 10 urad): N ANEES ~ chi2(12 N) and the summed NIS ~ chi2(sum of dof), each inside its
    two-sided 95 % band (Bar-Shalom et al. 2001, sec. 5.4.2). Small N here;
    benchmarks/orbit_filters.py --nees-runs runs more."""
    n_runs, n = 16, 12
    nees, nis, dof = _monte_carlo(
        (cls, {}), n_runs, 3600.0, prior(100.0, 1e-3, 100.0, 1e-3), 1e-5, 5
    )
    lo, hi = stats.chi2.ppf([0.025, 0.975], n_runs * n)
    assert lo < nees.sum() < hi, nees.mean()
    lo, hi = stats.chi2.ppf([0.025, 0.975], dof)
    assert lo < nis < hi, nis / dof


@pytest.mark.slow
def test_large_prior_needs_iterations_or_sigma_points():
    """With the approach's 10 km ephemeris prior the line of sight is nonlinear at 300 km: the
    plain EKF's NEES explodes; the iterated EKF and the UKF stay near chi2(12)."""
    P0 = prior(100.0, 1e-3, 10e3, 1e-2)
    cases = {
        "ekf": (O.OrbitEKF, {}),
        "iekf": (O.OrbitEKF, {"iterations": 3}),
        "ukf": (O.OrbitUKF, {}),
    }
    anees = {k: _monte_carlo(c, 4, 1200.0, P0, 0.0, 9)[0].mean() for k, c in cases.items()}
    assert anees["ekf"] > 100.0, anees
    assert anees["iekf"] < 24.0 and anees["ukf"] < 24.0, anees


# --- the interface ---------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [O.OrbitEKF, O.OrbitUKF])
def test_bad_measurements_rejected_with_their_reason(cls):
    f = make(cls, X_T0, prior(100.0, 1e-3, 100.0, 1e-3))
    (t1, _, rr), (t2, _, los_b) = clean(3600.0)[3:5]
    rr_cov = np.diag(SIG_RR**2)
    los = Q.to_matrix(Q_B_CAM).T @ los_b
    cam_cov = SIG_CAM**2 * np.eye(3)
    good = Measurement(t1, "radiometric", rr, rr_cov)
    cases = [
        (Measurement(t1, "radiometric", [np.nan, rr[1]], rr_cov), "not_finite"),
        (Measurement(t1, "radiometric", [rr[0], np.inf], rr_cov), "not_finite"),
        (Measurement(t1, "radiometric", rr, rr_cov, valid=False), "invalid"),
        (Measurement(t1, "radiometric", [*rr, 0.0], np.eye(3)), "shape"),
        (Measurement(t1, "nav_camera", los[:2], cam_cov[:2, :2]), "shape"),
        (Measurement(t1, "nav_camera", 2.0 * los, cam_cov), "shape"),
        (Measurement(t1, "radiometric", rr + np.array([1e4, 0.0]), rr_cov), "gated"),
        (
            Measurement(t1, "nav_camera", Q.rotate(Q.from_rotvec([0.1, 0, 0]), los), cam_cov),
            "gated",
        ),
        (Measurement(t1, "radiometric", rr, np.full((2, 2), np.nan)), "not_finite"),
        (Measurement(t1, "star_tracker_1", [0.0, 0.0, 0.0, 1.0], np.eye(3)), "unused"),
    ]
    before = f.peek(t1)
    for m, reason in cases:
        rec = f.update(m)
        assert (rec.accepted, rec.reason) == (False, reason), (m, rec.detail)
        now = f.peek(t1)
        np.testing.assert_array_equal(now.x, before.x)
        np.testing.assert_array_equal(now.P, before.P)
        assert np.all(np.isfinite(now.x)) and np.all(np.isfinite(now.P))
    assert f.update(good).accepted
    after = f.estimate
    for m, reason in [
        (good, "duplicate"),
        (Measurement(t1 - 1.0, "radiometric", rr, rr_cov), "out_of_order"),
    ]:
        rec = f.update(m)
        assert (rec.accepted, rec.reason) == (False, reason)
        np.testing.assert_array_equal(f.estimate.x, after.x)
        np.testing.assert_array_equal(f.estimate.P, after.P)
    assert f.update(Measurement(t2, "nav_camera", los, cam_cov)).accepted


def test_camera_without_attitude_is_unused_and_unused_does_not_predict():
    f = O.OrbitUKF(T0, X_T0, prior(100, 1e-3, 100, 1e-3), EPH, GM_SB)
    m = Measurement(T0 + 60.0, "nav_camera", [0.0, 0.0, 1.0], SIG_CAM**2 * np.eye(3))
    rec = f.update(m)
    assert (rec.accepted, rec.reason) == (False, "unused") and "attitude" in rec.detail
    rec = f.update(Measurement(T0 + 120.0, "gyro", [0.0, 0.0, 0.0], np.eye(3)))
    assert rec.reason == "unused" and f.t_s == T0 + 60.0  # not predicted to the gyro's time


@pytest.mark.parametrize("cls", [O.OrbitEKF, O.OrbitUKF])
def test_predict_backwards_raises_and_peek_does_not_change(cls):
    f = make(cls, X_T0, prior(100, 1e-3, 100, 1e-3))
    est = f.predict(T0 + 600.0)
    with pytest.raises(EstimatorInputError, match="before"):
        f.predict(T0 + 599.0)
    peeked = f.peek(T0 + 7200.0, (np.array([0.039, 0.0, 0.0]), MASS_KG))
    assert peeked.t_s == T0 + 7200.0 and peeked.P[0, 0] > est.P[0, 0]
    assert f.t_s == T0 + 600.0
    np.testing.assert_array_equal(f.estimate.x, est.x)
    np.testing.assert_array_equal(f.estimate.P, est.P)
    assert f.estimate.labels == O.LABELS and len(O.LABELS) == O.N_STATE == 18
    with pytest.raises(EstimatorInputError, match="u"):
        f.predict(T0 + 700.0, (np.zeros(3), -1.0))


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"x0": np.r_[X_T0[:11], np.nan]}, "x0"),
        ({"x0": X_T0[:6]}, "x0"),
        ({"P0": -np.eye(12)}, "P0"),
        ({"P0": np.eye(6)}, "P0"),
        ({"P0": np.triu(np.ones((12, 12)))}, "P0"),
        ({"ephemeris": object()}, "ephemeris"),
        ({"gm_sb": -1.0}, "gm_sb"),
        ({"gm_sun": math.inf}, "gm_sun"),
        ({"q_b_cam": [0.0, 0.0, 0.0, 0.0]}, "q_b_cam"),
        ({"max_step_s": 0.0}, "max_step_s"),
        ({"process_noise": "loud"}, "process_noise"),
        ({"gate_probability": 1.5}, "gate_probability"),
    ],
)
def test_bad_construction_names_the_field(kw, field):
    args = {"x0": X_T0, "P0": np.eye(12), "ephemeris": EPH, "gm_sb": GM_SB} | kw
    with pytest.raises(EstimatorInputError, match=field):
        O.OrbitUKF(
            T0, args.pop("x0"), args.pop("P0"), args.pop("ephemeris"), args.pop("gm_sb"), **args
        )


def test_other_bad_inputs_name_the_field():
    with pytest.raises(EstimatorInputError, match="psd_srp"):
        O.OrbitProcessNoise(psd_srp_m2_s3=-1.0)
    with pytest.raises(EstimatorInputError, match="iterations"):
        O.OrbitEKF(T0, X_T0, np.eye(12), EPH, GM_SB, iterations=0)
    f = O.OrbitEKF(T0, X_T0, np.eye(12), EPH, GM_SB)
    with pytest.raises(EstimatorInputError, match="P_att"):
        f.set_attitude(Q_I_B, -np.eye(3))
    with pytest.raises(EstimatorInputError, match="q_i_b"):
        f.set_attitude([0.0, 0.0, 0.0, 0.0])


def test_from_design_and_relative():
    design = design_of(SCENARIO)
    P0 = prior(100, 1e-3, 10e3, 1e-2)
    f = O.orbit_filter_from_design("ukf", design, EPH, GM_SB, T0, X_T0, P0)
    assert isinstance(f, O.OrbitUKF)
    np.testing.assert_allclose(f.model.q_b_cam, Q.normalize(design.camera_q_b_cam))
    assert f.model.noise.psd_srp_m2_s3 == 0.0  # the SRP: the cannonball and its error state
    assert f.model.noise.srp_sigma_frac == O.DEFAULT_SRP_SIGMA_FRAC
    assert f.srp_gm == pytest.approx(
        SOLAR_IRRADIANCE_1AU_W_M2 / C_M_S * AU_M**2 * design.srp_area_m2 / design.wet_mass_kg,
        rel=1e-12,
    )
    x_rel, P_rel = O.relative(f.estimate)
    np.testing.assert_array_equal(x_rel, X_T0[0:6] - X_T0[6:12])
    np.testing.assert_allclose(
        np.sqrt(np.diag(P_rel)), [math.hypot(100, 10e3)] * 3 + [math.hypot(1e-3, 1e-2)] * 3
    )
    with pytest.raises(EstimatorInputError, match="kind"):
        O.orbit_filter_from_design("pf", design, EPH, GM_SB, T0, X_T0, P0)


@pytest.mark.parametrize("dt", [10.0, 60.0, 600.0])
def test_compiled_ukf_predict_equals_filterpys(dt):
    """OrbitUKF's predict, compiled in one call (orbit.ukf_predict_kernel), against filterpy's
    UnscentedKalmanFilter.predict with the same sigma points, weights and batched propagation:
    the same prior to rounding, with and without thrust."""
    import copy

    for acc in (None, (np.array([1e-2, -2e-2, 3e-3]), 178.0)):
        f = O.OrbitUKF(T0, X_T0, prior(1e3, 1e-2, 1e3, 1e-4), EPH, GM_SB)
        g = copy.deepcopy(f)
        f.predict(T0 + dt, u=acc)
        a, _, _ = g._control(acc)
        Qd = g.model.process_noise(dt, a, g._mean()[O.SC_R], g.srp_gm)
        g._predict_filterpy(dt, a, Qd, g.srp_gm)
        np.testing.assert_allclose(f.estimate.x, g._kf.x, rtol=1e-14, atol=1e-9)
        # covariances to rounding relative to their scale: |dP_ij| <= 1e-12 sqrt(P_ii P_jj)
        d = np.sqrt(np.diag(g._kf.P))
        assert np.max(np.abs(f.estimate.P - g._kf.P) / np.outer(d, d)) < 1e-12


def test_radiometric_model_follows_the_full_light_time_solution_off_the_mean():
    """The linearised radiometric model (the prediction at the mean plus the variation of the
    bounce-time geometry) against the full light-time solution at a perturbed state: within a
    few centimetres (the light time's own change with a 1 km error, against a 1 m noise) and a
    micrometre per second for 1 km and 1 cm/s errors, where leaving out the bounce's -tau v (the
    instantaneous geometry at reception) misses by metres."""
    m = model()
    t = T0 + 600.0
    x = truth(3600.0)(t)
    at = lambda xx: m.radiometric(xx, t, np.zeros(3), np.zeros(2), np.eye(2))  # noqa: E731
    base = at(x)
    rng = np.random.default_rng(3)
    for _ in range(5):
        d = np.zeros(12)
        d[0:3] = 1e3 * rng.normal(size=3) / math.sqrt(3)
        d[3:6] = 1e-2 * rng.normal(size=3) / math.sqrt(3)
        full = at(x + d).h_rows((x + d)[None, :])[0]  # exact at its own mean
        lin = base.h_rows((x + d)[None, :])[0]
        assert abs(full[0] - lin[0]) < 0.1 and abs(full[1] - lin[1]) < 1e-6
    # the velocity partial is the light time: d rho / d v = -tau u (tau ~ 1e2 s here)
    H = base.jacobian(x)
    u = H[0, 0:3]
    tau = -float(H[0, 3:6] @ u)
    assert 10.0 < tau < 2000.0


def test_srp_process_noise_is_larger_along_the_sun_line():
    """Q's SRP part is psd (f I + (1 - f) s s^T) per axis pair (Bar-Shalom eq. 6.2.2-12 along
    each principal axis): the velocity variance over T is psd T along the Sun line s and
    f psd T across it; f = 1 is the isotropic model."""
    psd, f, T = 2e-11, 0.25, 60.0
    m = model(process_noise=O.OrbitProcessNoise(psd, 0.0, 0.0, f))
    r = np.array([1.0, 2.0, -0.5]) * 1e11
    s = r / np.linalg.norm(r)
    across = np.cross(s, [0.0, 0.0, 1.0])
    across /= np.linalg.norm(across)
    Qv = m.process_noise(T, None, r)[3:6, 3:6]
    assert float(s @ Qv @ s) == pytest.approx(psd * T, rel=1e-12)
    assert float(across @ Qv @ across) == pytest.approx(f * psd * T, rel=1e-12)
    iso = model(process_noise=O.OrbitProcessNoise(psd, 0.0, 0.0, 1.0))
    np.testing.assert_allclose(
        iso.process_noise(T, None, r)[:12, :12], iso.process_noise(T, None)[:12, :12], rtol=0
    )
    with pytest.raises(EstimatorInputError, match="srp_cross_fraction"):
        O.OrbitProcessNoise(psd, 0.0, 0.0, 1.5)
