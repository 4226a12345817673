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

# The same uplink and scenario as the knowledge source's own tests.
from test_estimated_knowledge import DESIGN, Q0, SC, T0, _initial

from awareness.onboard.estimation.attitude import AttitudeMEKF, AttitudeUKF
from awareness.onboard.estimation.core import _writable
from awareness.onboard.estimation.knowledge import estimated_knowledge
from awareness.onboard.knowledge import OnboardConfig
from sim.models import quaternion as Q
from sim.models.interfaces import Measurement, MeasurementBlock, Reports
from sim.scenario import with_overrides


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
    fast = estimated_knowledge(DESIGN, OnboardConfig(T0, s.estimation), _initial())
    ref = estimated_knowledge(DESIGN, OnboardConfig(T0, s.estimation), _initial())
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


# --- round 2: the star tracker's residual, the gyro's redo, the orbit snapshot, the runs ---


def _random_unit_quats(rng, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1)[:, None]


def test_star_residual_is_error_rotvec_of_the_products():
    from awareness.onboard.estimation.attitude import star_residual

    rng = np.random.default_rng(11)
    qs, mounts = _random_unit_quats(rng, 400), _random_unit_quats(rng, 400)
    for k in range(400):
        q_hat, q_b_st = qs[k], mounts[k]
        # a reading near the estimate (the tracker's case), one far away, one exactly on it
        near = Q.multiply(Q.multiply(q_hat, Q.from_rotvec(1e-4 * rng.normal(size=3))), q_b_st)
        for v in (near * (1.0 + 1e-4 * rng.normal()), qs[(k + 1) % 400], Q.multiply(q_hat, q_b_st)):
            norm = math.sqrt(float(v @ v))
            ref = Q.error_rotvec(q_hat, Q.multiply(v / norm, Q.conjugate(q_b_st)))
            np.testing.assert_array_equal(star_residual(q_hat, v, norm, q_b_st), ref)


def test_redo_rate_is_the_quaternion_chain():
    from awareness.onboard.estimation.attitude import _redo_rate

    rng = np.random.default_rng(12)
    for q in _random_unit_quats(rng, 300):
        b, w_old, w_new = (1e-3 * rng.normal(size=3) for _ in range(3))
        for tau in (0.05, 1e-7, 0.0):  # the exact branch, the series branch, no rotation
            ref = Q.normalize(
                Q.multiply(
                    Q.multiply(q, Q.from_rotvec((b - w_old) * tau)),
                    Q.from_rotvec((w_new - b) * tau),
                )
            )
            np.testing.assert_array_equal(_redo_rate(q, b, w_old, w_new, tau), ref)


def test_star_noise_cached_is_computed():
    from awareness.onboard.estimation.core import symmetrize

    f = _filter(AttitudeMEKF)
    name = DESIGN.star_trackers[0].name
    R = f._mounts[name][1]
    rng = np.random.default_rng(13)
    for _ in range(3):
        A = rng.normal(size=(3, 3))
        cov = 1e-8 * (A @ A.T + np.eye(3))
        for c in (cov, cov.copy(), np.asfortranarray(cov), cov.astype(np.float32)):
            np.testing.assert_array_equal(f._star_noise(name, R, c), symmetrize(R @ c @ R.T))
    assert len(f._star_noises) == 3  # one per covariance (Fortran order and float32 not kept)


def test_rejection_records_carry_the_default_empty_innovation():
    from awareness.onboard.estimation.core import Innovation

    f = _filter(AttitudeMEKF)
    rec = f.update(Measurement.trusted(T0 + 1.0, "no_such_sensor", np.ones(1), np.eye(1), T0, True))
    ref = Innovation(rec.t_s, rec.sensor_id, rec.estimator, False, rec.reason, rec.detail)
    assert rec.reason == "unused" and _records([rec]) == _records([ref])
    for a, b in ((rec.nu, ref.nu), (rec.S, ref.S)):
        assert a.shape == b.shape and a.dtype == b.dtype and not a.flags.writeable


def test_the_decimated_voltage_detail_follows_the_period():
    ek = estimated_knowledge(DESIGN, OnboardConfig(T0, SC.estimation), _initial())
    b = ek.battery
    cov = np.array([[1e-4]])
    for k, period in enumerate((10.0, 10.0, 30.0, 7.5)):
        b.voltage_period_s = period
        b._packs[0].t_voltage = T0 + 10.0 * k + 1.0
        t = T0 + 10.0 * k + 1.5
        rec = b.update(Measurement.trusted(t, "battery_voltage_1", np.array([8.0]), cov, t, True))
        assert rec.reason == "unused"
        assert rec.detail == f"battery_voltage_1: decimated (one every {period} s)"


