"""The estimated knowledge source (awareness.onboard.estimation.knowledge): built from the design
alone, measurements routed to the right filters through the public seam, bad samples rejected
with a reason, decimation, commands booked, consistency in the closed loop, no path to the truth,
and the MEKF/EKF against their unscented twins.

Hand-made inputs: a spacecraft 300 km from the small body (the default scenario's approach,
sim/scenarios/default.toml), at rest in attitude, with noise-free measurements made by the same
sim.models functions the truth sensors call.
"""

from __future__ import annotations

import dataclasses
import math
import types
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import stats

from awareness.harness.columns import truth_columns
from awareness.harness.runner import build
from awareness.onboard.estimation.knowledge import EstimatedKnowledge, estimated_knowledge
from awareness.onboard.estimation.orbit import relative
from awareness.onboard.knowledge import InitialKnowledge, Knowledge, OnboardConfig
from sim.models import measurements as M
from sim.models import power as PW
from sim.models import quaternion as Q
from sim.models.constants import GM_SUN_M3_S2
from sim.models.interfaces import Command, Measurement
from sim.scenario import default_scenario, design_of, with_overrides
from sim.world import jd_to_s

SC = default_scenario()
DESIGN = design_of(SC)
T0 = jd_to_s(SC.run.epoch_jd_tdb)
NS = DESIGN.sensors  # the sensors as specified (datasheet figures)
Q0 = Q.from_rotvec(np.array([0.1, -0.2, 0.3]))  # an arbitrary attitude, held (zero rate)
SEED = 2
CLOSED_LOOP_S = 180.0
SAMPLE_TIMES_S = tuple(range(10, int(CLOSED_LOOP_S) + 1, 10))  # elapsed, where truth is compared
CONVERGED_S = 30.0  # the star tracker has pulled the 0.5 deg prior down to arcseconds by then


def _initial() -> InitialKnowledge:
    """The ground's uplink, by hand: 300 km from the design ephemeris' small body along the
    default scenario's direction, approaching at 0.5 m/s; the [estimation] sigmas."""
    r_sb, v_sb = DESIGN.ephemeris.small_body_state_i(T0)
    u = np.array([1.0, 0.2, 0.1]) / np.linalg.norm([1.0, 0.2, 0.1])
    e = SC.estimation
    return InitialKnowledge(
        t_s=T0,
        q_i_b=Q0,
        r_sc_sun_i=r_sb + 300e3 * u,
        v_sc_sun_i=v_sb - 0.5 * u,
        soc=np.array([0.9, 0.88]),
        wheel_speeds_rad_s=np.array([10.0, -10.0, 20.0, -20.0]),
        data_stored_bytes=2e8,
        mass_kg=DESIGN.wet_mass_kg,
        sep_propellant_kg=DESIGN.sep.propellant_kg,
        attitude_sigma_rad=math.radians(e.initial_attitude_sigma_deg),
        position_sigma_m=e.initial_position_sigma_m,
        velocity_sigma_m_s=e.initial_velocity_sigma_m_s,
        soc_sigma=e.initial_soc_sigma,
    )


INIT = _initial()


def _ek(scenario=SC, initial: InitialKnowledge = INIT) -> EstimatedKnowledge:
    return estimated_knowledge(DESIGN, OnboardConfig(T0, scenario.estimation), initial)


# --- hand-made, noise-free measurements of the spacecraft of INIT ----------------------------


def _sc_state(t: float) -> tuple[np.ndarray, np.ndarray]:
    """The spacecraft at ``t``: second-order Taylor step from INIT in the Sun's gravity (third
    order ~ (GM/r^3) |v| dt^3 / 6 < 1 mm over the 154 s light time; the small body's 5e-11 m/s^2
    at 300 km is below a micrometre)."""
    r, v = INIT.r_sc_sun_i, INIT.v_sc_sun_i
    a = -GM_SUN_M3_S2 * r / np.linalg.norm(r) ** 3
    dt = t - T0
    return r + v * dt + 0.5 * a * dt * dt, v + a * dt


def _gyro(t: float, value=None, valid: bool = True) -> Measurement:
    bias = np.array(NS.gyro.initial_bias_rad_s)  # at rest: the gyro reads its bias
    w = bias if value is None else value
    return Measurement(t, "gyro", w, np.eye(3) * 1e-8, valid=valid)


def _star(t: float, value=None, valid: bool = True, sid: str = "star_tracker_1") -> Measurement:
    st = NS.star_tracker_1
    q = M.star_tracker_quat(Q0, DESIGN.star_trackers[0].q_b_st) if value is None else value
    cov = np.diag([st.sigma_cross_rad**2, st.sigma_cross_rad**2, st.sigma_about_rad**2])
    return Measurement(t, sid, q, cov, valid=valid)


def _lit_face() -> str:
    """The sun sensor nearest the Sun (one of six face normals is within 54.7 deg of any
    direction, inside the 60 deg FOV)."""
    s_b = M.sun_vector_b(Q0, INIT.r_sc_sun_i)
    return max(
        DESIGN.sun_sensor_normals_b, key=lambda f: float(s_b @ DESIGN.sun_sensor_normals_b[f])
    )


