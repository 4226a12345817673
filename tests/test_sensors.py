"""Fast tests of sim.sensors: truth cross-checks, gating, fault inputs, scheduling, config, Allan.

The statistical tests of the noise models (means, covariances, Allan slopes) are in
test_sensors_stats.py (marked slow).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sensor_states import rot_y, state

from sim.models import measurements as H
from sim.models import quaternion as Q
from sim.models.constants import AU_M, DAY_S, GM_SUN_M3_S2
from sim.seeding import RunSeeds
from sim.sensors import (
    GENERIC_INPUTS,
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
    TelemetryConfig,
    TelemetrySensor,
    WheelTachConfig,
    WheelTachometer,
    cluster_sizes,
    loglog_slope,
    overlapping_adev,
    sensor_names,
)
from sim.sensors.base import qexp, qmul, qnormalize, qrotate_matrix


def rng(name: str = "x", seed: int = 7) -> np.random.Generator:
    return RunSeeds(seed).generator(name)


def quiet(sensor):
    """The sensor with its noise switched off (noise_scale = 0)."""
    sensor.inputs.set("noise_scale", 0.0)
    return sensor


unit_vectors = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: 0.1 < np.linalg.norm(v))
rotvecs = st.tuples(*[st.floats(-3.0, 3.0)] * 3)


# --- one quaternion convention: the sensors use sim.models.quaternion itself ------------------


def test_sensors_use_the_one_quaternion_module():
    """No second copy of the quaternion arithmetic in the sensors (DESIGN.md: one convention,
    one module): the names they use are sim.models.quaternion's functions."""
    assert (qmul, qexp, qnormalize, qrotate_matrix) == (
        Q.multiply,
        Q.from_rotvec,
        Q.normalize,
        Q.to_matrix,
    )


# --- truth with the noise off equals the h(x) of sim.models.measurements (cross-checks) ----


@settings(max_examples=50, deadline=None)
@given(rotvecs)
def test_star_tracker_noise_free_is_h_of_x(phi):
    st_ = quiet(StarTracker("st", StarTrackerConfig(), rng()))
    s = state(q_i_b=Q.from_rotvec(np.array(phi)))
    m = st_.sample(s, 0.0)
    want = H.star_tracker_quat(s.q_i_b, np.array(StarTrackerConfig().q_b_st))
    assert Q.angle_between(m.value, want) < 1e-12
    assert m.value[3] >= 0.0 and abs(np.linalg.norm(m.value) - 1.0) < 1e-12
    assert m.cov.shape == (3, 3)


def test_star_tracker_default_boresight_is_body_minus_y():
    # Mount (sin45, 0, 0, cos45) is +90 deg about x: R_x(a) z = (0, -sin a, cos a) = (0, -1, 0).
    st_ = StarTracker("st", StarTrackerConfig(), rng())
    np.testing.assert_allclose(st_.boresight_b, [0.0, -1.0, 0.0], atol=1e-15)


def test_gyro_noise_free_is_h_of_x():
    cfg = GyroConfig(initial_bias_sigma_rad_s=0.0, initial_bias_rad_s=(1e-5, -2e-5, 3e-5))
    g = quiet(Gyro("gyro", cfg, rng()))
    w = np.array([0.01, -0.02, 0.03])
    m = g.sample(state(omega_b=w), 0.0)
    np.testing.assert_allclose(
        m.value, H.gyro_rate(w, np.array(cfg.initial_bias_rad_s)), atol=1e-18
    )


@settings(max_examples=50, deadline=None)
@given(unit_vectors)
def test_sun_sensors_noise_free_are_h_of_x(u):
    u = np.array(u) / np.linalg.norm(u)
    cfg = SunSensorsConfig()
    faces = SensorSuite(SensorsConfig(), RunSeeds(1), grouped=False).components
    names = [f"sun_sensor_{f}" for f in ("px", "mx", "py", "my", "pz", "mz")]
    normals = np.array([faces[n].normal_b for n in names])
    got = [quiet(faces[n]).sample(state(u_sun_b=u), 0.0).value[0] for n in names]
    want = H.sun_sensors_cosine(u, normals, math.radians(cfg.fov_half_angle_deg))
    np.testing.assert_allclose(got, want, atol=1e-15)


