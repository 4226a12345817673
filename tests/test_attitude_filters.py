"""The onboard attitude filters (awareness.onboard.estimation.attitude): MEKF and USQUE.

The truth is made here: a slew-like rate profile held over each 0.1 s gyro interval and
integrated with sim.models.quaternion.propagate (so the kinematics are exact), read by the
truth sensors of sim.sensors.attitude_sensors themselves (Farrenkopf gyro, star tracker with
10/20 arcsec noise at 1 Hz, the six cosine sun sensors), each from its own seeded Generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy import linalg, stats
from scipy.spatial.transform import Rotation

from awareness.onboard.estimation.attitude import (
    GYRO_ID,
    AttitudeMEKF,
    AttitudeUKF,
    merwe_weights,
    sigma_offsets,
)
from awareness.onboard.estimation.core import EstimatorInputError
from sim.models import quaternion as Q
from sim.models.design import SUN_SENSOR_NORMALS_B
from sim.models.frames import skew
from sim.models.interfaces import Measurement
from sim.sensors.attitude_sensors import Gyro, StarTracker, SunSensor
from sim.sensors.config import GyroConfig, SensorsConfig, StarTrackerConfig, SunSensorsConfig

FILTERS = (AttitudeMEKF, AttitudeUKF)
ARCSEC = math.pi / (180.0 * 3600.0)
DT = 0.1
#: Gyro: GyroConfig's sigma_v, sigma_u (REFERENCE-PARAMETERS; Crassidis & Junkins 2012 sec. 7.2),
#: zero fixed bias and a 1e-5 rad/s (2 deg/h) random initial bias per axis.
GYRO = GyroConfig(period_s=DT, initial_bias_sigma_rad_s=1e-5)
#: Star tracker at 1 Hz, 10 arcsec cross-boresight and 20 arcsec about it (the 5-20 arcsec class
#: of CubeSat trackers), StarTrackerConfig's default mount (boresight on body -y).
TRACKER = StarTrackerConfig(period_s=1.0, sigma_cross_rad=10 * ARCSEC, sigma_about_rad=20 * ARCSEC)
ST2_MOUNT = SensorsConfig().star_tracker_2.q_b_st  # the second tracker's (off by default)
SUN = SunSensorsConfig()
SUN_IDS = {f"sun_sensor_{face}": n for face, n in SUN_SENSOR_NORMALS_B.items()}
U_SUN_I = np.array([0.6, -0.5, 0.62]) / np.linalg.norm([0.6, -0.5, 0.62])
SIGMA_ATT0 = 1e-3  # rad, initial attitude 1-sigma per axis


class _State:
    """What the truth sensors read."""

    def __init__(self, q_i_b, omega_b):
        self.q_i_b = q_i_b
        self.omega_b = omega_b
        self.u_sun_b = Q.rotate_inverse(q_i_b, U_SUN_I)
        self.irradiance_w_m2 = 1361.0


def rates(t: np.ndarray) -> np.ndarray:
    """A slew-like body rate [rad/s]: ~0.7 deg/s about a wandering axis."""
    t = np.asarray(t)[:, None]
    return np.array([0.008, -0.004, 0.006]) + 0.006 * np.sin(
        2.0 * np.pi * t / 40.0 + np.array([0.0, 1.0, 2.0])
    )


@dataclass
class Truth:
    times: np.ndarray  # gyro sample times
    gyro: list  # gyro Measurements
    others: dict  # index of a gyro time -> the Measurements at that time
    q: np.ndarray  # (K, 4) true q_i_b at each gyro time
    b: np.ndarray  # (K, 3) true bias at each gyro time


def make_truth(
    seed: int, duration_s: float, q0: np.ndarray, gyro=GYRO, tracker=TRACKER, sun=True
) -> Truth:
    rg, rs, *rsun = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(8))
    g = Gyro(GYRO_ID, gyro, rg)
    st = StarTracker("star_tracker_1", tracker, rs)
    suns = [SunSensor(sid, n, SUN, r) for (sid, n), r in zip(SUN_IDS.items(), rsun, strict=True)]
    K = round(duration_s / DT)
    times = DT * np.arange(1, K + 1)
    w = rates(times)
    q, qs, bs, gyro_ms, others = q0, [], [], [], {}
    every = round(tracker.period_s / DT)
    for k in range(K):
        q = Q.propagate(q, w[k], DT)  # the rate w[k] held over (t_(k-1), t_k]
        state = _State(q, w[k])
        gyro_ms.append(g.sample(state, times[k]))
        qs.append(q)
        bs.append(g.bias_rad_s)
        if (k + 1) % every == 0:
            ms = [st.sample(state, times[k])]
            if sun:
                ms += [s.sample(state, times[k]) for s in suns]
            others[k] = ms
    return Truth(times, gyro_ms, others, np.array(qs), np.array(bs))


def make_filter(cls, q0, P0=None, **kw):
    P0 = np.diag([SIGMA_ATT0**2] * 3 + [GYRO.initial_bias_sigma_rad_s**2] * 3) if P0 is None else P0
    f = cls(
        0.0,
        q0,
        np.zeros(3),
        P0,
        GYRO.sigma_v_rad_sqrt_s,
        GYRO.sigma_u_rad_s1p5,
        DT,
        {"star_tracker_1": TRACKER.q_b_st, "star_tracker_2": ST2_MOUNT},
        SUN_IDS,
        math.radians(SUN.fov_half_angle_deg),
        **kw,
    )
    f.set_sun_direction_i(U_SUN_I)
    return f


def run(f, truth: Truth, block: bool = True, trace=None):
    """Feed ``truth`` to ``f``: gyro samples (in blocks up to each 1 Hz time, or one by one),
    then the 1 Hz measurements. ``trace(k, f)`` after each 1 Hz time."""
    start = 0
    for k in sorted(truth.others):
        if block:
            f.propagate_gyro_block(
                truth.times[start : k + 1], np.array([m.value for m in truth.gyro[start : k + 1]])
            )
        else:
            for m in truth.gyro[start : k + 1]:
                assert f.update(m).accepted
        start = k + 1
        for m in truth.others[k]:
            f.update(m)
        if trace is not None:
            trace(k, f)
    return f


def initial_state(rng):
    """An estimate q0_hat and the truth q0 = q0_hat (x) exp(dtheta0), dtheta0 ~ N(0, P0)."""
    q_hat = Q.normalize(rng.standard_normal(4))
    return q_hat, Q.multiply(q_hat, Q.from_rotvec(SIGMA_ATT0 * rng.standard_normal(3)))


# --- the kernels are the quaternion module and the textbook transition --------------------


@pytest.mark.parametrize("cls", FILTERS)
def test_gyro_propagation_is_the_quaternion_module(cls):
    """The compiled mean propagation equals Q.propagate with omega_m - b, sample by sample
    (for USQUE up to its second-order mean shift from the bias spread, made negligible here)."""
    rng = np.random.default_rng(1)
    q0 = Q.normalize(rng.standard_normal(4))
    b0 = np.array([1e-4, -2e-4, 3e-4])
    f = cls(0.0, q0, b0, np.diag([1e-8] * 3 + [1e-16] * 3), 1e-5, 1e-9, DT, {}, {})
    t = DT * np.arange(1, 31)
    w = rates(t) + rng.standard_normal((30, 3)) * 1e-3
    f.propagate_gyro_block(t, w)
    q = q0
    for wk in w:
        q = Q.propagate(q, wk - b0, DT)
    assert Q.angle_between(f.q_i_b, q) < 1e-13
    np.testing.assert_allclose(f.omega_b, w[-1] - b0, rtol=0, atol=1e-18)


def test_mekf_transition_and_process_noise_are_the_textbook_ones():
    """One step with P = I: P = Phi Phi^T + Q with Phi = expm(F dt),
    F = [[-[w x], -I], [0, 0]] (Markley & Crassidis 2014, sec. 6.2) and Q their eq. 6.93."""
    w = np.array([0.3, -0.2, 0.5])  # fast, so the closed form is exercised beyond its series
    sv, su, dt = 2e-3, 3e-4, 0.7
    f = AttitudeMEKF(0.0, Q.IDENTITY, np.zeros(3), np.eye(6), sv, su, DT, {}, {}, omega0_b=w)
    f.predict(dt)
    F = np.zeros((6, 6))
    F[:3, :3] = -skew(w)
    F[:3, 3:] = -np.eye(3)
    Phi = linalg.expm(F * dt)
    Qd = np.block(
        [
            [(sv**2 * dt + su**2 * dt**3 / 3) * np.eye(3), -(su**2 * dt**2 / 2) * np.eye(3)],
            [-(su**2 * dt**2 / 2) * np.eye(3), su**2 * dt * np.eye(3)],
        ]
    )
    np.testing.assert_allclose(f.estimate.P, Phi @ Phi.T + Qd, rtol=0, atol=1e-13)
    # Phi11 is the transposed rotation of the step (the error seen from the new body axes).
    np.testing.assert_allclose(Phi[:3, :3], Q.to_matrix(Q.from_rotvec(w * dt)).T, atol=1e-14)


@pytest.mark.parametrize("cls", FILTERS)
def test_predict_extrapolates_with_the_last_bias_corrected_rate(cls):
    b0 = np.array([2e-4, 0.0, -1e-4])
    f = cls(0.0, Q.IDENTITY, b0, np.diag([1e-8] * 3 + [1e-16] * 3), 1e-5, 1e-9, DT, {}, {})
    w = np.array([0.01, 0.02, -0.03])
    f.update(Measurement(0.1, GYRO_ID, w, np.eye(3)))
    q1 = f.q_i_b
    peek = f.peek(0.45)
    assert f.t_s == 0.1  # peek leaves the filter alone
    est = f.predict(0.45)
    np.testing.assert_array_equal(peek.x, est.x)
    assert Q.angle_between(est.x[:4], Q.propagate(q1, w - b0, 0.35)) < 1e-14
    np.testing.assert_allclose(f.omega_b, w - b0, atol=1e-18)
    np.testing.assert_array_equal(f.bias_rad_s, b0)


@pytest.mark.parametrize("cls", FILTERS)
def test_block_equals_sample_by_sample(cls):
    rng = np.random.default_rng(2)
    q_hat, q0 = initial_state(rng)
    truth = make_truth(3, 20.0, q0)
    a = run(make_filter(cls, q_hat), truth, block=True)
    b = run(make_filter(cls, q_hat), truth, block=False)
    assert a.t_s == b.t_s
    np.testing.assert_allclose(a.estimate.x, b.estimate.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.estimate.P, b.estimate.P, rtol=1e-12, atol=1e-24)


@pytest.mark.parametrize("cls", FILTERS)
def test_a_bad_sample_in_a_block_is_rejected_and_the_rest_used(cls):
    t = DT * np.arange(1, 11)
    w = rates(t)
    bad = w.copy()
    bad[4] = np.nan
    a = make_filter(cls, Q.IDENTITY)
    a.propagate_gyro_block(t, bad)
    b = make_filter(cls, Q.IDENTITY)
    for k in range(10):
        if k != 4:
            b.update(Measurement(t[k], GYRO_ID, w[k], np.eye(3)))
    np.testing.assert_allclose(a.estimate.x, b.estimate.x, rtol=0, atol=1e-15)
    assert [r.reason for r in a.innovations] == ["not_finite"]  # accepted samples: no record
    # A block before the filter's time: every sample rejected, nothing changed.
    x = a.estimate.x
    a.propagate_gyro_block(t[:3], w[:3])
    np.testing.assert_array_equal(a.estimate.x, x)
    assert [r.reason for r in a.innovations[1:]] == ["out_of_order"] * 3
    with pytest.raises(EstimatorInputError, match="propagate_gyro_block"):
        a.propagate_gyro_block(t, w[:, :2])


@pytest.mark.parametrize("cls", FILTERS)
def test_gyro_after_another_update_at_its_time_redoes_the_extrapolated_stretch(cls):
    """A tracker processed before the gyro sample of the same time: the filter extrapolated
    with the old rate; the gyro sample then undoes that stretch and redoes it with its own
    rate, so that with an update that changed nothing the mean is the gyro-first one."""
    b0 = np.zeros(3)
    w1, w2 = np.array([0.01, 0.0, 0.0]), np.array([0.0, 0.012, 0.005])
    f = make_filter(cls, Q.IDENTITY)
    f.update(Measurement(0.1, GYRO_ID, w1, np.eye(3)))
    q_pred = f.peek(0.2).x[:4]  # a tracker reading equal to the prediction: nu = 0, dx = 0
    z = Q.multiply(q_pred, TRACKER.q_b_st)
    rec = f.update(Measurement(0.2, "star_tracker_1", z, np.eye(3) * (10 * ARCSEC) ** 2))
    assert rec.accepted and np.allclose(rec.nu, 0.0, atol=1e-15)
    f.update(Measurement(0.2, GYRO_ID, w2, np.eye(3)))
    expected = Q.propagate(Q.propagate(Q.IDENTITY, w1 - b0, DT), w2 - b0, DT)
    assert Q.angle_between(f.q_i_b, expected) < 1e-14
    # Without the redo the error would be |w2 - w1| dt:
    assert np.linalg.norm(w2 - w1) * DT > 1e-3


# --- the quaternion convention of the star-tracker residual --------------------------------


@pytest.mark.parametrize("cls", FILTERS)
def test_star_tracker_residual_sign_and_frame(cls):
    """A tracker reading q_i_b (x) q_b_st (x) exp(phi_st), made with scipy, has the residual
    R_b_st phi_st in body axes, its covariance is rotated into body axes (the large roll
    variance along the boresight, body -y), and the update moves the estimate toward it."""
    q_hat = Q.normalize(np.array([0.3, -0.2, 0.5, 0.8]))
    phi_st = np.array([2e-4, -1e-4, 3e-4])
    r_b_st = Rotation.from_quat(TRACKER.q_b_st)
    q_meas = (Rotation.from_quat(q_hat) * r_b_st * Rotation.from_rotvec(phi_st)).as_quat()
    nu_scipy = (
        Rotation.from_quat(q_hat).inv() * Rotation.from_quat(q_meas) * r_b_st.inv()
    ).as_rotvec()
    cov = np.diag([TRACKER.sigma_cross_rad**2] * 2 + [TRACKER.sigma_about_rad**2])
    f = make_filter(cls, q_hat, P0=np.diag([1e-6] * 3 + [1e-10] * 3))
    rec = f.update(Measurement(0.0, "star_tracker_1", q_meas, cov))
    assert rec.accepted
    np.testing.assert_allclose(rec.nu, r_b_st.apply(phi_st), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.nu, nu_scipy, rtol=0, atol=1e-12)
    R_b = rec.S - np.diag([1e-6] * 3)
    # (USQUE's S is R + the sigma points' spread of the residual, ~P (1 + 1e-6): atol 1e-12.)
    np.testing.assert_allclose(R_b, r_b_st.as_matrix() @ cov @ r_b_st.as_matrix().T, atol=1e-12)
    boresight_b = np.linalg.eigh(R_b)[1][:, -1]
    np.testing.assert_allclose(abs(boresight_b), [0.0, 1.0, 0.0], atol=1e-9)
    q_true = Q.multiply(q_hat, Q.from_rotvec(r_b_st.apply(phi_st)))
    assert Q.angle_between(f.q_i_b, q_true) < 0.05 * Q.angle_between(q_hat, q_true)


@pytest.mark.parametrize("cls", FILTERS)
def test_sun_sensor_update_moves_the_prediction_toward_the_reading(cls):
    q_hat = Q.from_rotvec(np.array([0.2, -0.4, 0.1]))
    f = make_filter(cls, q_hat, P0=np.diag([1e-4] * 3 + [1e-10] * 3))
    s_b = Q.rotate_inverse(q_hat, U_SUN_I)
    sid = max(SUN_IDS, key=lambda k: float(np.dot(SUN_IDS[k], s_b)))  # the face most lit
    n_b = np.array(SUN_IDS[sid])
    # The truth: q_hat turned by 5 mrad about n x s (the axis the cosine is most sensitive to).
    axis = np.cross(n_b, s_b) / np.linalg.norm(np.cross(n_b, s_b))
    q_true = Q.multiply(q_hat, Q.from_rotvec(5e-3 * axis))
    y = float(n_b @ Q.rotate_inverse(q_true, U_SUN_I))
    rec = f.update(Measurement(0.0, sid, [y], [[SUN.sigma_output**2]]))
    assert rec.accepted
    # nu = y - h(q_hat) (USQUE: y - the sigma points' mean reading, which the curvature of the
    # cosine moves by ~P/2 ~ 5e-5 here).
    assert rec.nu[0] == pytest.approx(y - float(n_b @ s_b), rel=0.03)
    after = float(n_b @ Q.rotate_inverse(f.q_i_b, U_SUN_I))
    # The residual left is nu R / S (scalar Kalman update), to the linearisation.
    R = SUN.sigma_output**2
    assert (y - after) == pytest.approx(rec.nu[0] * R / rec.S[0, 0], rel=0.05)
    # The correction is a rotation about n x s toward the truth (no component along s: the Sun
    # direction says nothing about a rotation about itself).
    d = Q.error_rotvec(q_hat, f.q_i_b)
    assert d @ axis > 0.0 and abs(d @ s_b) < 1e-3 * np.linalg.norm(d)


# --- MEKF and USQUE agree; the filters are consistent; the bias converges -----------------


def test_mekf_and_usque_agree():
    """On one seeded minute of data, at every 1 Hz update: the attitude and bias estimates
    differ by < 1 % of sigma and the sigmas by < 10 % (measured: 2e-6 of sigma and 1e-7)."""
    rng = np.random.default_rng(4)
    q_hat, q0 = initial_state(rng)
    truth = make_truth(5, 60.0, q0)
    snaps = {}
    for cls in FILTERS:
        snaps[cls] = []
        run(
            make_filter(cls, q_hat),
            truth,
            trace=lambda k, f, out=snaps[cls]: out.append(
                (f.q_i_b, f.bias_rad_s, f.estimate.sigma)
            ),
        )
    for (q_e, b_e, sig_e), (q_u, b_u, sig_u) in zip(*snaps.values(), strict=True):
        assert Q.angle_between(q_e, q_u) < 0.01 * sig_e[:3].min()
        assert np.all(np.abs(b_e - b_u) < 0.01 * sig_e[3:])
        assert np.all(np.abs(sig_u / sig_e - 1.0) < 0.1)


@pytest.mark.parametrize("cls", FILTERS)
def test_bias_converges_to_the_truth(cls):
    """A 20-40 deg/h bias, unknown (b0 = 0, sigma 3e-4 rad/s): after 300 s of 1 Hz tracker
    updates the estimate is within 3 sigma of the truth and sigma has shrunk a hundredfold."""
    gyro = GyroConfig(
        period_s=DT, initial_bias_rad_s=(1e-4, -2e-4, 1.5e-4), initial_bias_sigma_rad_s=0.0
    )
    truth = make_truth(6, 300.0, Q.IDENTITY, gyro=gyro, sun=False)
    f = run(make_filter(cls, Q.IDENTITY, P0=np.diag([1e-6] * 3 + [9e-8] * 3)), truth)
    sigma_b = f.estimate.sigma[3:]
    assert np.all(np.abs(f.bias_rad_s - truth.b[-1]) < 3.0 * sigma_b)
    assert np.all(sigma_b < 3e-4 / 100.0)
    assert Q.angle_between(f.q_i_b, truth.q[-1]) < 3.0 * f.estimate.sigma[:3].max() * math.sqrt(3)


def monte_carlo(cls, runs: int, duration_s: float = 60.0, seed: int = 100) -> dict:
    """NEES of the 6-state error at mid-run and at the end of each run, and the NIS of the
    accepted tracker and sun-sensor updates, over ``runs`` seeded runs."""
    nees_mid, nees_end, nis_st, nis_sun = [], [], [], []
    mid = round(duration_s / DT / 2) - 1
    for r in range(runs):
        rng = np.random.default_rng([seed, r])
        q_hat, q0 = initial_state(rng)
        truth = make_truth(seed * 1000 + r, duration_s, q0)
        f = make_filter(cls, q_hat)

        def trace(k, f, truth=truth):
            if k == mid:
                nees_mid.append(f.nees(truth.q[k], truth.b[k]))

        run(f, truth, trace=trace)
        nees_end.append(f.nees(truth.q[-1], truth.b[-1]))
        for rec in f.drain():
            if rec.accepted and rec.dof:
                (nis_st if rec.sensor_id.startswith("star") else nis_sun).append(rec.nis)
    return {k: np.array(v) for k, v in locals().items() if k.startswith(("nees_", "nis_"))}


def chi2_band(dof: int) -> tuple[float, float]:
    """Two-sided 95 % band of a chi-square(dof) sum (Bar-Shalom et al. 2001, sec. 5.4.2)."""
    return stats.chi2.ppf(0.025, dof), stats.chi2.ppf(0.975, dof)


@pytest.mark.slow
@pytest.mark.parametrize("cls", FILTERS)
def test_nees_and_nis_within_the_chi_square_band(cls):
    """Seeded Monte Carlo (30 runs of 60 s here; benchmarks/attitude_filters.py --nees-runs for
    more): the summed NEES (6 dof per run) at two times and the summed NIS of the tracker
    (3 dof) and sun-sensor (1 dof) updates inside their two-sided 95 % chi-square bands."""
    mc = monte_carlo(cls, 30)
    for key, dof in (("nees_mid", 6), ("nees_end", 6), ("nis_st", 3), ("nis_sun", 1)):
        v = mc[key]
        lo, hi = chi2_band(dof * v.size)
        assert lo < v.sum() < hi, (key, v.size, v.sum() / v.size / dof, lo, hi)
    # Most 1 Hz tracker readings used (the rest blinded by the Sun), one or two sun sensors lit.
    assert mc["nis_st"].size > 30 * 40 and mc["nis_sun"].size > 30 * 60


# --- rejections, through the public interface ---------------------------------------------


@pytest.mark.parametrize("cls", FILTERS)
def test_rejections_leave_the_estimate_unchanged(cls):
    rng = np.random.default_rng(7)
    q_hat, q0 = initial_state(rng)
    truth = make_truth(8, 5.0, q0)
    f = run(make_filter(cls, q_hat), truth)
    t = f.t_s
    cov = np.diag([TRACKER.sigma_cross_rad**2] * 2 + [TRACKER.sigma_about_rad**2])
    q_st = Q.multiply(f.q_i_b, TRACKER.q_b_st)
    outlier = Q.multiply(q_st, Q.from_rotvec(np.radians([1.0, 0.0, 0.0])))
    sun_cov = [[SUN.sigma_output**2]]
    assert f.update(Measurement(t, "star_tracker_1", q_st, cov)).accepted  # nu = 0: no change
    cases = [
        (Measurement(t, "star_tracker_1", [np.nan, 0, 0, 1], cov), "not_finite"),
        (Measurement(t, "star_tracker_1", [np.inf, 0, 0, 1], cov), "not_finite"),
        (Measurement(t, GYRO_ID, [np.nan, 0, 0], np.eye(3)), "not_finite"),
        (Measurement(float("nan"), GYRO_ID, [0, 0, 0], np.eye(3)), "not_finite"),
        (Measurement(t - 0.5, "star_tracker_1", q_st, cov), "out_of_order"),
        (Measurement(t - 0.05, GYRO_ID, [0, 0, 0], np.eye(3)), "out_of_order"),
        (Measurement(t, "star_tracker_1", q_st, cov), "duplicate"),
        (Measurement(t, GYRO_ID, [0, 0, 0], np.eye(3)), "duplicate"),
        (Measurement(t, "star_tracker_1", q_st, cov, valid=False), "invalid"),
        (Measurement(t, "star_tracker_2", np.ones(3), np.eye(3)), "shape"),
        (Measurement(t, "star_tracker_2", q_st, np.eye(4)), "shape"),
        (Measurement(t, "star_tracker_2", 2.0 * q_st, cov), "shape"),  # not a unit quaternion
        (Measurement(t + 0.1, GYRO_ID, np.ones(2), np.eye(2)), "shape"),  # not propagated
        (Measurement(t, "sun_sensor_px", [0.5, 0.5], np.eye(2)), "shape"),
        (Measurement(t, "magnetometer", [1.0, 0.0, 0.0], np.eye(3)), "unused"),
        (Measurement(t, "star_tracker_9", q_st, cov), "unused"),  # no mount given
        (Measurement(t, "sun_sensor_px", [0.0], sun_cov), "unused"),  # unlit
        (Measurement(t, "sun_sensor_px", [1.0], sun_cov), "unused"),  # saturated
        (Measurement(t, "sun_sensor_q", [0.5], sun_cov), "unused"),  # no normal given
    ]
    # The sun sensors whose normal is > 60 deg from the estimated Sun: lit readings "outside".
    s_b = Q.rotate_inverse(f.q_i_b, U_SUN_I)
    dark = next(k for k, n in SUN_IDS.items() if np.dot(n, s_b) < 0.4)
    cases.append((Measurement(t, dark, [0.7], sun_cov), "unused"))
    # Gated: a 1 deg outlier of the tracker, at a time in order (so the filter predicts to it).
    x, P = f.estimate.x, f.estimate.P
    for m, reason in cases:
        rec = f.update(m)
        assert not rec.accepted and rec.reason == reason, (m.sensor_id, m.value, rec)
        assert rec.detail.startswith(m.sensor_id)
        np.testing.assert_array_equal(f.estimate.x, x)
        np.testing.assert_array_equal(f.estimate.P, P)
        assert f.t_s == t
    rec = f.update(Measurement(t + 0.05, "star_tracker_1", outlier, cov))
    assert not rec.accepted and rec.reason == "gated" and rec.nis > 1e4  # ~(1 deg / 70 urad)^2
    est = f.estimate
    assert np.all(np.isfinite(est.x)) and np.all(np.isfinite(est.P))
    np.testing.assert_allclose(est.x, f.peek(t + 0.05).x)  # only the prediction to t + 0.05
    assert f.t_s == t + 0.05
    g = make_filter(cls, q_hat)
    g._u_sun_i = None  # a filter never told the Sun direction
    rec = g.update(Measurement(0.0, "sun_sensor_px", [0.5], sun_cov))
    assert rec.reason == "unused" and "set_sun_direction_i" in rec.detail


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"q0_i_b": [0, 0, 1]}, "q0_i_b"),
        ({"q0_i_b": [0, 0, 0, 2]}, "q0_i_b"),
        ({"b0_rad_s": [0, np.nan, 0]}, "b0_rad_s"),
        ({"P0": np.eye(5)}, "P0"),
        ({"P0": -np.eye(6)}, "P0"),
        ({"P0": np.triu(np.ones((6, 6)))}, "P0"),
        ({"sigma_v_rad_sqrt_s": 0.0}, "sigma_v_rad_sqrt_s"),
        ({"sigma_u_rad_s1p5": -1.0}, "sigma_u_rad_s1p5"),
        ({"gyro_period_s": 0.0}, "gyro_period_s"),
        ({"star_tracker_mounts": {"tracker": [0, 0, 0, 1]}}, "star_tracker_mounts"),
        ({"star_tracker_mounts": {"star_tracker_1": [0, 0, 1]}}, "star_tracker_mounts"),
        ({"sun_sensor_normals_b": {"sun_sensor_px": [2, 0, 0]}}, "sun_sensor_normals_b"),
        ({"sun_fov_half_angle_rad": 2.0}, "sun_fov_half_angle_rad"),
        ({"gate_probability": 1.0}, "gate_probability"),
        ({"t0_s": math.inf}, "t0_s"),
    ],
)
@pytest.mark.parametrize("cls", FILTERS)
def test_bad_inputs_name_the_field(cls, kw, field):
    args = {
        "t0_s": 0.0,
        "q0_i_b": Q.IDENTITY,
        "b0_rad_s": np.zeros(3),
        "P0": np.eye(6),
        "sigma_v_rad_sqrt_s": 1e-5,
        "sigma_u_rad_s1p5": 1e-9,
        "gyro_period_s": DT,
        "star_tracker_mounts": {},
        "sun_sensor_normals_b": {},
        "sun_fov_half_angle_rad": 1.0,
        "gate_probability": 0.99,
    }
    args.update(kw)
    with pytest.raises(EstimatorInputError, match=field):
        cls(**args)


def test_bad_sun_direction_and_predict_backwards_raise():
    f = make_filter(AttitudeMEKF, Q.IDENTITY)
    with pytest.raises(EstimatorInputError, match="u_sun_i"):
        f.set_sun_direction_i([0.0, 0.0, 0.0])
    with pytest.raises(EstimatorInputError, match="u_sun_i"):
        f.set_sun_direction_i([1.0, np.nan, 0.0])
    f.predict(1.0)
    with pytest.raises(EstimatorInputError, match="before the filter's time"):
        f.predict(0.5)


@pytest.mark.parametrize("cls", FILTERS)
def test_from_design_reads_the_mounts_and_the_gyro(cls):
    from sim.scenario import default_scenario, design_of

    design = design_of(default_scenario())
    f = cls.from_design(design, GyroConfig(), 0.0, Q.IDENTITY)
    assert f.estimate.P[0, 0] == pytest.approx(1e-4)
    assert f.estimate.P[3, 3] == pytest.approx(GyroConfig().initial_bias_sigma_rad_s ** 2)
    cov = np.eye(3) * 1e-8
    q_st = Q.multiply(Q.IDENTITY, design.star_trackers[0].q_b_st)
    assert f.update(Measurement(0.0, "star_tracker_1", q_st, cov)).accepted
    assert f.update(Measurement(0.0, "star_tracker_2", q_st, cov)).reason == "unused"  # off
    f.set_sun_direction_i([0.0, 0.0, -1.0])
    assert f.update(Measurement(0.0, "sun_sensor_mz", [0.99], [[1e-4]])).accepted
    with pytest.raises(EstimatorInputError, match="sigma_bias0_rad_s"):
        cls.from_design(design, GyroConfig(initial_bias_sigma_rad_s=0.0), 0.0, Q.IDENTITY)


def test_sigma_point_weights_are_filterpys():
    from filterpy.kalman import MerweScaledSigmaPoints

    for alpha, beta, kappa in ((1.0, 0.0, 0.0), (0.5, 2.0, 0.0), (1.0, 2.0, -3.0)):
        wm, wc, gamma = merwe_weights(6, alpha, beta, kappa)
        ref = MerweScaledSigmaPoints(6, alpha, beta, kappa)
        np.testing.assert_allclose(wm, ref.Wm, rtol=1e-14)
        np.testing.assert_allclose(wc, ref.Wc, rtol=1e-14)
        A = np.random.default_rng(9).standard_normal((6, 6))
        P = A @ A.T + np.eye(6)
        X = np.empty((13, 6))
        assert sigma_offsets(P, gamma, X)
        np.testing.assert_allclose(X, ref.sigma_points(np.zeros(6), P), rtol=0, atol=1e-12)
    assert not sigma_offsets(-np.eye(6), 1.0, X)


def test_usque_step_falls_back_to_the_linearised_one_without_a_cholesky_factor():
    """A P that is not positive definite (unreachable through the public interface, where
    Joseph updates and Q > 0 keep it SPD) is propagated by the MEKF step instead."""
    from awareness.onboard.estimation.attitude import _mekf_block, _usque_block

    wm, wc, gamma = merwe_weights(6, 1.0, 0.0, 0.0)
    t, w = DT * np.arange(1, 4), rates(DT * np.arange(1, 4))
    q_u, P_u = Q.IDENTITY.copy(), -np.eye(6)
    q_e, P_e = Q.IDENTITY.copy(), -np.eye(6)
    assert _usque_block(q_u, np.zeros(3), P_u, 0.0, t, w, 1e-9, 1e-19, gamma, wm, wc) == 3
    _mekf_block(q_e, np.zeros(3), P_e, 0.0, t, w, 1e-9, 1e-19)
    np.testing.assert_array_equal(q_u, q_e)
    np.testing.assert_array_equal(P_u, P_e)