def _sun(t: float, face: str, value=None) -> Measurement:
    s_b = M.sun_vector_b(Q0, _sc_state(t)[0])
    fov = math.radians(NS.sun_sensors.fov_half_angle_deg)
    y = M.sun_sensor_cosine(s_b, DESIGN.sun_sensor_normals_b[face], fov) if value is None else value
    return Measurement(t, f"sun_sensor_{face}", [y], [[NS.sun_sensors.sigma_output**2]])


def _radiometric(t: float, value=None, valid: bool = True) -> Measurement:
    """Two-way range and range-rate from the Earth's centre with light time (the model of
    sim.sensors.nav_sensors.Radiometric), received at ``t``."""
    eph = DESIGN.ephemeris
    if value is None:
        rho, rate, _, _ = M.two_way_range_and_rate(
            lambda s: _sc_state(s)[0],
            lambda s: _sc_state(s)[1],
            t,
            lambda s: eph.earth_state_i(s)[0],
            lambda s: eph.earth_state_i(s)[1],
        )
        value = [rho, rate]
    rc = NS.radiometric
    cov = np.diag([rc.sigma_range_m**2, rc.sigma_range_rate_m_s**2])
    return Measurement(t, "radiometric", value, cov, valid=valid)


def _camera(t: float) -> Measurement:
    """Unit line of sight to the small body, camera axes, with the camera's rank-2 covariance
    regularised along the line of sight (sim.sensors.nav_sensors.NavCamera._cov_of)."""
    r_sb = DESIGN.ephemeris.small_body_state_i(t)[0]
    u = M.line_of_sight_b(_sc_state(t)[0], r_sb, Q0, DESIGN.camera_q_b_cam)
    s2 = NS.nav_camera.sigma_rad**2
    uu = np.outer(u, u)
    return Measurement(t, "nav_camera", u, s2 * (np.eye(3) - uu) + 1e-6 * s2 * uu)


def _battery(t: float, k: int, current_a: float = 0.0, soc: float | None = None):
    """A current sample and the voltage at rest (OCV, no polarisation) of pack ``k``."""
    soc = INIT.soc[k - 1] if soc is None else soc
    v = PW.ocv_v(soc, DESIGN.battery) + DESIGN.battery.r_int_ohm * current_a
    return [
        Measurement(t, f"battery_current_{k}", [current_a], [[NS.battery_current.sigma**2]]),
        Measurement(t, f"battery_voltage_{k}", [v], [[NS.battery_voltage.sigma**2]]),
    ]


def _scalar(t: float, sid: str, value: float, valid: bool = True) -> Measurement:
    return Measurement(t, sid, [value], [[1.0]], valid=valid)


def _attitude_block(t_from: float, t_to: float, *, star: bool = True) -> list[Measurement]:
    """The 10 Hz gyro (and star tracker) samples of ``(t_from, t_to]``."""
    n = round((t_to - t_from) / 0.1)
    ts = [t_from + 0.1 * (j + 1) for j in range(n)]
    return [_gyro(t) for t in ts] + ([_star(t) for t in ts] if star else [])


def _assert_finite(k: Knowledge) -> None:
    for f in dataclasses.fields(k):
        v = getattr(k, f.name)
        if isinstance(v, np.ndarray | float | int) and not isinstance(v, bool):
            assert np.all(np.isfinite(v)), f"Knowledge.{f.name} = {v!r}"


def _assert_spd(P: np.ndarray, n: int) -> None:
    assert P.shape == (n, n)
    np.testing.assert_array_equal(P, P.T)
    assert np.all(np.linalg.eigvalsh(P) > 0.0)


def _by_sensor(k: Knowledge) -> dict[str, list]:
    out: dict[str, list] = {}
    for r in k.innovations:
        out.setdefault(r.sensor_id, []).append(r)
    return out


def _reasons(k: Knowledge) -> set[tuple[str, str]]:
    return {(r.sensor_id, r.reason) for r in k.innovations if not r.accepted}


# --- 1. built from the design only ----------------------------------------------------------