def test_orbit_snapshot_in_floats_is_the_numpy_step():
    s = with_overrides(SC, estimation={"orbit_filter": "ukf"})
    for scenario in (SC, s):
        ek = estimated_knowledge(DESIGN, OnboardConfig(T0, scenario.estimation), _initial())
        rng = np.random.default_rng(14)
        for k in range(1, 6):
            ek.update(T0 + k, _step_reports(k, rng), [])
        ek._throttle = 0.7  # a thrust in the acceleration
        ek.orbit.predict(T0 + 4.0)
        for t in (ek.orbit.t_s, T0 + 4.5, T0 + 11.0):  # dt 0, then the Taylor step
            a, b = ek._orbit_at(t), ek._orbit_at_reference(t)
            for x, y in zip(a, b, strict=True):
                np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(
            ek._u_sun_i(),
            -ek.orbit.estimate.x[:3]
            / math.sqrt(float(ek.orbit.estimate.x[:3] @ ek.orbit.estimate.x[:3])),
        )


def _fields(m: Measurement) -> tuple:
    b = np.float64  # the times by their bits (a NaN time equals itself)
    return (b(m.t_s).tobytes(), m.sensor_id, m.value.tobytes(), m.cov.tobytes(),
            b(m.t_avail_s).tobytes(), m.valid)  # fmt: skip


def test_decimated_runs_take_the_rows_the_row_by_row_rule_takes():
    """EstimatedKnowledge._gather's runs of one decimated sensor's rows (bisection on the
    decimation time) against _wanted (the rule row by row): several slots in one block, two
    sensors interleaved and in runs, invalid, non-finite and out-of-order rows, and a second
    block of the same sensor; the battery currents stamped at their period's start."""
    rng = np.random.default_rng(15)
    st = DESIGN.star_trackers[0]
    q_st = Q.multiply(Q0, st.q_b_st)
    face = [f"sun_sensor_{f}" for f in DESIGN.sun_sensor_normals_b][:2]
    for period_st in (0.25, 1.0):
        s = with_overrides(
            SC, estimation={"star_tracker_update_s": period_st, "sun_sensor_update_s": 0.3}
        )
        ek = estimated_knowledge(DESIGN, OnboardConfig(T0, s.estimation), _initial())
        n_checked = 0
        for k in range(1, 40):
            t1 = T0 + k
            n = 20
            ticks = list(t1 - 1.0 + 0.05 * np.arange(1, n + 1))
            valid = list(rng.random(n) > 0.2)
            vals = [q_st] * n
            if k % 3 == 0:  # a NaN time first (in order: its key is -inf)
                ticks[0] = math.nan
            if k % 7 == 0:  # ... or anywhere (then mostly out of order)
                ticks[int(rng.integers(n))] = math.nan
            if k % 4 == 0:
                vals = list(vals)
                vals[int(rng.integers(n))] = np.array([math.inf, 0, 0, 1.0])
            if k % 11 == 0:  # out of time order: both paths read every row (None / all)
                ticks[5], ticks[6] = ticks[6], ticks[5]
            ids = [st.name] * n
            # two sun sensors interleaved, then each in a run
            sun_ids = [face[0], face[1]] * 3 + [face[0]] * 3 + [face[1]] * 3
            sun_t = sorted(t1 - 1.0 + rng.random(len(sun_ids)))
            sun_t = [
                sun_t[i] for i in np.argsort([sid != face[0] for sid in sun_ids], kind="stable")
            ]
            sun_t = sorted(sun_t[: sun_ids.count(face[0])]), sorted(sun_t[sun_ids.count(face[0]) :])
            it = {face[0]: iter(sun_t[0]), face[1]: iter(sun_t[1])}
            sun_times = [next(it[sid]) for sid in sun_ids]
            hk = ["battery_current_1", "battery_voltage_1", "wheel_tach_1", "bus_voltage"]
            hk_t = [t1, t1, math.nan if k % 5 == 0 else t1, t1]
            parts = [
                _block(ticks[:10], ids[:10], vals[:10], [1e-10 * np.eye(3)] * 10, valid[:10]),
                _block(sun_times, sun_ids, [[0.5]] * len(sun_ids),
                       [np.array([[1e-4]])] * len(sun_ids), rng.random(len(sun_ids)) > 0.2),
                _block(hk_t, hk, [[1.5], [8.2], [3.0], [28.0]], [np.array([[1e-4]])] * 4,
                       [True, True, k % 2 == 0, True]),
                _block(ticks[10:], ids[10:], vals[10:], [1e-10 * np.eye(3)] * 10, valid[10:]),
            ]  # fmt: skip
            reports = Reports(parts)
            got = ek._gather(reports)
            ref = ek._wanted(reports)
            if got is None:
                assert len(ref) == len(reports)  # out of order (a NaN time is -inf): every report
            else:
                ref = [ek._current_from_its_start(m) for m in ref if m.sensor_id != "gyro"]
                assert [_fields(m) for m in got[0]] == [_fields(m) for m in ref], k
                n_checked += 1
            ek.update(t1, reports, [])  # moves the decimation on, as the closed loop does
        assert n_checked >= 25