def test_wheel_tach_noise_free_is_h_of_x():
    w = np.array([100.0, -200.0, 300.0, -400.0])
    tachs = [quiet(WheelTachometer(f"t{k}", k, WheelTachConfig(), rng())) for k in range(4)]
    got = [t.sample(state(wheel_speeds_rad_s=w), 0.0).value[0] for t in tachs]
    np.testing.assert_allclose(got, H.wheel_speed(w), atol=1e-12)


def test_telemetry_reads_its_truth_field():
    s = state(bus_voltage_v=28.3, battery_temperature_k=np.array([290.0, 295.0]))
    bus = quiet(TelemetrySensor("bus_voltage", "bus_voltage", SensorsConfig().bus_voltage, rng()))
    t2 = quiet(
        TelemetrySensor(
            "battery_temperature_2",
            "battery_temperature",
            SensorsConfig().battery_temperature,
            rng(),
            index=1,
        )
    )
    assert bus.sample(s, 0.0).value[0] == 28.3
    assert t2.sample(s, 0.0).value[0] == 295.0
    assert t2.kind == "sensor:battery_temperature"


def test_nav_camera_noise_free_is_h_of_x():
    q_b_cam = tuple(Q.from_rotvec(np.array([0.1, -0.05, 0.0])))
    cam = quiet(NavCamera("nav_camera", NavCameraConfig(q_b_cam=q_b_cam), rng()))
    s = state()
    m = cam.sample(s, 0.0)
    want = H.line_of_sight_b(s.r_sc_sun_i, s.r_sb_sun_i, s.q_i_b, np.array(q_b_cam))
    np.testing.assert_allclose(m.value, want, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(m.cov) > 0.0)


def _two_body_exact(r0, v0, t0, t_back):
    """Dense two-body solution about the Sun over [t0 - t_back, t0] (scipy DOP853, tight tol)."""
    from scipy.integrate import solve_ivp

    def f(t, x):
        r = x[:3]
        return np.concatenate([x[3:], -GM_SUN_M3_S2 * r / np.linalg.norm(r) ** 3])

    sol = solve_ivp(
        f,
        (t0, t0 - t_back),
        np.concatenate([r0, v0]),
        method="DOP853",
        rtol=1e-13,
        atol=1e-9,
        dense_output=True,
    )
    return (lambda t: sol.sol(t)[:3]), (lambda t: sol.sol(t)[3:])


def test_radiometric_light_time_matches_exact_two_body_motion():
    # Cross-check of the Taylor back-propagation: the same light-time solution with the exact
    # two-body trajectories (numerical integration) agrees to well below the 1 m / 0.1 mm/s noise.
    s = state()
    t = 1000.0
    rad = quiet(Radiometric("radiometric", RadiometricConfig(), rng()))
    got = rad.truth(s, t)
    sc_r, sc_v = _two_body_exact(s.r_sc_sun_i, s.v_sc_sun_i, t, 3000.0)
    gs_r, gs_v = _two_body_exact(s.r_earth_sun_i, s.v_earth_sun_i, t, 3000.0)
    rho, rate, _, _ = H.two_way_range_and_rate(sc_r, sc_v, t, gs_r, gs_v)
    assert abs(got[0] - rho) < 1e-3
    assert abs(got[1] - rate) < 1e-7
    # And against the instantaneous geometry: they differ by about |v_rel| * tau (light time).
    inst = H.range_and_rate(s.r_sc_sun_i, s.v_sc_sun_i, s.r_earth_sun_i, s.v_earth_sun_i)
    tau = inst[0] / 299_792_458.0
    vrel = np.linalg.norm(s.v_sc_sun_i - s.v_earth_sun_i)
    assert 0.0 < abs(got[0] - inst[0]) < 2.0 * vrel * tau
    none = Radiometric("r", RadiometricConfig(light_time="none"), rng())
    np.testing.assert_allclose(none.truth(s, t), inst, rtol=0, atol=1e-9)


