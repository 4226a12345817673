"""Statistical tests of every sensor noise model (slow: run with ``-m slow``).

Each test draws ``STAT_N`` samples (env ``AWARENESS_STAT_N``, default 2000) from a seeded sensor
with a fixed truth and checks, at the 99.9 % confidence level per statistic:

* mean: the whitened sample mean ``z_bar`` (``z = L^-1 (x - mu)``, ``L L^T`` = nominal cov)
  satisfies ``N |z_bar|^2 < chi2_{n, 0.999}``;
* variances: ``sum (z_i - z_bar_i)^2`` lies in the central 99.9 % of ``chi2_{N-1}``;
* correlations: Fisher's ``atanh(r) sqrt(N - 3)`` is inside ``+/- 3.29`` (normal, 99.9 %).

The Allan test records ``ALLAN_N`` gyro samples (``max(2e5, 100 * STAT_N)``, ~3 s) and checks
the log-log slopes -1/2 (angle random walk) and +1/2 (rate random walk) within 0.1, and the ARW
and RRW coefficients read off the fitted lines (IEEE Std 952-1997, Annex C) within 10 % / 25 %.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from scipy import stats
from sensor_states import rot_y, state

from sim.models import quaternion as Q
from sim.seeding import RunSeeds
from sim.sensors import (
    DownlinkCn0,
    DownlinkCn0Config,
    Gyro,
    GyroConfig,
    NavCamera,
    NavCameraConfig,
    Radiometric,
    RadiometricConfig,
    SensorsConfig,
    SensorSuite,
    StarTracker,
    StarTrackerConfig,
    SunSensor,
    SunSensorsConfig,
    WheelTachConfig,
    WheelTachometer,
    cluster_sizes,
    loglog_slope,
    overlapping_adev,
)

pytestmark = pytest.mark.slow

STAT_N = int(os.environ.get("AWARENESS_STAT_N", "2000"))
ALLAN_N = max(200_000, 100 * STAT_N)
Z999 = stats.norm.ppf(0.9995)  # two-sided 99.9 %


def rng(name: str, seed: int = 2024) -> np.random.Generator:
    return RunSeeds(seed).generator(name)


def check_moments(x: np.ndarray, mu: np.ndarray, cov: np.ndarray) -> None:
    """Sample mean and covariance of ``x`` (N, n) consistent with N(mu, cov) at 99.9 %."""
    x = np.atleast_2d(np.asarray(x, dtype=float).reshape(len(x), -1))
    n_s, n = x.shape
    L = np.linalg.cholesky(np.atleast_2d(cov))
    z = np.linalg.solve(L, (x - mu).T).T
    zbar = z.mean(axis=0)
    assert n_s * float(zbar @ zbar) < stats.chi2.ppf(0.999, n), f"mean: z_bar={zbar}"
    ss = ((z - zbar) ** 2).sum(axis=0)
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], n_s - 1)
    assert np.all((ss > lo) & (ss < hi)), f"variances/nominal: {ss / (n_s - 1)}"
    if n > 1:
        r = np.corrcoef(z, rowvar=False)
        iu = np.triu_indices(n, 1)
        assert np.all(np.abs(np.arctanh(r[iu])) * math.sqrt(n_s - 3) < Z999), f"corr: {r}"


def samples(sensor, s, n: int = STAT_N, t0: float = 0.0) -> list:
    out = [sensor.sample(s, t0 + k * sensor.period_s) for k in range(n)]
    assert all(m is not None for m in out)
    return out


def test_check_moments_can_fail():
    # The checker itself rejects a 10 % too large sigma and a shifted mean (so it can fail).
    x = np.random.default_rng(0).standard_normal((STAT_N, 2))
    check_moments(x, np.zeros(2), np.eye(2))
    with pytest.raises(AssertionError):
        check_moments(1.1 * x, np.zeros(2), np.eye(2))
    with pytest.raises(AssertionError):
        check_moments(x + 0.2, np.zeros(2), np.eye(2))


def test_star_tracker_noise_about_and_across_boresight():
    cfg = StarTrackerConfig()
    st_ = StarTracker("star_tracker_1", cfg, rng("star_tracker_1"))
    s = state(q_i_b=Q.from_rotvec(np.array([0.3, -0.2, 1.0])))
    q_true = Q.multiply(s.q_i_b, np.array(cfg.q_b_st))
    ms = samples(st_, s)
    err = np.array([Q.error_rotvec(q_true, m.value) for m in ms])  # sensor axes
    check_moments(err, np.zeros(3), ms[0].cov)
    assert ms[0].cov[2, 2] == cfg.sigma_about_rad**2


def test_gyro_white_noise():
    cfg = GyroConfig(sigma_u_rad_s1p5=0.0, initial_bias_sigma_rad_s=0.0)
    g = Gyro("gyro", cfg, rng("gyro"))
    w = np.array([0.01, -0.003, 0.002])
    ms = samples(g, state(omega_b=w))
    check_moments(np.array([m.value for m in ms]), w, ms[0].cov)
    # The nominal per-sample sigma is the REFERENCE-PARAMETERS figure, 9.7e-5 rad/s at 10 Hz.
    assert math.sqrt(ms[0].cov[0, 0]) == pytest.approx(9.7e-5, rel=1e-12)


def test_gyro_farrenkopf_bias_walk_and_residual():
    # b(k+1) - b(k) ~ N(0, sigma_u^2 dt I); omega_meas - omega - (b(k+1) + b(k))/2 ~
    # N(0, (sigma_v^2/dt + sigma_u^2 dt/12) I) (Crassidis & Junkins 2012, sec. 7.2).
    cfg = GyroConfig(sigma_u_rad_s1p5=1e-6)
    g = Gyro("gyro", cfg, rng("gyro"))
    s = state(omega_b=np.array([0.0, 0.02, 0.0]))
    db, res = [], []
    for k in range(STAT_N):
        b0 = g.bias_rad_s
        m = g.sample(s, 0.1 * k)
        b1 = g.bias_rad_s
        db.append(b1 - b0)
        res.append(m.value - s.omega_b - 0.5 * (b0 + b1))
    dt = cfg.period_s
    check_moments(np.array(db), np.zeros(3), np.eye(3) * cfg.sigma_u_rad_s1p5**2 * dt)
    var_white = cfg.sigma_v_rad_sqrt_s**2 / dt + cfg.sigma_u_rad_s1p5**2 * dt / 12.0
    check_moments(np.array(res), np.zeros(3), np.eye(3) * var_white)


def test_gyro_initial_bias_distribution():
    # One draw per gyro: across seeds the initial bias is N(b0, sigma_b0^2 I).
    cfg = GyroConfig(initial_bias_rad_s=(1e-6, 0.0, -1e-6))
    b = np.array([Gyro("gyro", cfg, rng("gyro", k)).bias_rad_s for k in range(STAT_N)])
    check_moments(b, np.array(cfg.initial_bias_rad_s), np.eye(3) * cfg.initial_bias_sigma_rad_s**2)


def test_sun_sensor_noise():
    cfg = SunSensorsConfig()
    ss = SunSensor("sun_sensor_pz", (0.0, 0.0, 1.0), cfg, rng("sun_sensor_pz"))
    ms = samples(ss, state(u_sun_b=rot_y(45.0)))
    check_moments(np.array([m.value for m in ms]), np.array([math.sqrt(0.5)]), ms[0].cov)


@pytest.mark.parametrize(
    ("name", "field", "value"),
    [
        ("array_current_wing_1", "array_current_a", np.array([0, 0, 0, 5.0, 0])),
        ("array_voltage_body_px", "array_voltage_v", np.array([30.0, 0, 0, 0, 0])),
        ("bus_voltage", "bus_voltage_v", 28.0),
        ("battery_current_2", "battery_current_a", np.array([0.0, -3.0])),
        ("battery_voltage_1", "battery_voltage_v", np.array([16.4, 0.0])),
        ("battery_temperature_1", "battery_temperature_k", np.array([290.0, 0.0])),
    ],
)
def test_power_telemetry_noise(name, field, value):
    sensor = SensorSuite(SensorsConfig(), RunSeeds(5), grouped=False).components[name]
    s = state(**{field: value})
    truth = float(value) if np.ndim(value) == 0 else float(value[sensor.index])
    ms = samples(sensor, s)
    check_moments(np.array([m.value for m in ms]), np.array([truth]), ms[0].cov)


def test_wheel_tach_noise():
    t = WheelTachometer("wheel_tach_2", 1, WheelTachConfig(), rng("wheel_tach_2"))
    w = np.array([0.0, 300.0, 0.0, 0.0])
    ms = samples(t, state(wheel_speeds_rad_s=w))
    check_moments(np.array([m.value for m in ms]), np.array([300.0]), ms[0].cov)


def test_radiometric_noise():
    rad = Radiometric("radiometric", RadiometricConfig(pass_duration_h=24.0), rng("radiometric"))
    s = state()
    t0 = 0.0
    truths, vals = [], []
    for k in range(STAT_N):
        t = t0 + 60.0 * k
        vals.append(rad.sample(s, t).value)
        truths.append(rad.truth(s, t))
    check_moments(np.array(vals) - np.array(truths), np.zeros(2), rad._cov)


def test_nav_camera_noise_in_the_tangent_plane():
    cam = NavCamera("nav_camera", NavCameraConfig(), rng("nav_camera"))
    s = state(r_sb_sun_i=state().r_sc_sun_i + 3e5 * rot_y(5.0))
    u = cam.truth(s)
    e1 = np.cross(u, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    ms = samples(cam, s)
    v = np.array([m.value for m in ms])
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-14)
    # First order: u_meas - u = phi x u, covariance sigma^2 (I - u u^T): sigma^2 I in (e1, e2).
    check_moments(v @ np.column_stack([e1, e2]), np.zeros(2), np.eye(2) * cam.config.sigma_rad**2)
    c = ms[0].cov
    np.testing.assert_allclose(e1 @ c @ e1, cam.config.sigma_rad**2, rtol=1e-6)


def test_downlink_cn0_and_frame_errors():
    cfg = DownlinkCn0Config()
    d = DownlinkCn0("downlink_cn0", cfg, rng("downlink_cn0"))
    fer, rate = 0.05, 1e6
    s = state(transmitting=True, link_cn0_dbhz=45.0, link_rate_bps=rate, link_fer=fer)
    ms = samples(d, s)
    n = int(rate * cfg.period_s / cfg.frame_bits)
    cov = np.diag([cfg.sigma_cn0_db**2, fer * (1 - fer) / n])
    check_moments(np.array([m.value for m in ms]), np.array([45.0, fer]), cov)


def test_allan_deviation_slopes_of_the_gyro():
    # Parameters: the default ARW sigma_v (REFERENCE-PARAMETERS) and a large RRW sigma_u chosen
    # so that the two lines cross at tau_c = sqrt(3) sigma_v / sigma_u = 3 s: then a 2e5-sample
    # (5.6 h) record at 10 Hz shows a decade of each slope. ADEV pooled over the three axes.
    sigma_v = GyroConfig().sigma_v_rad_sqrt_s
    tau_c = 3.0
    sigma_u = math.sqrt(3.0) * sigma_v / tau_c
    g = Gyro(
        "gyro", GyroConfig(sigma_u_rad_s1p5=sigma_u, initial_bias_sigma_rad_s=0.0), rng("gyro")
    )
    s = state()
    w = np.array([g.sample(s, 0.1 * k).value for k in range(ALLAN_N)])
    tau, adev = overlapping_adev(w, 0.1, cluster_sizes(ALLAN_N, per_decade=20))
    a = np.sqrt(np.mean(adev**2, axis=1))
    short = (0.1, tau_c / 10.0)
    long = (10.0 * tau_c, tau[-1])
    assert loglog_slope(tau, a, *short) == pytest.approx(-0.5, abs=0.1)
    assert loglog_slope(tau, a, *long) == pytest.approx(0.5, abs=0.1)
    # Coefficients read off the lines (IEEE 952 Annex C): N = ADEV sqrt(tau) (ARW line at
    # tau = 1 s), K = ADEV sqrt(3 / tau) (RRW line at tau = 3 s).
    sel = (tau >= short[0]) & (tau <= short[1])
    arw = math.exp(np.mean(np.log(a[sel] * np.sqrt(tau[sel]))))
    assert arw == pytest.approx(sigma_v, rel=0.1)
    sel = (tau >= long[0]) & (tau <= long[1])
    rrw = math.exp(np.mean(np.log(a[sel] * np.sqrt(3.0 / tau[sel]))))
    assert rrw == pytest.approx(sigma_u, rel=0.25)
    # And the raw curve at tau = 1 s: sqrt(sigma_v^2 + sigma_u^2/3) = 1.054 sigma_v.
    assert a[np.argmin(abs(tau - 1.0))] == pytest.approx(sigma_v, rel=0.1)
