"""The estimators' fast paths against the paths they stand for, bit for bit.

* EstimatedKnowledge._gather (the gyro rows of the reports read as columns, no Measurement a
  sample) against the reference path (:meth:`EstimatedKnowledge._wanted`, one Measurement a
  row, sorted with the gyro samples), on hand-made reports with invalid and non-finite gyro
  samples, lone gyro Measurements between the blocks, decimated sensors and housekeeping;
* Estimator._check on float64 arrays (no conversion) against its general path;
* _AttitudeFilter.peek_attitude against peek; core._writable against np.require.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from awareness.onboard.estimation.attitude import AttitudeMEKF, AttitudeUKF
from awareness.onboard.estimation.core import _writable
from awareness.onboard.estimation.knowledge import estimated_knowledge
from awareness.onboard.knowledge import InitialKnowledge
from sim.models import quaternion as Q
from sim.models.interfaces import Measurement, MeasurementBlock, Reports
from sim.scenario import default_scenario, design_of, with_overrides
from sim.world import jd_to_s

SC = default_scenario()
DESIGN = design_of(SC)
T0 = jd_to_s(SC.run.epoch_jd_tdb)
Q0 = Q.from_rotvec(np.array([0.1, -0.2, 0.3]))


def _initial() -> InitialKnowledge:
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


def _block(times, ids, values, covs, valid) -> MeasurementBlock:
    values = np.array(values, dtype=float)
    values.setflags(write=False)
    t = np.array(times, dtype=float)
    return MeasurementBlock(t, tuple(ids), values, tuple(covs), t.copy(), np.array(valid))


def _step_reports(k: int, rng) -> Reports:
    """Control step ``k`` (1 s): a star tracker block, a gyro block, the sun sensors, the
    housekeeping block; some steps with invalid or non-finite gyro samples, lone gyro
    samples, an invalid star tracker sample, a star tracker block out of order."""
    t1 = T0 + k
    ticks = t1 - 0.9 + 0.1 * np.arange(10)
    st = DESIGN.star_trackers[0]
    q_st = Q.multiply(Q0, st.q_b_st)
    st_valid = [not (k == 3 and i == 0) for i in range(10)]
    st_t = ticks[::-1] if k == 5 else ticks  # step 5: out of time order
    parts = [
        _block(st_t, [st.name] * 10, [q_st] * 10, [1e-10 * np.eye(3)] * 10, st_valid),
    ]
    w = 1e-5 * rng.normal(size=(10, 3))
    g_valid = np.ones(10, dtype=bool)
    g_t = ticks.copy()
    if k == 2:
        g_valid[[1, 4]] = False
    if k == 4:
        w[6, 1] = math.nan
    if k == 6:
        g_t[3] = math.nan
    if k == 7:
        g_t[[2, 3]] = g_t[[3, 2]]  # two gyro samples swapped: sorted by the update
    if k in (1, 8):  # a lone tick before the block (fault ticks come as Measurements)
        m = Measurement.trusted(
            float(t1 - 0.95), "gyro", 1e-5 * np.ones(3), np.zeros((3, 3)), t1 - 0.95, k != 8
        )
        parts.append(m)
    parts.append(_block(g_t, ["gyro"] * 10, w, [1e-8 * np.eye(3)] * 10, g_valid))
    faces = list(DESIGN.sun_sensor_normals_b)
    parts.append(
        _block([t1] * len(faces), [f"sun_sensor_{f}" for f in faces], [[0.5]] * len(faces),
               [np.array([[1e-4]])] * len(faces), [True] * len(faces))
    )  # fmt: skip
    hk = ["battery_current_1", "battery_current_2", "battery_voltage_1", "battery_voltage_2"]
    hk += ["wheel_tach_1", "wheel_tach_2", "bus_voltage"]
    vals = [[1.5], [-0.5], [8.2], [8.1], [10.0 + k], [-10.0], [28.0]]
    parts.append(_block([t1] * len(hk), hk, vals, [np.array([[1e-4]])] * len(hk), [True] * len(hk)))
    if k == 9:
        parts.append(
            Measurement.trusted(float(t1), "gyro", np.ones(3), np.zeros((3, 3)), t1, False)
        )
    return Reports(parts)


def _records(innovations) -> list[tuple]:
    return [
        (r.t_s, r.sensor_id, r.estimator, r.accepted, r.reason, r.detail, r.nu.tobytes(),
         r.S.tobytes(), r.nis, r.log_likelihood)
        for r in innovations
    ]  # fmt: skip


@pytest.mark.parametrize("attitude_filter", ["mekf", "ukf"])
def test_gathering_the_gyro_rows_as_columns_changes_nothing(attitude_filter):
    s = with_overrides(SC, estimation={"attitude_filter": attitude_filter})
    fast = estimated_knowledge(DESIGN, s, T0, _initial())
    ref = estimated_knowledge(DESIGN, s, T0, _initial())
    ref._gather = lambda measurements: None  # the reference path for every step
    taken = []
    gather = fast._gather

    def spy(measurements):
        out = gather(measurements)
        taken.append(out is not None)
        return out

    fast._gather = spy
    rng_a, rng_b = np.random.default_rng(4), np.random.default_rng(4)
    for k in range(1, 13):
        a = fast.update(T0 + k, _step_reports(k, rng_a), [])
        b = ref.update(T0 + k, _step_reports(k, rng_b), [])
        for f in ("q_i_b", "omega_b", "wheel_speeds_rad_s", "r_sc_sun_i", "v_sc_sun_i",
                  "gyro_bias_rad_s", "P_attitude", "P_orbit"):  # fmt: skip
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f"{k} {f}")
        assert (a.soc, a.soc_sigma, a.data_stored_bytes) == (
            b.soc,
            b.soc_sigma,
            b.data_stored_bytes,
        )
        assert _records(a.innovations) == _records(b.innovations), k
        assert a.health == b.health
    assert fast.counts == ref.counts
    # the column path took every step but the one out of order (step 5)
    assert taken == [k != 5 for k in range(1, 13)]
    c = fast.counts
    assert c["gyro:invalid"] == 4 and c["gyro:not_finite"] == 2 and c["star_tracker:invalid"] == 1
    assert c["star_tracker:ok"] == 12 and c["battery:ok"] > 0


def _filter(cls):
    return cls(
        T0, Q0, np.zeros(3), np.diag([1e-4] * 3 + [1e-8] * 3), 1e-6, 1e-9, 0.1,
        {st.name: st.q_b_st for st in DESIGN.star_trackers if st.enabled}, {},
    )  # fmt: skip


@pytest.mark.parametrize("cls", [AttitudeMEKF, AttitudeUKF])
def test_the_numbers_check_without_conversion_rejects_as_the_general_one(cls):
    """Estimator._check on a Measurement's float64 arrays and float time (the fast branch)
    gives the records of the general branch (a time that is not a float takes it)."""
    name = DESIGN.star_trackers[0].name
    q = Q.multiply(Q0, DESIGN.star_trackers[0].q_b_st)
    cases = [
        (1.0, q, np.eye(3) * 1e-10, True),
        (2.0, np.array([math.nan, 0, 0, 1.0]), np.eye(3), True),
        (3.0, q, np.full((3, 3), math.inf), True),
        (4.0, q, np.eye(3) * 1e-10, False),
        (4.0 + 1e-3, q, np.eye(3) * 1e-10, True),
        (4.0 + 1e-3, q, np.eye(3) * 1e-10, True),  # duplicate
        (0.5, q, np.eye(3) * 1e-10, True),  # out of order
        (math.inf, q, np.eye(3) * 1e-10, True),
    ]
    f_fast, f_gen = _filter(cls), _filter(cls)
    for dt, v, c, ok in cases:
        t = T0 + dt
        f_fast.update(Measurement.trusted(t, name, v, c, t, ok))
        f_gen.update(Measurement.trusted(np.float64(t), name, v, c, t, ok))  # general branch
    ra, rb = _records(f_fast.drain()), _records(f_gen.drain())
    assert ra == rb
    assert [r[4] for r in ra] == [
        "", "not_finite", "not_finite", "invalid", "", "duplicate", "out_of_order", "not_finite"
    ]  # fmt: skip


@pytest.mark.parametrize("cls", [AttitudeMEKF, AttitudeUKF])
def test_peek_attitude_is_peek(cls):
    f = _filter(cls)
    f.propagate_gyro_block(T0 + 0.1 * np.arange(1, 6), 1e-3 * np.ones((5, 3)))
    for t in (f.t_s, f.t_s + 0.05, f.t_s + 1.0):
        q, P = f.peek_attitude(t)
        est = f.peek(t)
        np.testing.assert_array_equal(q, est.x[:4])
        np.testing.assert_array_equal(P, est.P)
    with pytest.raises(ValueError, match="before"):
        f.peek_attitude(f.t_s - 1.0)


def test_writable_returns_the_array_np_require_would():
    a = np.zeros((3, 3))
    assert _writable(a) is a
    ro = np.zeros(3)
    ro.setflags(write=False)
    for x in (ro, np.zeros((3, 6))[:, ::2], [1.0, 2.0], np.zeros(3, dtype=np.float32)):
        w = _writable(x)
        assert w.flags.c_contiguous and w.flags.writeable and w.dtype == np.float64
        np.testing.assert_array_equal(w, np.require(np.asarray(x, dtype=float), None, ("C", "W")))