@pytest.mark.parametrize(
    ("filters", "names"),
    [
        ({}, ("AttitudeMEKF", "OrbitUKF")),
        ({"attitude_filter": "ukf", "orbit_filter": "ukf"}, ("AttitudeUKF", "OrbitUKF")),
    ],
)
def test_built_from_the_design_and_the_uplink_alone(filters, names):
    # The factory reads the scenario for [estimation] only: a stand-in with nothing else works.
    est = with_overrides(SC, estimation=filters).estimation if filters else SC.estimation
    ek = estimated_knowledge(DESIGN, OnboardConfig(T0, est), INIT)
    k0 = ek.update(T0, [], [])
    assert ek.label.startswith("estimated") and k0.source == ek.label
    assert all(n in ek.label for n in names)
    for k in (k0, ek.update(T0 + 1.0, [], [])):  # the prior, then one step of prediction
        _assert_finite(k)
        _assert_spd(k.P_attitude, 6)
        _assert_spd(k.P_orbit, 6)
        assert 0.0 < k.soc_sigma and k.innovations == ()
    # At t0 the covariances are the uplinked prior (awareness.harness.knowledge.uplinked_initial
    # figures) and the gyro's datasheet bias sigma (GyroConfig.initial_bias_sigma_rad_s).
    np.testing.assert_allclose(
        np.diag(k0.P_attitude),
        [INIT.attitude_sigma_rad**2] * 3 + [NS.gyro.initial_bias_sigma_rad_s**2] * 3,
        rtol=1e-12,
    )
    np.testing.assert_allclose(
        np.diag(k0.P_orbit),
        [INIT.position_sigma_m**2] * 3 + [INIT.velocity_sigma_m_s**2] * 3,
        rtol=1e-12,
    )
    np.testing.assert_allclose(k0.q_i_b, INIT.q_i_b, atol=1e-15)
    np.testing.assert_array_equal(k0.r_sc_sun_i, INIT.r_sc_sun_i)
    np.testing.assert_array_equal(k0.r_sb_sun_i, DESIGN.ephemeris.small_body_state_i(T0)[0])
    np.testing.assert_array_equal(k0.r_earth_sun_i, DESIGN.ephemeris.r_earth_sun_i(T0))
    np.testing.assert_array_equal(k0.wheel_speeds_rad_s, INIT.wheel_speeds_rad_s)
    assert k0.soc == pytest.approx(np.mean(INIT.soc), abs=1e-15)
    # Two independent packs: sigma of the mean = sigma / sqrt(2).
    assert k0.soc_sigma == pytest.approx(INIT.soc_sigma / math.sqrt(2.0), rel=1e-12)
    assert (k0.mass_kg, k0.sep_propellant_kg) == (INIT.mass_kg, INIT.sep_propellant_kg)
    assert k0.data_stored_bytes == INIT.data_stored_bytes
    k1 = ek.update(T0 + 2.0, [], [])
    # No measurement: the attitude uncertainty grows (angle random walk), the position moves on.
    assert np.trace(k1.P_attitude[:3, :3]) > np.trace(k0.P_attitude[:3, :3])
    np.testing.assert_allclose(k1.r_sc_sun_i, _sc_state(T0 + 2.0)[0], atol=1e-3)


def test_the_uplinked_arrays_are_copied():
    init = _initial()
    ek = _ek(initial=init)
    init.wheel_speeds_rad_s[:] = 99.0  # the caller's array changes after the build
    assert np.all(ek.update(T0 + 1.0, [], []).wheel_speeds_rad_s != 99.0)


# --- 2. routing through the public interface ------------------------------------------------


def _good_first_step(face: str) -> list[Measurement]:
    t = T0 + 1.0
    return [
        *_attitude_block(T0, t),
        *[_sun(t, f) for f in DESIGN.sun_sensor_normals_b],
        _radiometric(t),
        _camera(t),
        *_battery(t, 1),
        *_battery(t, 2),
        *[_scalar(t, f"wheel_tach_{j + 1}", 50.0 + j) for j in range(4)],
        _scalar(t, "data_stored", 2.5e8),
        _scalar(t, "array_current_wing_1", 1.5),  # not a filter's: ignored
        _star(t, sid="star_tracker_2"),  # disabled in the design: no mount
    ]


def test_measurements_are_routed_to_their_filters():
    ek = _ek()
    face = _lit_face()
    k = ek.update(T0 + 1.0, _good_first_step(face), [])
    _assert_finite(k)
    by = _by_sensor(k)
    est = {sid: {r.estimator for r in recs} for sid, recs in by.items()}
    assert est["star_tracker_1"] == {"attitude_mekf"}
    assert est[f"sun_sensor_{face}"] == {"attitude_mekf"}
    assert est["radiometric"] == est["nav_camera"] == {"orbit_ukf"}
    for name in ("battery_current_1", "battery_voltage_1", "battery_current_2"):
        assert est[name] == {"battery_soc"}
    # Read as they are, not filtered; the unknown telemetry goes nowhere.
    assert not {"wheel_tach_1", "data_stored", "array_current_wing_1", "gyro"} & set(by)
    np.testing.assert_array_equal(k.wheel_speeds_rad_s, [50.0, 51.0, 52.0, 53.0])
    assert k.data_stored_bytes == 2.5e8
    # Noise-free inputs are all accepted (one star-tracker sample: the 1 s decimation).
    for sid in ("radiometric", "nav_camera", "battery_voltage_1", f"sun_sensor_{face}"):
        assert [r.accepted for r in by[sid]] == [True], by[sid]
        assert by[sid][0].dof > 0 and by[sid][0].nis < 1e-3  # no error to see
    assert by["nav_camera"][0].dof == 2  # a unit vector: two degrees of freedom
    assert [r.accepted for r in by["star_tracker_1"]] == [True]
    assert by["star_tracker_1"][0].dof == 3
    assert by["battery_current_1"][0].accepted and by["battery_current_1"][0].dof == 0
    assert [r.reason for r in by["star_tracker_2"]] == ["unused"]
    dark = [f for f in DESIGN.sun_sensor_normals_b if _sun(T0 + 1.0, f).value[0] == 0.0]
    assert dark and all(by[f"sun_sensor_{f}"][0].reason == "unused" for f in dark)
    # The updates took effect: attitude from 0.5 deg to the tracker's arcseconds, position from
    # 1 km per axis to metres along the range and across the line of sight.
    assert math.sqrt(k.P_attitude[0, 0]) < 1e-3 < INIT.attitude_sigma_rad
    u_e = k.r_sc_sun_i - k.r_earth_sun_i
    u_e /= np.linalg.norm(u_e)
    assert math.sqrt(u_e @ k.P_orbit[:3, :3] @ u_e) < 10.0  # ranging: 1 m (RadiometricConfig)
    # The camera fixes r_sc - r_sb across its line of sight, to the attitude's error times the
    # 300 km (~1e-3 rad after one star-tracker fix): at least half the prior's 1.4 km (the
    # spacecraft's 1 km and the small body's 1 km per axis, sim/scenarios/default.toml).
    prior = math.hypot(INIT.position_sigma_m, DESIGN.small_body_sigma_m)
    rel_P = relative(ek.orbit.estimate)[1][:3, :3]
    assert np.sort(np.linalg.eigvalsh(rel_P))[1] < (0.5 * prior) ** 2
    assert set(ek.counts) >= {"star_tracker:ok", "sun_sensor:ok", "orbit:ok", "battery:ok"}