def test_radiometric_reference_receding_spacecraft():
    # Hand calculation (Newtonian): the spacecraft recedes along +x at u = 10 km/s from a
    # stationary Earth, D = 1.5e11 m away at the reception time. Leg rates (Moyer 2000, ch. 13)
    # d rho/d t_R = n.(v_R - v_T) / (1 - n.v_T / c), n from transmitter to receiver:
    #   downlink (spacecraft -> Earth): n = -x, n.(v_R - v_T) = u, n.v_T = -u: u / (1 + e),
    #   uplink (Earth -> spacecraft):   n = +x, rate u,
    # with e = u/c, chained by d t_bounce / d t_rx = 1 - rate_dn / c:
    #   rate = (u (1 - e/(1 + e)) + u/(1 + e)) / 2 = u (1 - e + e^2) + O(u e^3) (~4e-10 m/s).
    # Solar gravity is made negligible by putting both 1e4 au from the Sun (a ~ 6e-11 m/s^2).
    far = 1e4 * AU_M
    s = state(
        r_earth_sun_i=np.array([far, 0.0, 0.0]),
        v_earth_sun_i=np.zeros(3),
        r_sc_sun_i=np.array([far + 1.5e11, 0.0, 0.0]),
        v_sc_sun_i=np.array([1e4, 0, 0]),
    )
    c = 299_792_458.0
    rad = Radiometric("radiometric", RadiometricConfig(), rng())
    rho, rate = rad.truth(s, 0.0)
    u = 1e4
    e = u / c
    assert abs(rate - u * (1.0 - e + e * e)) < 1e-8
    # Range: the bounce happened tau_dn = 1.5e11 / (c + u) earlier, at 1.5e11 - u tau_dn from
    # the Earth: rho_dn = 1.5e11 c/(c + u); the uplink left tau_up = rho_up/c before the bounce,
    # rho_up = rho_dn (Earth still). So rho = 1.5e11 c / (c + u), 5e6 m less than D. Tolerance:
    # positions 1.5e15 m from the Sun are stored to a float spacing of 0.25 m.
    assert abs(rho - 1.5e11 * c / (c + u)) < 0.5


# --- gating ---------------------------------------------------------------------------------


def test_star_tracker_blinded_in_exclusion_cone_and_by_loss_of_track():
    cfg = StarTrackerConfig(q_b_st=(0.0, 0.0, 0.0, 1.0), exclusion_half_angle_deg=45.0)
    st_ = StarTracker("st", cfg, rng())
    assert st_.sample(state(u_sun_b=rot_y(0.0)), 0.0).valid is False
    assert st_.sample(state(u_sun_b=rot_y(44.9)), 0.1).valid is False
    assert st_.sample(state(u_sun_b=rot_y(45.1)), 0.2).valid is True
    assert st_.sample(state(u_sun_b=rot_y(180.0)), 0.3).valid is True
    st_.inputs.set("loss_of_track", True)
    assert st_.sample(state(u_sun_b=rot_y(180.0)), 0.4).valid is False


def test_star_tracker_misalignment_rotates_the_report_and_the_cone():
    cfg = StarTrackerConfig(q_b_st=(0.0, 0.0, 0.0, 1.0), exclusion_half_angle_deg=10.0)
    st_ = quiet(StarTracker("st", cfg, rng()))
    mis = np.array([0.0, math.radians(20.0), 0.0])  # boresight tilted 20 deg towards +x
    st_.inputs.set("misalignment_rotvec", mis)
    s = state(u_sun_b=rot_y(20.0))
    m = st_.sample(s, 0.0)
    np.testing.assert_allclose(Q.error_rotvec(s.q_i_b, m.value), mis, atol=1e-12)
    assert m.valid is False  # the Sun is on the actual boresight now
    st_.inputs.reset("misalignment_rotvec")
    assert st_.sample(s, 0.1).valid is True


def test_sun_sensor_fov_and_eclipse_gating():
    ss = SunSensor("sun_sensor_pz", (0.0, 0.0, 1.0), SunSensorsConfig(), rng())
    assert ss.sample(state(u_sun_b=rot_y(61.0)), 0.0).value[0] == 0.0  # outside: dark, no noise
    inside = ss.sample(state(u_sun_b=rot_y(59.0)), 1.0).value[0]
    assert abs(inside - math.cos(math.radians(59.0))) < 6 * SunSensorsConfig().sigma_output
    assert ss.sample(state(u_sun_b=rot_y(0.0), irradiance_w_m2=0.0), 2.0).value[0] == 0.0
    # saturation to [0, 1]
    ss.inputs.set("bias", 0.5)
    assert ss.sample(state(u_sun_b=rot_y(0.0)), 3.0).value[0] == 1.0


