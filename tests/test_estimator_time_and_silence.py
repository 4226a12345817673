"""Time and silence, handled once for every filter (awareness.onboard.estimation.knowledge):
a sample stamped in the future is refused with its own reason and moves nothing; a sensor that
goes silent is reported silent by name, and the filter that lives on it grows its uncertainty
honestly instead of blaming another sensor.

Hand-made inputs from tests/test_estimated_knowledge.py (the spacecraft of its INIT, at rest);
the closed-loop cases inject a total dropout (fault kind ``dropout``, magnitude 1).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_estimated_knowledge import T0, _battery, _ek, _gyro, _radiometric, _star

from awareness.harness.runner import simulate
from awareness.onboard.estimation.core import FUTURE_TOLERANCE_S, REJECT_REASONS
from awareness.onboard.estimation.knowledge import SILENT_AFTER_PERIODS
from faults import faults_from_tables
from sim.models import quaternion as Q
from sim.scenario import default_scenario


def _reasons(k, sensor_id):
    return [(r.accepted, r.reason) for r in k.innovations if r.sensor_id == sensor_id]


def _second(ek, t, extra=()):
    """One control step at ``t`` with each pack's current and voltage, the gyro and a star
    tracker sample at ``t``, plus ``extra``."""
    ms = [_gyro(t), _star(t), *_battery(t, 1), *_battery(t, 2), *extra]
    return ek.update(t, ms, [])


@pytest.mark.parametrize(
    ("make", "sensor"),
    [
        (lambda t: _battery(t, 1, 1.0)[0], "battery_current_1"),  # the review's case
        (lambda t: _star(t), "star_tracker_1"),
        (lambda t: _gyro(t), "gyro"),
        (lambda t: _radiometric(t), "radiometric"),
    ],
)
def test_a_sample_stamped_in_the_future_is_refused_and_moves_nothing(make, sensor):
    assert "future" in REJECT_REASONS
    ek, twin = _ek(), _ek()  # the twin's step at T0 + 2 s has no sample at all
    _second(ek, T0 + 1.0)
    _second(twin, T0 + 1.0)
    twin.update(T0 + 2.0, [], [])
    k = ek.update(T0 + 2.0, [make(T0 + 1e6)], [])
    assert (False, "future") in _reasons(k, sensor)
    detail = next(r.detail for r in k.innovations if r.reason == "future")
    assert sensor in detail and "onboard clock" in detail
    # no filter's time jumped ahead
    assert ek.attitude.t_s <= T0 + 2.0 + FUTURE_TOLERANCE_S
    assert ek.orbit.t_s <= T0 + 2.0 and ek.battery.t_s <= T0 + 2.0
    # and each filter is where it would be had the sample not come
    for name in ("attitude", "orbit", "battery"):
        a, b = getattr(ek, name).estimate, getattr(twin, name).estimate
        assert a.t_s == b.t_s, name
        np.testing.assert_array_equal(a.x, b.x, err_msg=name)
        np.testing.assert_array_equal(a.P, b.P, err_msg=name)
    # and the samples that follow are used as before
    for t in (T0 + 3.0, T0 + 4.0, T0 + 5.0):
        k = _second(ek, t, [_radiometric(t)] if sensor == "radiometric" else [])
    assert (True, "") in _reasons(k, "star_tracker_1")
    assert (True, "") in _reasons(k, "battery_current_1")
    if sensor == "radiometric":
        assert (True, "") in _reasons(k, "radiometric")


def test_a_sample_within_the_tolerance_of_the_clock_is_used():
    ek = _ek()
    _second(ek, T0 + 1.0)
    t = T0 + 2.0
    k = ek.update(t, [_gyro(t), _star(t + 0.5 * FUTURE_TOLERANCE_S)], [])
    assert (True, "") in _reasons(k, "star_tracker_1")


def test_a_silent_battery_current_is_reported_and_grows_the_soc_uncertainty():
    ek = _ek()
    sig = []
    for j in range(1, 31):
        t = T0 + j
        silent = j > 10
        ms = [_gyro(t), _star(t), *_battery(t, 2)]
        if not silent:
            ms += _battery(t, 1)
        else:
            ms.append(_battery(t, 1)[1])  # the voltage still comes: only the current is silent
        k = ek.update(t, ms, [])
        sig.append(float(ek.battery.soc_sigma[0]))
        if j == 10:
            assert "battery_current_1" not in k.health
    assert k.health.get("battery_current_1") == "silent"
    assert "battery_current_2" not in k.health and "battery_voltage_1" not in k.health
    # the silent pack's SoC sigma grows past the talking pack's (the voltage updates, every
    # 10 s, hold it back: without them it would grow as (g sigma_I tau))
    assert ek.battery.soc_sigma[0] > 1.4 * ek.battery.soc_sigma[1]
    assert sig[-1] > 1.4 * sig[9]
    # it reports again: no longer silent
    t = T0 + 31
    k = ek.update(t, [_gyro(t), _star(t), *_battery(t, 1), *_battery(t, 2)], [])
    assert "battery_current_1" not in k.health


def test_silence_is_not_called_before_its_time():
    ek = _ek()
    for j in range(1, 4):  # one gyro gap of 2 s: below SILENT_AFTER_PERIODS control steps
        t = T0 + j
        k = ek.update(t, [_star(t), *_battery(t, 1), *_battery(t, 2)] + ([_gyro(t)] * (j != 2)), [])
        assert "gyro" not in k.health
    assert SILENT_AFTER_PERIODS >= 3.0


GYRO_SILENT_AT_S = 1800.0  # in the default scenario's first slew (4.5e-4 rad/s until ~6300 s)
SILENT_FOR_S = 1200.0


@pytest.fixture(scope="module")
def gyro_silenced():
    spec = {
        "target": "gyro",
        "kind": "dropout",
        "magnitude": 1.0,
        "onset": GYRO_SILENT_AT_S,
        "duration": SILENT_FOR_S,
    }
    return simulate(default_scenario(), faults_from_tables([spec]), seed=3, duration_s=3600.0)


@pytest.mark.slow
def test_the_gyro_silenced_mid_slew_is_named_and_the_tracker_not_blamed(gyro_silenced):
    rec = gyro_silenced
    t = rec.table
    el = t["elapsed_s"]
    during = (el > GYRO_SILENT_AT_S + 30.0) & (el < GYRO_SILENT_AT_S + SILENT_FOR_S)
    after = el > GYRO_SILENT_AT_S + SILENT_FOR_S + 60.0
    rate = np.sqrt(sum(t[f"omega_b_{a}"] ** 2 for a in "xyz"))
    assert rate[during].min() > 2e-4  # it is slewing while the gyro is silent
    assert np.all(t["sensors_silent"][during] >= 1)  # the gyro, reported silent
    assert np.all(t["sensors_silent"][after] == 0)  # and no longer when it is back
    assert t["sensors_suspect"].max() == 0  # the tracker is not blamed
    inn = rec.innovations
    in_silence = (inn["t_s"] > rec.t0_s + GYRO_SILENT_AT_S) & (
        inn["t_s"] < rec.t0_s + GYRO_SILENT_AT_S + SILENT_FOR_S
    )
    tracker = in_silence & (inn["sensor_id"] == "star_tracker_1")
    assert tracker.sum() > 100
    assert np.mean(inn["reason"][tracker] == "gated") < 0.01
    # the attitude uncertainty grows between tracker updates while the gyro is silent
    sig = np.sqrt(sum(t[f"sigma_att_b_{a}"] ** 2 for a in "xyz"))
    before = (el > GYRO_SILENT_AT_S - 600.0) & (el < GYRO_SILENT_AT_S)
    assert np.median(sig[during]) > 1.5 * np.median(sig[before])
    # and the attitude error stays inside its 3-sigma (the norm's: sqrt of the trace)
    q = np.column_stack([t[f"q_i_b_{a}"] for a in "xyzw"])
    q_est = np.column_stack([t[f"q_i_b_est_{a}"] for a in "xyzw"])
    err = np.array([Q.angle_between(a, b) for a, b in zip(q, q_est, strict=True)])
    assert np.mean(err[during] < 3.0 * sig[during]) > 0.95
    assert np.all(np.isfinite(sig))


def test_the_silent_current_growth_has_its_closed_form():
    """One current sample held for an hour: the SoC variance is the trusted hold's closed form
    (tests/test_soc_estimator.py) plus ``(c sigma_I (t - t_silent))^2`` once the sample is
    older than SILENT_AFTER_PERIODS periods (c = 1 / (3600 Q), sigma_I the silent current's
    1-sigma)."""
    from test_soc_estimator import COV_I, SIGMA_I, B

    from awareness.onboard.estimation.battery import CoulombCountingSoC
    from awareness.onboard.estimation.core import SILENT_AFTER_PERIODS
    from sim.models.interfaces import Measurement

    def run(sigma):
        f = CoulombCountingSoC(B, 1, T0, 0.6, current_sigma_a=SIGMA_I, silent_current_sigma_a=sigma)
        assert f.update(Measurement(T0, "battery_current_1", np.array([-0.5]), COV_I)).accepted
        for h in np.linspace(1.0, 3600.0, 500):
            f.predict(T0 + h)
        return f.estimate.P[0, 0]

    sigma = 2.0
    c = 1.0 / (3600.0 * B.capacity_ah)
    t_silent = SILENT_AFTER_PERIODS * 1.0  # the default 1 s current period
    extra = (c * sigma * (3600.0 - t_silent)) ** 2
    assert run(sigma) - run(0.0) == pytest.approx(extra, rel=1e-9)


@pytest.mark.parametrize("latency_s", [1.5, 3.0])
def test_late_attitude_samples_within_the_lag_are_used(latency_s):
    """A star tracker whose samples reach the computer 1.5 s or 3 s after their time of validity
    (longer than a control step): the attitude filter is committed to now - lag, so they are
    merged in time order and used (without the hold all of them were refused as out of order),
    and the knowledge, carried to now over the held gyro samples, stays inside its 3 sigma."""
    from sim.scenario import with_overrides

    sc = with_overrides(default_scenario(), sensors={"star_tracker_1": {"latency_s": latency_s}})
    rec = simulate(sc, seed=3, duration_s=600.0)
    inn = rec.innovations
    tracker = inn["sensor_id"] == "star_tracker_1"
    assert tracker.sum() > 500
    assert np.mean(inn["accepted"][tracker]) > 0.99
    assert not np.any(inn["reason"][tracker] == "out_of_order")
    t = rec.table
    q = np.column_stack([t[f"q_i_b_{a}"] for a in "xyzw"])
    q_est = np.column_stack([t[f"q_i_b_est_{a}"] for a in "xyzw"])
    err = np.array([Q.angle_between(a, b) for a, b in zip(q, q_est, strict=True)])
    sig = np.sqrt(sum(t[f"sigma_att_b_{a}"] ** 2 for a in "xyz"))
    settled = t["elapsed_s"] > 60.0
    assert np.mean(err[settled] < 3.0 * sig[settled]) > 0.95