def test_bad_measurements_are_rejected_with_their_reason():
    ek = _ek()
    k1 = ek.update(T0 + 1.0, _good_first_step(_lit_face()), [])
    t = T0 + 2.0
    nan3 = np.array([np.nan, 0.0, 0.0])
    bad = [
        *_attitude_block(T0 + 1.0, t, star=False),
        _gyro(T0 + 1.55, value=nan3),  # not finite
        _gyro(T0 + 1.0),  # the same time as the last one used: duplicate
        _gyro(T0 + 0.5),  # before the filter's time: out of order
        _gyro(T0 + 1.65, valid=False),
        _star(T0 + 1.1, valid=False),  # invalid: does not use up the 1 s slot ...
        _star(T0 + 1.2, value=np.array([np.inf, 0.0, 0.0, 1.0])),  # ... so this one is due
        _radiometric(T0 + 1.0),  # the one of the first step again: duplicate
        _radiometric(T0 + 0.5),  # out of order
        _radiometric(T0 + 1.5, value=[np.nan, 0.0]),
        _radiometric(T0 + 1.6, valid=False),
        Measurement(math.nan, "nav_camera", [0.0, 0.0, 1.0], np.eye(3) * 1e-10),  # no time
        _scalar(T0 + 1.5, "battery_current_1", np.inf),
        _battery(T0 + 1.0, 1)[0],  # duplicate
        _scalar(T0 + 1.2, "battery_current_2", -0.5, valid=False),
        _scalar(T0 + 1.5, "wheel_tach_1", np.nan),  # ignored: the last good reading stays
        _scalar(T0 + 1.5, "data_stored", np.inf),
    ]
    k2 = ek.update(t, bad, [])
    _assert_finite(k2)
    _assert_spd(k2.P_attitude, 6)
    _assert_spd(k2.P_orbit, 6)
    expected = {
        ("gyro", "not_finite"),
        ("gyro", "duplicate"),
        ("gyro", "out_of_order"),
        ("gyro", "invalid"),
        ("star_tracker_1", "invalid"),
        ("star_tracker_1", "not_finite"),
        ("radiometric", "duplicate"),
        ("radiometric", "out_of_order"),
        ("radiometric", "not_finite"),
        ("radiometric", "invalid"),
        ("nav_camera", "not_finite"),
        ("battery_current_1", "not_finite"),
        ("battery_current_1", "duplicate"),
        ("battery_current_2", "invalid"),
    }
    assert _reasons(k2) == expected
    for r in k2.innovations:
        if not r.accepted:
            assert r.detail.startswith(r.sensor_id)
            assert math.isfinite(r.t_s) or r.sensor_id == "nav_camera"  # the one without a time
    # Every rejection is counted by sensor group and reason (the onboard summary's counts).
    for key in (
        "gyro:not_finite",
        "gyro:duplicate",
        "star_tracker:invalid",
        "star_tracker:not_finite",
        "orbit:out_of_order",
        "orbit:duplicate",
        "orbit:invalid",
        "orbit:not_finite",
        "battery:duplicate",
        "battery:invalid",
    ):
        assert ek.counts.get(key, 0) >= 1, key
    # Rejected samples leave a filter unchanged: the orbit (not committed yet) is where the
    # first step's updates left it; the good gyro samples still propagated the attitude.
    np.testing.assert_array_equal(k2.P_orbit, k1.P_orbit)
    assert np.trace(k2.P_attitude[:3, :3]) > np.trace(k1.P_attitude[:3, :3])
    np.testing.assert_array_equal(k2.wheel_speeds_rad_s, k1.wheel_speeds_rad_s)
    assert k2.data_stored_bytes == k1.data_stored_bytes
    np.testing.assert_allclose(Q.error_rotvec(k2.q_i_b, Q0), 0.0, atol=1e-7)  # at rest, noise-free