def test_nav_camera_fov_and_sun_gating():
    cam = NavCamera("nav_camera", NavCameraConfig(fov_half_angle_deg=10.0), rng())
    s = state()
    assert cam.sample(s, 0.0) is not None  # body on the boresight (+z), Sun behind
    off = s.r_sc_sun_i + 3e5 * rot_y(11.0)
    assert cam.sample(state(r_sb_sun_i=off), 60.0) is None
    assert cam.sample(state(r_sb_sun_i=s.r_sc_sun_i + 3e5 * rot_y(9.0)), 120.0) is not None
    assert cam.sample(state(u_sun_b=rot_y(9.0)), 180.0) is None  # Sun in the FOV
    assert cam.sample(state(u_sun_b=rot_y(11.0)), 240.0) is not None


def test_pass_schedule_reference_times():
    # J2000.0 (t = 0) is 12:00 TDB, so TDB midnight is t = -43200 s. One 8 h pass from 0 h.
    cfg = RadiometricConfig(pass_start_hour_tdb=0.0, pass_duration_h=8.0)
    assert not cfg.in_pass(0.0)
    assert cfg.in_pass(-43200.0)
    assert cfg.in_pass(-43200.0 + 7.99 * 3600.0)
    assert not cfg.in_pass(-43200.0 + 8.01 * 3600.0)
    assert cfg.in_pass(-43200.0 + 3 * DAY_S + 3600.0)
    late = RadiometricConfig(pass_start_hour_tdb=20.0, pass_duration_h=8.0)  # wraps midnight
    assert late.in_pass(-43200.0 + 2.0 * 3600.0) and not late.in_pass(-43200.0 + 5.0 * 3600.0)


def test_radiometric_reports_only_during_passes():
    rad = Radiometric("radiometric", RadiometricConfig(), rng())
    times = -43200.0 + 60.0 * np.arange(1440)  # one day from TDB midnight, every minute
    got = [rad.sample(state(), t) is not None for t in times]
    assert sum(got) == 480  # 8 h of minutes
    assert all(got[:480]) and not any(got[480:])


def test_downlink_cn0_gating_and_lock():
    cfg = DownlinkCn0Config()
    d = DownlinkCn0("downlink_cn0", cfg, rng())
    assert d.sample(state(transmitting=False), 0.0) is None
    m = d.sample(
        state(transmitting=True, link_cn0_dbhz=50.0, link_rate_bps=1e5, link_fer=0.0), 10.0
    )
    assert m.valid and abs(m.value[0] - 50.0) < 6 * 0.3 and m.value[1] == 0.0
    m = d.sample(state(transmitting=True, link_cn0_dbhz=5.0, link_rate_bps=1e5, link_fer=0.5), 20.0)
    assert not m.valid
    m = d.sample(state(transmitting=True, link_cn0_dbhz=-np.inf, link_rate_bps=0.0), 30.0)
    assert not m.valid and m.value[1] == 1.0 and np.isfinite(m.value).all()


# --- the generic fault inputs, each on a sensor directly -----------------------------------


def telemetry(seed: int = 3) -> TelemetrySensor:
    return TelemetrySensor(
        "bus_voltage", "bus_voltage", TelemetryConfig(0.1, 0.0, 100.0), rng("bus_voltage", seed)
    )


def stream(sensor, n: int, s=None, t0: float = 0.0) -> list:
    s = state(bus_voltage_v=28.0) if s is None else s
    return [sensor.sample(s, t0 + k * sensor.period_s) for k in range(n)]


def values(ms) -> np.ndarray:
    return np.array([m.value for m in ms if m is not None])


def test_every_sensor_declares_the_generic_inputs_and_its_kind():
    suite = SensorSuite(SensorsConfig(star_tracker_2=StarTrackerConfig()), RunSeeds(1))
    for name, s in suite.components.items():
        assert set(GENERIC_INPUTS) <= set(s.inputs.names), name
        assert s.kind.startswith("sensor:") and s.name == name
    assert {"misalignment_rotvec", "loss_of_track"} <= set(
        suite.components["star_tracker_2"].inputs.names
    )
    assert "failed_axis" in suite.components["gyro"].inputs.names
    with pytest.raises(KeyError, match="bus_voltage"):
        suite.components["bus_voltage"].inputs.set("no_such_input", 1.0)


def test_noise_scale_multiplies_the_noise_draws_exactly():
    base = values(stream(telemetry(), 50)) - 28.0
    s2 = telemetry()
    s2.inputs.set("noise_scale", 2.0)
    np.testing.assert_allclose(values(stream(s2, 50)) - 28.0, 2.0 * base, atol=1e-12)
    s0 = telemetry()
    s0.inputs.set("noise_scale", 0.0)
    assert np.all(values(stream(s0, 10)) == 28.0)


def test_bias_shifts_and_scale_factor_multiplies():
    base = values(stream(telemetry(), 30))
    b = telemetry()
    b.inputs.set("bias", 1.5)
    np.testing.assert_allclose(values(stream(b, 30)), base + 1.5, atol=1e-12)
    f = telemetry()
    f.inputs.set("scale_factor", 1.1)
    np.testing.assert_allclose(values(stream(f, 30)), base + 0.1 * 28.0, atol=1e-12)


def test_vector_bias_on_the_gyro_and_star_tracker():
    cfg = GyroConfig(initial_bias_sigma_rad_s=0.0, sigma_u_rad_s1p5=0.0)
    g0, g1 = Gyro("gyro", cfg, rng("gyro")), Gyro("gyro", cfg, rng("gyro"))
    g1.inputs.set("bias", np.array([1e-3, 0.0, -2e-3]))
    s = state(omega_b=np.array([0.1, 0.2, 0.3]))
    np.testing.assert_allclose(
        values(stream(g1, 5, s)) - values(stream(g0, 5, s)), [[1e-3, 0.0, -2e-3]] * 5, atol=1e-15
    )
    st_ = quiet(StarTracker("st", StarTrackerConfig(), rng()))
    st_.inputs.set("bias", np.array([0.0, 0.0, 1e-3]))
    q = st_.sample(s, 0.0).value
    np.testing.assert_allclose(
        Q.error_rotvec(H.star_tracker_quat(s.q_i_b, np.array(StarTrackerConfig().q_b_st)), q),
        [0.0, 0.0, 1e-3],
        atol=1e-12,
    )


def test_drift_starts_at_drift_start():
    base = values(stream(telemetry(), 20))
    d = telemetry()
    d.inputs.set("drift_rate", 0.01)  # V/s
    d.inputs.set("drift_start_s", 10.0)
    got = values(stream(d, 20))  # t = 0, 1, ..., 19 s
    t = np.arange(20.0)
    np.testing.assert_allclose(got[:, 0], base[:, 0] + 0.01 * np.maximum(t - 10.0, 0.0), atol=1e-12)


def test_stuck_holds_the_last_value_forever_then_releases():
    s = telemetry()
    before = stream(s, 5)
    s.inputs.set("stuck", True)
    held = stream(s, 20, state(bus_voltage_v=20.0), t0=5.0)
    assert all(m.value[0] == before[-1].value[0] for m in held)
    s.inputs.set("stuck", False)
    after = values(stream(s, 5, state(bus_voltage_v=20.0), t0=25.0))
    assert np.all(np.abs(after - 20.0) < 1.0)


def test_stuck_star_tracker_holds_its_quaternion():
    st_ = StarTracker("st", StarTrackerConfig(), rng())
    first = st_.sample(state(), 0.0).value
    st_.inputs.set("stuck", True)
    later = st_.sample(state(q_i_b=Q.from_rotvec(np.array([0.3, 0.0, 0.0]))), 0.1).value
    np.testing.assert_array_equal(first, later)


def test_dropout_removes_samples_at_the_set_rate():
    n, p = 4000, 0.3
    s = telemetry()
    s.inputs.set("dropout_prob", p)
    k = sum(m is None for m in stream(s, n))
    sd = math.sqrt(n * p * (1 - p))
    assert abs(k - n * p) < 3.29 * sd  # two-sided 99.9 % binomial (normal approx.)
    s.inputs.set("dropout_prob", 1.0)
    assert all(m is None for m in stream(s, 10, t0=1e5))


def test_spikes_add_the_magnitude_with_random_sign():
    base = values(stream(telemetry(), 200))
    s = telemetry()
    s.inputs.set("spike_prob", 1.0)
    s.inputs.set("spike_magnitude", 5.0)
    d = values(stream(s, 200)) - base
    np.testing.assert_allclose(np.abs(d), 5.0, atol=1e-12)
    assert 60 < np.sum(d > 0) < 140  # both signs, about half each