def test_a_bad_sample_does_not_use_up_the_decimation_slot():
    # The invalid and the non-finite samples go to the filter to be rejected with their reason;
    # the first good sample after them is still used (knowledge.py, EstimatedKnowledge._due).
    ek = _ek()
    ms = [
        _star(T0 + 0.1, value=np.array([np.nan, 0.0, 0.0, 1.0])),
        _star(T0 + 0.15, valid=False),
        *_attitude_block(T0 + 0.1, T0 + 1.0),  # 0.2 ... 1.0
    ]
    k = ek.update(T0 + 1.0, ms, [])
    recs = _by_sensor(k)["star_tracker_1"]
    assert [(r.reason, round(r.t_s - T0, 2)) for r in recs] == [
        ("not_finite", 0.1),
        ("invalid", 0.15),
        ("", 0.2),
    ]


# --- 3. decimation ----------------------------------------------------------------------------


@pytest.mark.parametrize(("period_s", "n_used"), [(1.0, 3), (0.5, 6), (2.5, 2), (0.0, 30)])
def test_star_trackers_are_used_at_most_every_update_period(period_s, n_used):
    # 10 Hz samples at t0 + 0.1 ... t0 + 3.0 over three 1 s control steps; the first due sample
    # of each period is used: 0.1, 1.1, 2.1 (1 s); 0.1, 0.6, ... (0.5 s); 0.1, 2.6 (2.5 s); all.
    ek = _ek(with_overrides(SC, estimation={"star_tracker_update_s": period_s}))
    used = []
    for j in range(3):
        k = ek.update(T0 + j + 1.0, _attitude_block(T0 + j, T0 + j + 1.0), [])
        recs = _by_sensor(k).get("star_tracker_1", [])
        assert all(r.accepted for r in recs)
        used += [r.t_s for r in recs]
    assert len(used) == n_used
    assert np.all(np.diff(used) >= period_s - 1e-6)
    assert ek.counts["star_tracker:ok"] == n_used


@pytest.mark.parametrize(("period_s", "n_used"), [(10.0, 3), (4.0, 7), (0.0, 25)])
def test_sun_sensors_are_used_at_most_every_update_period(period_s, n_used):
    ek = _ek(with_overrides(SC, estimation={"sun_sensor_update_s": period_s}))
    face = _lit_face()
    sid = f"sun_sensor_{face}"
    used, dark = [], 0
    for j in range(1, 26):  # 1 Hz, every sensor, t0 + 1 ... t0 + 25
        t = T0 + j
        k = ek.update(t, [_sun(t, f) for f in DESIGN.sun_sensor_normals_b], [])
        used += [r.t_s for r in _by_sensor(k).get(sid, []) if r.accepted]
        dark += sum(r.reason == "unused" for r in k.innovations)
    assert len(used) == n_used  # 1, 11, 21 (10 s); 1, 5, 9, ... 25 (4 s); every one
    assert np.all(np.diff(used) >= period_s - 1e-6)
    # The dark sensors are decimated alike (each sensor its own slot) and rejected "unused".
    n_dark = sum(_sun(T0 + 1.0, f).value[0] == 0.0 for f in DESIGN.sun_sensor_normals_b)
    assert dark == n_dark * n_used


# --- 4. commands ------------------------------------------------------------------------------


def _burn(throttle: float, stop_at: int, steps: int) -> list[Knowledge]:
    """1 s control steps from t0; the SEP command at t0 and its stop at ``t0 + stop_at``, each
    handed over at the next step as ``last_commands`` (as FlightSoftware.step does)."""
    ek = _ek()
    ks = [ek.update(T0, [], [])]
    for j in range(1, steps + 1):
        cmds = []
        if j == 1:
            cmds = [Command(T0, "sep", {"throttle": throttle, "gimbal_rad": (0.0, 0.0)})]
        elif j == stop_at + 1:
            cmds = [Command(T0 + stop_at, "sep", {"throttle": 0.0})]
        ks.append(ek.update(T0 + j, [], cmds))
    return ks


@pytest.mark.parametrize("throttle", [1.0, 0.5])
def test_sep_thrust_uses_propellant_at_the_design_rate(throttle):
    # Mass flow = throttle * F_max / v_e (design.sep: 0.039 N, Isp 1495 s, REFERENCE-PARAMETERS).
    rate = throttle * DESIGN.sep.max_thrust_n / DESIGN.sep.exhaust_speed_m_s
    ks = _burn(throttle, stop_at=11, steps=20)
    prop = np.array([k.sep_propellant_kg for k in ks])
    mass = np.array([k.mass_kg for k in ks])
    np.testing.assert_allclose(-np.diff(prop)[1:11], rate, rtol=1e-9)  # burning, 1 s per step
    np.testing.assert_allclose(mass - prop, INIT.mass_kg - INIT.sep_propellant_kg, rtol=1e-15)
    assert np.all(np.diff(prop)[13:] == 0.0)  # throttle 0: stopped
    # The whole burn (commanded at t0, stopped at t0 + 11 s) costs 11 s of propellant.
    assert prop[0] - prop[-1] == pytest.approx(11.0 * rate, rel=1e-9)