def test_a_fault_does_not_shift_the_noise_of_later_samples():
    base = values(stream(telemetry(), 100))
    s = telemetry()
    out = []
    for k in range(100):
        if k == 20:
            s.inputs.set("dropout_prob", 0.5)
            s.inputs.set("spike_prob", 0.5)
            s.inputs.set("spike_magnitude", 1.0)
        if k == 50:
            s.inputs.reset()
        out.append(s.sample(state(bus_voltage_v=28.0), float(k)))
    np.testing.assert_array_equal(values(out[50:]), base[50:])
    np.testing.assert_array_equal(values(out[:20]), base[:20])


def test_gyro_failed_axis_reads_bias_and_noise_only():
    cfg = GyroConfig(initial_bias_sigma_rad_s=0.0, initial_bias_rad_s=(1e-4, 2e-4, 3e-4))
    g = quiet(Gyro("gyro", cfg, rng()))
    g.inputs.set("failed_axis", 1)
    m = g.sample(state(omega_b=np.array([0.1, 0.2, 0.3])), 0.0)
    np.testing.assert_allclose(m.value, [0.1 + 1e-4, 2e-4, 0.3 + 3e-4], atol=1e-15)
    g.inputs.set("failed_axis", 3)
    with pytest.raises(ValueError, match="failed_axis"):
        g.sample(state(), 0.1)


def test_gyro_saturation_and_quantisation():
    cfg = GyroConfig(max_rate_rad_s=1.0, lsb_rad_s=1e-3, initial_bias_sigma_rad_s=0.0)
    g = Gyro("gyro", cfg, rng())
    v = g.sample(state(omega_b=np.array([5.0, -5.0, 0.01234])), 0.0).value
    assert v[0] == 1.0 and v[1] == -1.0
    np.testing.assert_allclose(v[2] / 1e-3, np.round(v[2] / 1e-3), atol=1e-9)


def test_tach_saturates_at_max_speed():
    t = WheelTachometer("wheel_tach_1", 0, WheelTachConfig(max_speed_rpm=6500.0), rng())
    v = t.sample(state(wheel_speeds_rad_s=np.array([1e4, 0, 0, 0])), 0.0).value[0]
    assert v == pytest.approx(6500.0 * 2 * math.pi / 60.0)


def test_gyro_bias_walks_over_gaps():
    # After a gap of g periods the bias increment has variance g * sigma_u^2 dt: with
    # noise_scale 0 nothing moves; the gap is read from the sample times.
    cfg = GyroConfig(sigma_u_rad_s1p5=1e-4, initial_bias_sigma_rad_s=0.0)
    g1, g2 = Gyro("gyro", cfg, rng("g")), Gyro("gyro", cfg, rng("g"))
    g1.sample(state(), 0.0)
    g2.sample(state(), 0.0)
    b0 = g1.bias_rad_s
    np.testing.assert_array_equal(b0, g2.bias_rad_s)
    g1.sample(state(), 0.1)
    g2.sample(state(), 0.4)  # gap of 4 periods: same normals, increment scaled by sqrt(4)
    np.testing.assert_allclose(g2.bias_rad_s - b0, 2.0 * (g1.bias_rad_s - b0), rtol=1e-9)


# --- reproducibility ------------------------------------------------------------------------


def run_suite(config: SensorsConfig, seed: int, n: int = 30) -> dict[str, list]:
    suite = SensorSuite(config, RunSeeds(seed))
    s = state(
        transmitting=True,
        link_cn0_dbhz=40.0,
        link_rate_bps=1e5,
        link_fer=0.1,
        wheel_speeds_rad_s=np.arange(6.0),
    )
    out: dict[str, list] = {}
    t0 = -43200.0  # TDB midnight: in a pass
    for k in range(n):
        for m in suite.sample(s, t0 + 10.0 * k):
            out.setdefault(m.sensor_id, []).append(m.value.copy())
    return out


def test_same_seed_same_streams_different_seed_different():
    a = run_suite(SensorsConfig(), 11)
    b = run_suite(SensorsConfig(), 11)
    c = run_suite(SensorsConfig(), 12)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(np.array(a[k]), np.array(b[k]))
    assert not np.array_equal(np.array(a["gyro"]), np.array(c["gyro"]))


def test_adding_a_sensor_changes_no_other_sensors_noise():
    a = run_suite(SensorsConfig(), 11)
    b = run_suite(SensorsConfig(star_tracker_2=StarTrackerConfig(), wheel_count=6), 11)
    assert "star_tracker_2" in b and "star_tracker_2" not in a and "wheel_tach_6" in b
    for k in a:
        np.testing.assert_array_equal(np.array(a[k]), np.array(b[k]), err_msg=k)


# --- the suite ------------------------------------------------------------------------------


def test_suite_names_follow_the_contract():
    names = sensor_names(SensorsConfig())
    assert names[:2] == ["star_tracker_1", "gyro"]
    for n in (
        "sun_sensor_px",
        "sun_sensor_mz",
        "array_current_wing_1",
        "array_voltage_body_mz",
        "bus_voltage",
        "battery_current_1",
        "battery_voltage_2",
        "battery_temperature_2",
        "wheel_tach_4",
        "data_stored",
        "radiometric",
        "nav_camera",
        "downlink_cn0",
    ):
        assert n in names
    assert len(names) == len(set(names)) == 33


def test_suite_schedule_and_latency():
    cfg = SensorsConfig()
    suite = SensorSuite(cfg, RunSeeds(1), attitude_dt_s=0.1)
    t0 = -43200.0
    s = state(transmitting=True, link_cn0_dbhz=40.0, link_rate_bps=1e5)
    counts: dict[str, int] = {}
    for k in range(601):  # 60 s
        for m in suite.sample(s, t0 + 0.1 * k):
            counts[m.sensor_id] = counts.get(m.sensor_id, 0) + 1
            assert m.t_avail_s == m.t_s + suite.components[m.sensor_id].latency_s
    assert counts["gyro"] == 601 and counts["star_tracker_1"] == 601
    assert counts["sun_sensor_mz"] == 61 and counts["bus_voltage"] == 61
    assert counts["downlink_cn0"] == 7 and counts["radiometric"] == 2 and counts["nav_camera"] == 2
    assert suite.sample(s, t0 + 60.0) == []  # same tick again: nothing twice
    with pytest.raises(ValueError, match="attitude grid"):
        suite.sample(s, t0 + 60.05)
    with pytest.raises(ValueError, match="earlier"):
        suite.sample(s, t0)


def test_suite_rejects_period_not_multiple_of_step():
    cfg = dataclasses.replace(SensorsConfig(), gyro=GyroConfig(period_s=0.15))
    with pytest.raises(ValueError, match=r"gyro\.period_s"):
        SensorSuite(cfg, RunSeeds(1), attitude_dt_s=0.1)


# --- config -----------------------------------------------------------------------------------


def test_config_defaults_come_from_reference_parameters():
    c = SensorsConfig()
    assert c.star_tracker_1.sigma_cross_rad == 2e-4 and c.star_tracker_1.period_s == 0.1
    assert c.gyro.sigma_v_rad_sqrt_s / math.sqrt(0.1) == pytest.approx(9.7e-5)
    assert c.sun_sensors.sigma_deg == 0.5 and c.sun_sensors.fov_half_angle_deg == 60.0
    assert c.wheel_tach.max_speed_rpm == 6500.0
    assert not c.star_tracker_2.enabled


def test_from_dict_builds_and_merges():
    c = SensorsConfig.from_dict(
        {
            "gyro": {"sigma_u_rad_s1p5": 1e-9, "initial_bias_rad_s": [0, 0, 1e-6]},
            "star_tracker_2": {"enabled": True},
            "bus_voltage": {"sigma": 0.05},
            "array_names": ["a", "b"],
            "wheel_count": 3,
        }
    )
    assert c.gyro.sigma_u_rad_s1p5 == 1e-9 and c.gyro.initial_bias_rad_s == (0.0, 0.0, 1e-6)
    assert (
        c.star_tracker_2.enabled
        and c.star_tracker_2.q_b_st == SensorsConfig().star_tracker_2.q_b_st
    )
    assert c.bus_voltage.sigma == 0.05 and c.bus_voltage.max_value == 40.0
    assert sensor_names(c).count("array_current_a") == 1 and "wheel_tach_4" not in sensor_names(c)
    assert SensorsConfig.from_dict({}) == SensorsConfig()


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"gyro": {"sigma_v_rad_sqrt_s": -1.0}}, r"sensors\.gyro\.sigma_v_rad_sqrt_s"),
        ({"gyro": {"period_s": "fast"}}, r"sensors\.gyro\.period_s"),
        ({"gyro": {"nope": 1}}, r"sensors\.gyro: unknown field"),
        ({"star_tracker_1": {"q_b_st": [0, 0, 0, 2]}}, r"sensors\.star_tracker_1\.q_b_st"),
        ({"radiometric": {"light_time": "one_way"}}, r"sensors\.radiometric\.light_time"),
        ({"radiometric": {"pass_duration_h": 25}}, r"sensors\.radiometric\.pass_duration_h"),
        ({"bus_voltage": {"min_value": 50.0}}, r"sensors\.bus_voltage\.max_value"),
        ({"sun_sensors": {"fov_half_angle_deg": 95}}, r"sensors\.sun_sensors\.fov_half_angle_deg"),
        ({"downlink_cn0": {"frame_bits": 1.5}}, r"sensors\.downlink_cn0\.frame_bits"),
        ({"array_names": ["a", "a"]}, r"sensors\.array_names"),
        ({"wheel_count": -1}, r"sensors\.wheel_count"),
        ({"nav_camera": 3}, r"sensors\.nav_camera: expected a table"),
        ({"star_tracker_1": {"enabled": 1}}, r"sensors\.star_tracker_1\.enabled"),
    ],
)
def test_from_dict_errors_name_the_dotted_field(table, match):
    with pytest.raises(ValueError, match=match):
        SensorsConfig.from_dict(table)