def test_propellant_is_booked_from_the_command_time():
    """The World burns from the command's time: so does the onboard bookkeeping."""
    rate = DESIGN.sep.max_thrust_n / DESIGN.sep.exhaust_speed_m_s
    ks = _burn(1.0, stop_at=11, steps=2)
    assert ks[0].sep_propellant_kg - ks[1].sep_propellant_kg == pytest.approx(rate, rel=1e-9)


@pytest.mark.parametrize("stop_at", [20, 25])
def test_the_orbit_sees_the_delta_v_of_the_burn(stop_at):
    burn = _burn(1.0, stop_at=stop_at, steps=45)
    coast = _burn(0.0, stop_at=stop_at, steps=45)
    dv = burn[-1].v_sc_sun_i - coast[-1].v_sc_sun_i
    axis_i = Q.rotate(INIT.q_i_b, DESIGN.sep.axis_b)
    a = DESIGN.sep.max_thrust_n / INIT.mass_kg
    # The World burns from the command at t0 to the stop at t0 + stop_at (runner: commands are
    # applied right after the step that issues them); 2 %: [estimation] thrust_error_fraction.
    assert float(dv @ axis_i) == pytest.approx(stop_at * a, rel=0.02)


def test_the_orbit_sees_the_thrust_along_the_estimated_axis():
    burn, coast = _burn(1.0, stop_at=20, steps=40), _burn(0.0, stop_at=20, steps=40)
    axis_i = Q.rotate(INIT.q_i_b, DESIGN.sep.axis_b)
    a = DESIGN.sep.max_thrust_n / INIT.mass_kg
    for j in (5, 15, 40):  # during the burn (extrapolated, then committed) and after it
        dv = burn[j].v_sc_sun_i - coast[j].v_sc_sun_i
        assert np.linalg.norm(dv - (dv @ axis_i) * axis_i) < 1e-6 * np.linalg.norm(dv)
        if j < 20:
            assert float(dv @ axis_i) == pytest.approx(j * a, rel=1e-3)  # burning since t0


# --- 5-7. in the closed loop ------------------------------------------------------------------


def _fly(scenario, seed: int = SEED):
    """A run on the estimated knowledge, with the belief and the truth at SAMPLE_TIMES_S."""
    run = build(scenario, seed=seed, knowledge="estimated")
    run.start(CLOSED_LOOP_S)
    dt = run.world.clock.dt_s
    rows = []
    for t in SAMPLE_TIMES_S:
        run.advance_to(round(t / dt))
        st = run.world.state
        rows.append(
            SimpleNamespace(
                t=float(t),
                k=run.onboard.fsw.last_knowledge,
                q=st.q_i_b.copy(),
                r=st.r_sc_sun_i.copy(),
                soc=float(np.mean(st.battery_soc)),
            )
        )
    return run, rows


@pytest.fixture(scope="module")
def flown():
    return _fly(SC)


def test_closed_loop_errors_within_five_sigma(flown):
    run, rows = flown
    assert run.onboard.fsw.last_knowledge.source.startswith("estimated")
    for row in rows:
        k = row.k
        _assert_finite(k)
        sig_att = np.sqrt(np.diag(k.P_attitude)[:3])
        e_att = Q.error_rotvec(k.q_i_b, row.q)  # q_true = q_hat (x) exp(e): P's error, body axes
        e_r = row.r - k.r_sc_sun_i
        sig_r = np.sqrt(np.diag(k.P_orbit)[:3])
        if row.t >= CONVERGED_S:
            assert np.all(np.abs(e_att) < 5.0 * sig_att), (row.t, e_att / sig_att)
            assert np.all(sig_att < 1e-3)  # converged: well below the 0.5 deg prior
        assert np.all(np.abs(e_r) < 5.0 * sig_r), (row.t, e_r / sig_r)
        assert abs(row.soc - k.soc) < 5.0 * k.soc_sigma, (row.t, row.soc, k.soc)


def test_closed_loop_star_tracker_nis_is_chi_square_3(flown):
    run, _ = flown
    log = run.onboard.innovation_log()
    st = (log["sensor_id"] == "star_tracker_1") & log["accepted"]
    nis = log["nis"][st]
    assert np.all(log["dof"][st] == 3)
    n = nis.size
    assert n == pytest.approx(CLOSED_LOOP_S, abs=2)  # one per star_tracker_update_s = 1 s
    # Mean NIS of a consistent filter: chi-square(3 n) / n (Bar-Shalom, Li & Kirubarajan 2001,
    # sec. 5.4.2); two-sided 99.9 % interval.
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], 3 * n) / n
    assert lo < nis.mean() < hi, nis.mean()
    assert not np.any(log["reason"][log["sensor_id"] == "star_tracker_1"] == "gated")