def test_bad_constructor_arguments_raise():
    with pytest.raises(ValueError, match="sensor_type"):
        TelemetrySensor("x", "array_power", SensorsConfig().bus_voltage, rng())
    with pytest.raises(ValueError, match="rng"):
        Gyro("gyro", GyroConfig(), np.random.RandomState(1))
    with pytest.raises(ValueError, match="seeds"):
        SensorSuite(SensorsConfig(), 1)
    with pytest.raises(ValueError, match="period_s"):
        GyroConfig(period_s=0.0)


# --- Allan deviation ------------------------------------------------------------------------


def test_adev_hand_calculation():
    # rate = [0, 0, 1, 1], dt = 1 s, m = 1: theta = [0, 0, 0, 1, 2]; second differences
    # theta[k+2] - 2 theta[k+1] + theta[k] = 0, 1, 0, so AVAR = 1 / (2 * 1^2 * (4 + 1 - 2)) = 1/6
    # (equivalently 1/(2 (N-1)) sum (w[k+1] - w[k])^2 = 1/6 for m = 1).
    tau, adev = overlapping_adev(np.array([0.0, 0.0, 1.0, 1.0]), 1.0, np.array([1]))
    assert tau[0] == 1.0 and adev[0] == pytest.approx(math.sqrt(1.0 / 6.0), rel=1e-14)
    # m = 2: one second difference theta[4] - 2 theta[2] + theta[0] = 2; AVAR = 4/(2*4*1) = 1/2.
    assert overlapping_adev(np.array([0.0, 0.0, 1.0, 1.0]), 1.0, np.array([2]))[1][0] == (
        pytest.approx(math.sqrt(0.5), rel=1e-14)
    )


@settings(max_examples=50, deadline=None)
@given(st.floats(0.1, 10.0), st.floats(-5.0, 5.0), st.integers(0, 1000))
def test_adev_scales_with_rate_and_ignores_offset(scale, offset, seed):
    w = np.random.default_rng(seed).standard_normal(200)
    m = np.array([1, 3, 10, 50])
    _, a = overlapping_adev(w, 0.1, m)
    _, b = overlapping_adev(scale * w + offset, 0.1, m)
    np.testing.assert_allclose(b, scale * a, rtol=1e-6)


def test_adev_columns_and_helpers():
    w = np.random.default_rng(0).standard_normal((500, 2))
    tau, a = overlapping_adev(w, 1.0)
    np.testing.assert_allclose(a[:, 1], overlapping_adev(w[:, 1], 1.0)[1])
    assert cluster_sizes(1000)[0] == 1 and cluster_sizes(1000)[-1] == 100
    assert loglog_slope(tau, 3.0 / np.sqrt(tau), 1.0, 50.0) == pytest.approx(-0.5)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.zeros(2), 1.0), "rate"),
        ((np.array([0.0, np.nan, 1.0]), 1.0), "rate"),
        ((np.zeros(10), 0.0), "dt_s"),
        ((np.zeros(10), 1.0, np.array([6])), "m"),
    ],
)
def test_adev_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        overlapping_adev(*args)