_FORBIDDEN = ("sim.world", "sim.state", "sim.sensors", "faults")
#: The design record's ``sensors`` (sim.models.design.SpacecraftDesign.sensors) is the sensors'
#: *specification* (datasheet noise, rates, mounts: frozen dataclasses of sim.sensors.config),
#: which DESIGN.md says the filters are tuned from. Live sensors (their noise state, biases,
#: generators) are in the other sim.sensors modules, which stay forbidden.
_ALLOWED = ("sim.sensors.config",)
_ATOMS = (str, bytes, int, float, complex, bool, type(None), np.generic, type, types.ModuleType)


def _reachable(root) -> list:
    """Every object reachable from ``root`` through attributes (``__dict__`` and slots),
    containers, bound methods and closures."""
    seen, stack, out = set(), [root], []
    while stack:
        o = stack.pop()
        if id(o) in seen:
            continue
        seen.add(id(o))
        out.append(o)
        if isinstance(o, _ATOMS):
            continue
        if isinstance(o, np.ndarray):
            if o.dtype == object:
                stack.extend(o.ravel().tolist())
            if isinstance(o.base, np.ndarray):
                stack.append(o.base)
        elif isinstance(o, dict):
            stack.extend(o.keys())
            stack.extend(o.values())
        elif isinstance(o, list | tuple | set | frozenset):
            stack.extend(o)
        elif isinstance(o, types.MethodType):
            stack.extend((o.__self__, o.__func__))
        elif isinstance(o, types.FunctionType):
            stack.extend(c.cell_contents for c in o.__closure__ or ())
            stack.extend(o.__defaults__ or ())
            stack.extend((o.__kwdefaults__ or {}).values())
        elif isinstance(o, types.BuiltinMethodType):
            stack.append(o.__self__)
        else:
            stack.extend(getattr(o, "__dict__", {}).values())
            for cls in type(o).__mro__:
                for s in cls.__dict__.get("__slots__", ()):
                    if hasattr(o, s):
                        stack.append(getattr(o, s))
    return out


def test_the_seam_holds_no_reference_to_the_truth(flown):
    run, _ = flown
    source = run.onboard.fsw.knowledge  # the estimators with the awareness around them
    ek = source.estimated
    assert isinstance(ek, EstimatedKnowledge)
    objs = _reachable(source)
    assert any(type(o).__name__ == "FusionGraph" for o in objs)
    classes = {type(o) for o in objs}
    # The walk does reach the filters and the design (it is not vacuous).
    assert {type(ek.attitude), type(ek.orbit), type(ek.battery), type(DESIGN)} <= classes
    bad = [
        c
        for c in classes
        if c.__module__.startswith(_FORBIDDEN) and not c.__module__.startswith(_ALLOWED)
    ]
    assert not bad, bad
    for c in classes:  # the specification records are frozen (no live state in them)
        if c.__module__.startswith(_ALLOWED):
            assert dataclasses.is_dataclass(c) and c.__dataclass_params__.frozen, c
    assert not any(isinstance(o, np.random.Generator | np.random.SeedSequence) for o in objs)
    world = run.world
    assert not any(o is world or o is world.state or o is run.sensors for o in objs)
    truth_arrays = [v for v in vars(world.state).values() if isinstance(v, np.ndarray)]
    assert truth_arrays
    arrays = [o for o in objs if isinstance(o, np.ndarray)]
    assert not any(np.shares_memory(a, b) for a in arrays for b in truth_arrays)


def test_the_checker_finds_a_planted_world_reference(flown):
    run, _ = flown
    world = run.world
    for planted in (
        SimpleNamespace(inner=[{"f": (lambda: world.t_s)}]),  # a closure over the World
        SimpleNamespace(inner=({"f": world.apply},)),  # a bound method of the World
        SimpleNamespace(f=lambda s=world.state: s),  # a default argument
    ):
        assert any(o is world or o is world.state for o in _reachable(planted))


def test_estimated_and_perfect_runs_share_the_truth(flown):
    run, _ = flown
    perfect = build(SC, seed=SEED, knowledge="perfect")
    perfect.start(10.0)
    a, b = run.recorder.table(), perfect.recorder.table()
    names = [n for c in truth_columns(run.world) for n in c.names()]
    state = [n for n in names if not n.startswith("cmd_")]  # commands follow the knowledge
    assert len(state) > 50
    for n in state:
        np.testing.assert_array_equal(a[n][:1], b[n][:1], err_msg=n)
    assert "q_i_b_est_x" in a and "q_i_b_est_x" not in b


def test_unscented_filters_agree_with_mekf_and_ekf(flown):
    _, rows = flown
    _, ukf = _fly(with_overrides(SC, estimation={"attitude_filter": "ukf", "orbit_filter": "ukf"}))
    assert "AttitudeUKF" in ukf[0].k.source and "OrbitUKF" in ukf[0].k.source
    for a, b in zip(rows, ukf, strict=True):
        if a.t > 120.0:  # compare early, before the two loops' commands drift apart
            break
        sig_att = np.sqrt(np.diag(a.k.P_attitude)[:3])
        sig_r = np.sqrt(np.diag(a.k.P_orbit)[:3])
        # Same seed, same measurements: the linearised and unscented updates of a near-linear
        # problem give the same estimate (observed ~1e-4 sigma) and the same covariance.
        assert np.all(np.abs(Q.error_rotvec(a.k.q_i_b, b.k.q_i_b)) < 0.01 * sig_att), a.t
        assert np.all(np.abs(a.k.r_sc_sun_i - b.k.r_sc_sun_i) < 0.01 * sig_r), a.t
        assert abs(a.k.soc - b.k.soc) < 0.01 * a.k.soc_sigma
        np.testing.assert_allclose(b.k.P_attitude.diagonal(), a.k.P_attitude.diagonal(), rtol=1e-3)
        np.testing.assert_allclose(b.k.P_orbit.diagonal(), a.k.P_orbit.diagonal(), rtol=1e-3)


def test_a_sensor_the_gate_keeps_refusing_is_reported_suspect():
    """A star-tracker bias of 0.01 rad (~34 sigma of its 3e-4 rad cross-boresight noise) is gated
    sample after sample: after [estimation] suspect_after_gated refusals in a row the knowledge
    says the sensor is suspect; the nominal twin says nothing."""
    from awareness.harness.runner import build
    from faults import faults_from_tables

    s = default_scenario()
    fault = {"target": "star_tracker_1", "kind": "bias", "onset": 60.0, "magnitude": 0.01}
    healths = []
    for faults in ((), faults_from_tables([fault])):
        run = build(s, faults, seed=3, knowledge="estimated", duration_s=120.0)
        run.start(120.0)
        run.advance_to(round(120.0 / s.steps.attitude_s))
        healths.append(dict(run.onboard.fsw.last_knowledge.health))
    assert healths[0] == {}
    assert healths[1] == {"star_tracker_1": "suspect"}


def test_malformed_housekeeping_readings_are_ignored_not_fatal():
    """A tachometer or memory reading of the wrong size, not numeric, or from a wheel that does
    not exist leaves the last good value and raises nothing."""
    ek = _ek()
    k1 = ek.update(T0 + 1.0, _good_first_step(_lit_face()), [])
    bad = [
        Measurement.trusted(T0 + 1.5, "wheel_tach_1", np.zeros(0), np.eye(1), T0 + 1.5, True),
        Measurement.trusted(T0 + 1.5, "wheel_tach_9", np.ones(1), np.eye(1), T0 + 1.5, True),
        Measurement.trusted(T0 + 1.5, "wheel_tach_x", np.ones(1), np.eye(1), T0 + 1.5, True),
        Measurement.trusted(T0 + 1.5, "data_stored", np.ones(2), np.eye(2), T0 + 1.5, True),
    ]
    k2 = ek.update(T0 + 2.0, bad, [])
    np.testing.assert_array_equal(k2.wheel_speeds_rad_s, k1.wheel_speeds_rad_s)
    assert k2.data_stored_bytes == k1.data_stored_bytes


@pytest.mark.parametrize("control_s", [1.0, 2.0])
def test_reading_blocks_by_their_columns_changes_no_decision(monkeypatch, control_s):
    """EstimatedKnowledge._gather (and _wanted) leave out the block rows no filter would use,
    and _gather reads the gyro rows as columns; with star
    tracker and sun sensor faults (invalid and non-finite samples, which must not use up a
    decimation slot; onsets and ends inside control steps, whose lone ticks come as single
    Measurements between the blocks) the record and every innovation equal those of reading
    every row, also when a control step holds more than one star tracker slot (control_s 2 s)."""
    from awareness.harness.runner import simulate
    from faults import faults_from_tables

    faults = faults_from_tables(
        [
            {"target": "star_tracker_1", "kind": "loss_of_track", "onset": 95.05, "duration": 30},
            {"target": "star_tracker_1", "kind": "dropout", "onset": 200, "magnitude": 0.5},
            {"target": "sun_sensor_px", "kind": "stuck", "onset": 150, "duration": 100},
            {"target": "sun_sensor_px", "kind": "bias", "onset": 2.05, "duration": 0.5,
             "magnitude": 1e-6},
        ]
    )  # fmt: skip
    s = with_overrides(  # (the estimators' reading paths: without the awareness's responses)
        default_scenario(), onboard={"control_s": control_s}, awareness={"enabled": False}
    )
    fast = simulate(s, faults, seed=8, duration_s=420.0)
    monkeypatch.setattr(EstimatedKnowledge, "_gather", lambda self, ms: None)
    monkeypatch.setattr(EstimatedKnowledge, "_wanted", lambda self, ms: list(ms))
    every = simulate(s, faults, seed=8, duration_s=420.0)
    for k in fast.table:
        np.testing.assert_array_equal(fast.table[k], every.table[k], err_msg=k)
    for k in fast.innovations:
        np.testing.assert_array_equal(fast.innovations[k], every.innovations[k], err_msg=k)
    assert fast.onboard_summary["innovation_counts"] == every.onboard_summary["innovation_counts"]
    assert fast.onboard_summary["innovation_counts"].get("star_tracker:invalid", 0) > 0
