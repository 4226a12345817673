"""Onboard battery state of charge (awareness.onboard.estimation.battery): Coulomb counting with a
current-bias state corrected on the OCV curve (paper eq:power-charge-hf), and the energy-balance
prediction (eq:power-charge-lf).

The truth is made here with the truth's own battery kernel (sim.models.power.battery_step_kernel:
the current that delivers a power demand, coulombic efficiency on charge, the exact R1 || C1
step, the terminal voltage at the end of the step) on the default 8s1p pack of the design
(sim.models.power.BatteryParams: 40 Wh, 1.3353 Ah, R0 0.379 ohm, R1 0.492 ohm, tau1 131 s). The
telemetry is the default suite's (sim.sensors.config.SensorsConfig: current 0.02 A, voltage
0.01 V, 1 Hz). Sample timing as in the truth: the current of the step [t_k, t_k+1] is sampled
at t_k; the terminal voltage at the end of that step is stamped t_k+1 and fed before the
current sampled at t_k+1.

The 3-day cruise runs at 2 s power steps and a 2 s current period to keep this file fast (the
filter's cost per sample is the same, its noise model scales with the period);
SOC_CRUISE_DT_S=1 runs it at the flight rate of 1 Hz (same bounds: max error 5.5e-4 measured).
"""

from __future__ import annotations

import math
import os
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from awareness.onboard.estimation.battery import CoulombCountingSoC, energy_balance_soc
from awareness.onboard.estimation.core import REJECT_REASONS, EstimatorInputError
from sim.models import power as P
from sim.models.interfaces import Measurement
from sim.sensors.config import SensorsConfig, TelemetryConfig

B = P.BatteryParams()  # the design's default pack
SENSORS = SensorsConfig(battery_count=1)  # the default telemetry, one pack
CRUISE_DT_S = float(os.environ.get("SOC_CRUISE_DT_S", "2.0"))
CRUISE_SENSORS = SensorsConfig(
    battery_count=1,
    battery_current=TelemetryConfig(SENSORS.battery_current.sigma, -20.0, 20.0, CRUISE_DT_S),
)
SIGMA_I = SENSORS.battery_current.sigma  # 0.02 A
SIGMA_V = SENSORS.battery_voltage.sigma  # 0.01 V
T0 = 7.5e8  # s TDB (2023 Oct)
BIAS_A = 0.02  # the current sensor's constant bias in the cruise profile (a 0.1 %-of-FS offset)
DAY_S = 86400.0
COV_I = np.array([[SIGMA_I**2]])
COV_V = np.array([[SIGMA_V**2]])


def _cruise_w(t: float) -> float:
    """Per-pack power demand [W] (> 0 charging) of an eclipse-free cruise day: loads switching
    near balance, a 2 h SEP burn that runs the pack down to ~25 %, a recharge, quiet hours."""
    h = (t % DAY_S) / 3600.0
    if h < 8.0:
        return 1.0 if int(2.0 * h) % 2 == 0 else -1.5
    if h < 10.0:
        return -10.0
    if h < 11.5:
        return 17.0
    return 0.5 if int(h) % 2 == 0 else -0.8


def _truth(power_w, n: int, soc0: float, dt: float = 1.0):
    """SoC at t_k (n + 1), current over [t_k, t_k+1] and terminal voltage at t_k+1 (n each)."""
    bpar, soc_tab, ocv_tab = B.kernel_args
    soc, cur, volt = np.empty(n + 1), np.empty(n), np.empty(n)
    z, v1 = soc0, 0.0
    soc[0] = z
    for k in range(n):
        z, v1, i, _, _, vt, status = P.battery_step_kernel(
            power_w(k * dt), z, v1, 0.0, 1.0, dt, 0.0, True, bpar, soc_tab, ocv_tab
        )
        assert status == P.STATUS_OK
        soc[k + 1], cur[k], volt[k] = z, i, vt
    return soc, cur, volt


def _fly(f: CoulombCountingSoC, i_meas, v_meas, every: int = 60, dt: float = 1.0) -> list:
    """Feed pack 1's telemetry (n steps) to ``f``; returns ``(k, Estimate)`` at t_k for every
    k <= n divisible by ``every`` (after the voltage ending step k-1, before the current of k).
    Only the voltage samples the filter's decimation keeps are fed (one per voltage_period_s:
    the others would be rejected as "unused", tested below), to keep the file fast."""
    n, out = len(i_meas), []
    v_every = max(1, round(f.voltage_period_s / dt)) if f.voltage_updates else n + 1
    for k in range(n + 1):
        t = T0 + k * dt
        if k and k % v_every == 0:
            v = np.array([v_meas[k - 1]])
            f.update(Measurement.trusted(t, "battery_voltage_1", v, COV_V, t, True))
        if k % every == 0:
            out.append((k, f.predict(t)))
        if k < n:
            i = np.array([i_meas[k]])
            f.update(Measurement.trusted(t, "battery_current_1", i, COV_I, t, True))
        if k % 4096 == 0:
            f.drain()
    return out


def _series(flown: list) -> tuple[np.ndarray, ...]:
    """(k, SoC, SoC 1-sigma, bias) of pack 1 from :func:`_fly`'s estimates."""
    k = np.array([kk for kk, _ in flown])
    x = np.array([e.x[:2] for _, e in flown])
    return k, x[:, 0], np.array([e.sigma[0] for _, e in flown]), x[:, 1]


@pytest.fixture(scope="module")
def cruise():
    """Three days at CRUISE_DT_S steps from SoC 0.8, the telemetry with a 20 mA current bias."""
    n = round(3 * DAY_S / CRUISE_DT_S)
    soc, cur, volt = _truth(_cruise_w, n, 0.8, CRUISE_DT_S)
    rng = np.random.default_rng(20240611)
    i_meas = cur + BIAS_A + rng.normal(0.0, SIGMA_I, n)
    v_meas = volt + rng.normal(0.0, SIGMA_V, n)
    return soc, cur, i_meas, v_meas


def _design(n_packs: int = 1):
    return SimpleNamespace(battery=B, battery_count=n_packs)


# ---------------------------------------------------------------------------------------------
# the multi-day profile
# ---------------------------------------------------------------------------------------------


def test_cruise_profile_is_a_charge_discharge_cycle(cruise):
    soc, cur = cruise[0], cruise[1]
    assert 0.2 < soc.min() < 0.3 and 0.85 < soc.max() < 0.95  # SEP burn and recharge, no clip
    assert cur.min() < -0.3 and cur.max() > 0.5  # both directions, within the pack's limits


@pytest.fixture(scope="module")
def cruise_flown(cruise):
    """The 3 days flown by the filter from the design and the default telemetry figures, from an
    initial estimate 0.03 off (0.6 sigma of its prior 0.05): (k, SoC, sigma, bias, filter)."""
    _, _, i_meas, v_meas = cruise
    f = CoulombCountingSoC.from_design(_design(), CRUISE_SENSORS, T0, 0.83)
    every = round(60.0 / CRUISE_DT_S)
    return (*_series(_fly(f, i_meas, v_meas, every, CRUISE_DT_S)), f)


def test_three_days_with_voltage_updates_stay_within_bound(cruise, cruise_flown):
    """Bound: |SoC error| < 0.01 after the first hour, over 3 days with a 20 mA bias.

    Why 0.01: one voltage sample resolves SoC to sigma_V / slope = 0.01 V / 4.8 V = 0.002 on the
    flattest part of the OCV table (8 x 0.06 V per 0.1 SoC), and with the 10 % resistance model
    error at ~0.5 A to ~0.01 (0.1 x 0.87 ohm x 0.5 A / 4.8 V); the filter averages many such
    samples, so its error should stay under one sample's resolution at load. The first hour
    is the convergence from the initial error of 0.03 (0.6 sigma of the prior 0.05)."""
    soc = cruise[0]
    k, z, sig, b, f = cruise_flown
    err = z - soc[k]
    after = k * CRUISE_DT_S >= 3600.0
    assert np.max(np.abs(err[after])) < 0.01
    # the filter's 3-sigma covers the error (it is conservative at load: R is inflated)
    assert np.mean(np.abs(err[after]) < 3.0 * sig[after]) > 0.95
    # the bias is found: 20 mA within 2 mA at the end (the R0 + R1 = 0.87 ohm term sees
    # 17 mV per 20 mA, against 10 mV noise per sample)
    assert abs(b[-1] - BIAS_A) < 2e-3
    assert np.all(np.isfinite(f.estimate.x)) and np.all(np.isfinite(f.estimate.P))


def test_without_bias_estimation_error_grows_as_bias_t_over_q(cruise, cruise_flown):
    """Voltage updates off: the bias is unobservable and stays at its prior 0, so the SoC error
    grows as b t / (3600 Q) (eq:power-charge-hf with I_meas = I + b). By hand: 0.02 A / (3600 s/h
    x 1.33529 Ah) = 4.1605e-6 per s (x eta_c = 0.99 while charging: half of the first 8 h, so
    the mean slope is 4.140e-6 /s, 0.12 over 8 h). The filter knows it: its sigma grows with
    sigma_b0 t / (3600 Q) and covers the error."""
    soc, _, i_meas, v_meas = cruise
    n = round(8 * 3600 / CRUISE_DT_S)
    f = CoulombCountingSoC.from_design(_design(), CRUISE_SENSORS, T0, 0.8, voltage_updates=False)
    k, z, sig, _ = _series(_fly(f, i_meas[:n], v_meas[:n], 30, CRUISE_DT_S))
    err, t = z - soc[k], k * CRUISE_DT_S
    slope = np.polyfit(t, err, 1)[0]
    hand = BIAS_A / (3600.0 * 1.33529) * (0.5 * 0.99 + 0.5 * 1.0)
    assert slope == pytest.approx(hand, rel=0.02)
    assert err[-1] == pytest.approx(hand * t[-1], rel=0.03)
    assert np.all(np.abs(err) < 3.0 * sig)
    # with the voltage updates the same 8 h end 30x closer
    kg, zg = cruise_flown[:2]
    j = np.searchsorted(kg, n)
    assert abs(zg[j] - soc[n]) < abs(err[-1]) / 30.0


# ---------------------------------------------------------------------------------------------
# propagation against the closed form
# ---------------------------------------------------------------------------------------------


def test_covariance_propagation_matches_the_closed_form():
    """Constant discharge current, no voltage: after t the SoC variance is
    sigma_z0^2 + c^2 (sigma_b0^2 t^2 + q_I t + q_b t^3 / 3) and the cross term
    -c (sigma_b0^2 t + q_b t^2 / 2), c = 1 / (3600 Q) (the gyro-bias form, Crassidis & Junkins
    2012 sec. 7.2), whatever the steps; the mean is SoC0 + c I t."""
    sz, sb, qb, t = 0.05, 0.05, 1e-6, 3600.0
    # one current sample, held for the hour and trusted (the silent-current growth off: its
    # own closed form is in tests/test_estimator_time_and_silence.py)
    f = CoulombCountingSoC(
        B, 1, T0, 0.6, current_sigma_a=SIGMA_I, bias_walk_a_sqrt_s=qb, silent_current_sigma_a=0.0
    )
    m = Measurement(T0, "battery_current_1", np.array([-0.5]), COV_I)
    assert f.update(m).accepted
    for h in np.linspace(1.0, t, 977)[:-1]:  # uneven steps
        f.predict(T0 + h)
    e = f.predict(T0 + t)
    c = 1.0 / (3600.0 * B.capacity_ah)
    var_z = sz**2 + c**2 * (sb**2 * t**2 + SIGMA_I**2 * 1.0 * t + qb**2 * t**3 / 3.0)
    assert e.x[0] == pytest.approx(0.6 - 0.5 * c * t, rel=1e-12)
    assert e.P[0, 0] == pytest.approx(var_z, rel=1e-9)
    assert e.P[0, 1] == pytest.approx(-c * (sb**2 * t + qb**2 * t**2 / 2.0), rel=1e-9)
    assert e.P[1, 1] == pytest.approx(sb**2 + qb**2 * t, rel=1e-12)
    assert e.labels == ("soc_1", "bias_1_a", "polarization_1_v")


def test_charge_counts_the_coulombic_efficiency():
    f = CoulombCountingSoC(B, 1, T0, 0.5, current_sigma_a=SIGMA_I)
    f.update(Measurement(T0, "battery_current_1", np.array([0.3]), COV_I))
    z = f.predict(T0 + 3600.0).x[0]
    # eq:power-charge-hf with eta_c = 0.99 on charge: 0.99 x 0.3 A x 1 h / 1.33529 Ah
    assert z == pytest.approx(0.5 + 0.99 * 0.3 / 1.33529, rel=1e-5)


# ---------------------------------------------------------------------------------------------
# the energy-balance prediction
# ---------------------------------------------------------------------------------------------


def test_energy_balance_matches_eq_power_charge_lf_by_hand():
    # eq:power-charge-lf, 2 x 40 Wh, e+ = e- = 0.96, 30 min: 100 W in, 60 W loads -> 20 W per
    # pack, E_net = 10 Wh, dQ = 0.96 x 10 / 40 = 0.24; 20 W in -> -20 W per pack, -10 Wh,
    # dQ = -10 / (0.96 x 40) = -0.2604167.
    assert energy_balance_soc(0.5, 100.0, 60.0, 1800.0, B, 2) == pytest.approx(0.74, abs=1e-12)
    assert energy_balance_soc(0.5, 20.0, 60.0, 1800.0, B, 2) == pytest.approx(
        0.5 - 10.0 / (0.96 * 40.0), abs=1e-12
    )
    assert energy_balance_soc(0.9, 100.0, 0.0, 3600.0, B, 2) == 1.0  # clipped at full
    f = CoulombCountingSoC(B, 2, T0, [0.5, 0.6], current_sigma_a=SIGMA_I)
    f.set_power_prediction(100.0, 60.0)
    f.predict(T0 + 1800.0)
    np.testing.assert_allclose(f.energy_balance_soc, [0.74, 0.84], atol=1e-12)
    f.set_power_prediction(20.0, 60.0)  # continues from the prediction, not the count
    f.predict(T0 + 3600.0)
    np.testing.assert_allclose(f.energy_balance_soc, np.array([0.74, 0.84]) - 0.2604167, atol=1e-7)
    f.set_power_prediction(60.0, 60.0, reanchor=True)  # restart from the Coulomb count
    np.testing.assert_allclose(f.energy_balance_soc, f.soc, atol=0.0)


# ---------------------------------------------------------------------------------------------
# NEES (Bar-Shalom, Li & Kirubarajan 2001, sec. 5.4.2)
# ---------------------------------------------------------------------------------------------


def _switching_w(t: float) -> float:
    """Load switching every 10 min between a 6 W deficit and a 9 W surplus per pack."""
    return -6.0 if int(t / 600.0) % 2 == 0 else 9.0


@pytest.mark.slow
def test_nees_of_soc_and_bias_in_the_chi_square_band():
    """N runs of 2 h, truth drawn from the filter's prior (SoC 0.6 +/- 0.05, bias 0 +/- 0.05 A,
    bias random walk 1e-6 A/s^0.5), exact pack model (resistance_rel_sigma 0; the truth starts
    rested: polarization_sigma0_v 1 mV). The N-run average NEES of [SoC, bias] at 1 h and 2 h lies in the
    two-sided 95 % band of chi-square(2N)/N. SOC_NEES_RUNS sets N (default 12; 200 for the
    full size)."""
    n_runs = int(os.environ.get("SOC_NEES_RUNS", "12"))
    n, walk, every = 7200, 1e-6, 3600
    rng = np.random.default_rng(7)
    nees = []
    for _ in range(n_runs):
        z0 = 0.6 + 0.05 * rng.standard_normal()
        soc, cur, volt = _truth(_switching_w, n, z0)
        bias = rng.normal(0.0, 0.05) + np.concatenate([[0.0], np.cumsum(rng.normal(0.0, walk, n))])
        i_meas = cur + bias[:-1] + rng.normal(0.0, SIGMA_I, n)
        v_meas = volt + rng.normal(0.0, SIGMA_V, n)
        f = CoulombCountingSoC(
            B,
            1,
            T0,
            0.6,
            current_sigma_a=SIGMA_I,
            bias_walk_a_sqrt_s=walk,
            resistance_rel_sigma=0.0,
            polarization_sigma0_v=1e-3,
        )
        row = []
        for k, e in _fly(f, i_meas, v_meas, every=every)[1:]:
            dx = e.x[:2] - [soc[k], bias[k]]
            row.append(dx @ np.linalg.solve(e.P[:2, :2], dx))
        nees.append(row)
    anees = np.mean(nees, axis=0)  # at 1 h and 2 h
    lo, hi = stats.chi2.ppf([0.025, 0.975], 2 * n_runs) / n_runs
    assert np.all((lo < anees) & (anees < hi)), (anees, lo, hi)


# ---------------------------------------------------------------------------------------------
# a pack that is not the design
# ---------------------------------------------------------------------------------------------


def test_aged_pack_resistance_mismatch_keeps_the_error_small(monkeypatch):
    """Truth R0 and R1 25 % above the design (an aged or cold pack), 4 h of the cruise with the
    20 mA bias: the default filter (R inflated by 10 % of the IR drops) keeps |error| < 0.01
    after the first hour (the bias and polarisation states absorb much of the IR mismatch)."""
    n = 4 * 3600
    aged = P.BatteryParams(r_int_ohm=1.25 * B.r_int_ohm, r1_ohm=1.25 * B.r1_ohm)
    monkeypatch.setattr(__import__(__name__), "B", aged)
    soc, cur, volt = _truth(_cruise_w, n, 0.8)
    monkeypatch.undo()
    rng = np.random.default_rng(3)
    i_meas = cur + BIAS_A + rng.normal(0.0, SIGMA_I, n)
    v_meas = volt + rng.normal(0.0, SIGMA_V, n)
    f = CoulombCountingSoC.from_design(_design(), SENSORS, T0, 0.83)
    k, z, _, _ = _series(_fly(f, i_meas, v_meas))
    assert np.max(np.abs(z - soc[k])[k >= 3600]) < 0.01


# ---------------------------------------------------------------------------------------------
# the interface: packs, accessors, rejections, limits, bad inputs
# ---------------------------------------------------------------------------------------------


def _m(t, sid, value, cov=None, valid=True):
    value = np.atleast_1d(np.asarray(value, dtype=float))
    cov = (
        np.eye(value.size) * (SIGMA_V**2 if "voltage" in sid else SIGMA_I**2)
        if cov is None
        else cov
    )
    return Measurement(t, sid, value, cov, valid=valid)


def test_packs_are_independent_and_mean_soc_is_their_mean():
    f = CoulombCountingSoC(B, 2, T0, [0.4, 0.8], current_sigma_a=SIGMA_I)
    assert f.update(_m(T0, "battery_current_1", -0.5)).accepted
    assert f.update(_m(T0, "battery_current_2", 0.0)).accepted
    before = f.estimate
    peeked = f.peek(T0 + 600.0)
    assert f.estimate.t_s == T0 and np.array_equal(f.estimate.x, before.x)  # peek: no change
    e = f.predict(T0 + 600.0)
    np.testing.assert_array_equal(e.x, peeked.x)
    c = 1.0 / (3600.0 * B.capacity_ah)
    np.testing.assert_allclose(f.soc, [0.4 - 0.5 * c * 600.0, 0.8], rtol=1e-12)
    assert f.mean_soc == pytest.approx(float(np.mean(f.soc)), rel=1e-15)
    assert f.mean_soc_sigma == pytest.approx(math.hypot(*f.soc_sigma) / 2.0, rel=1e-12)
    assert e.P.shape == (6, 6) and np.all(e.P[:3, 3:] == 0.0)  # no cross-pack terms
    assert e.labels[3:] == ("soc_2", "bias_2_a", "polarization_2_v")
    np.testing.assert_array_equal(f.bias_a, [0.0, 0.0])
    assert f.polarization_v[0] < 0.0 == f.polarization_v[1]  # discharge polarises pack 1


def test_every_rejection_reason_through_the_public_interface():
    def make():
        g = CoulombCountingSoC(B, 2, T0, 0.6, current_sigma_a=SIGMA_I)
        assert g.update(_m(T0 + 1.0, "battery_current_1", -0.3)).accepted
        return g

    f, twin = make(), make()  # the twin sees only the accepted samples
    f.set_clock(T0 + 2.0)  # the onboard clock: a sample stamped after it is "future"
    v_ok = P.ocv_v(0.6, B) + B.r_int_ohm * -0.3  # about what pack 1 reads
    cases = [
        (_m(T0 + 2.0, "battery_current_1", math.nan), "not_finite"),
        (_m(math.inf, "battery_current_1", 0.1), "not_finite"),
        (_m(T0 + 2.0, "battery_current_1", 0.1, valid=False), "invalid"),
        (_m(T0 + 2.0, "battery_current_1", [0.1, 0.2]), "shape"),
        (_m(T0 + 0.5, "battery_current_2", 0.1), "out_of_order"),
        (_m(T0 + 1e6, "battery_current_1", 0.1), "future"),  # and the clock stays
        (_m(T0 + 2.0, "battery_current_1", 15.0), "gated"),  # beyond 2 x the 2.8 A limit
        (_m(T0 + 2.0, "battery_voltage_1", v_ok + 5.0), "gated"),  # NIS ~ 1e5
        (_m(T0 + 2.0, "battery_voltage_1", v_ok, cov=np.array([[-1.0]])), "numerical"),
        (_m(T0 + 2.0, "battery_temperature_1", 293.0), "unused"),
        (_m(T0 + 2.0, "gyro", [0.0, 0.0, 0.0]), "unused"),
    ]
    for m, reason in cases:
        rec = f.update(m)
        assert (rec.accepted, rec.reason) == (False, reason), (m.sensor_id, rec.detail)
        assert m.sensor_id in rec.detail
        expect = twin.predict(f.t_s)  # the filter only moved in time, if at all
        np.testing.assert_array_equal(f.estimate.x, expect.x)
        np.testing.assert_array_equal(f.estimate.P, expect.P)
    # duplicate: the same sensor and time as an accepted sample; decimation: "unused"
    f.set_clock(T0 + 13.0)
    assert f.update(_m(T0 + 3.0, "battery_voltage_1", v_ok)).accepted
    assert f.update(_m(T0 + 3.0, "battery_voltage_1", v_ok)).reason == "duplicate"
    assert f.update(_m(T0 + 4.0, "battery_voltage_1", v_ok)).reason == "unused"  # < 10 s
    assert f.update(_m(T0 + 13.0, "battery_voltage_1", v_ok)).accepted
    off = CoulombCountingSoC(B, 1, T0, 0.6, current_sigma_a=SIGMA_I, voltage_updates=False)
    assert off.update(_m(T0, "battery_voltage_1", v_ok)).reason == "unused"
    seen = {r.reason for r in f.drain() if not r.accepted}
    assert seen == set(REJECT_REASONS)
    assert np.all(np.isfinite(f.estimate.x)) and np.all(np.isfinite(f.estimate.P))


def test_soc_is_projected_onto_its_limits():
    """Charging a full pack (the current reads 1 A, e.g. a bias): the SoC stops at 1 and the
    projection moves the bias estimate up (P_zb < 0: a SoC pushed beyond 1 says the sensor
    reads high); discharging an empty one stops at 0 (and the bias moves down)."""
    f = CoulombCountingSoC(B, 1, T0, 0.99, current_sigma_a=SIGMA_I, voltage_updates=False)
    f.update(_m(T0, "battery_current_1", 1.0))
    for k in range(1, 601):
        f.predict(T0 + k)
        assert 0.0 <= f.soc[0] <= 1.0
    assert f.soc[0] == 1.0 and f.at_limit == (True,) and f.bias_a[0] > 0.0
    g = CoulombCountingSoC(B, 1, T0, 0.01, current_sigma_a=SIGMA_I)
    g.update(_m(T0, "battery_current_1", -2.0))
    assert g.predict(T0 + 600.0).x[0] == 0.0 and g.at_limit == (True,) and g.bias_a[0] < 0.0
    assert np.all(np.isfinite(g.estimate.P))


@settings(max_examples=20, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0.1, 300.0),
            st.sampled_from(["battery_current_1", "battery_voltage_1"]),
            st.floats(-6.0, 40.0),
        ),
        min_size=1,
        max_size=40,
    )
)
def test_invariants_soc_in_unit_interval_covariance_spd(samples):
    """Whatever the telemetry (hypothesis): SoC within [0, 1], covariance symmetric positive
    definite, everything finite."""
    f = CoulombCountingSoC(B, 1, T0, 0.5, current_sigma_a=SIGMA_I, voltage_period_s=0.0)
    t = T0
    for dt, sid, value in samples:
        t += dt
        f.update(_m(t, sid, value if "voltage" in sid else value / 3.0))
        e = f.estimate
        assert 0.0 <= e.x[0] <= 1.0
        assert np.all(np.isfinite(e.x)) and np.array_equal(e.P, e.P.T)
        assert np.all(np.linalg.eigvalsh(e.P) > 0.0)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"soc0": 1.5}, "battery_soc.soc0"),
        ({"soc0": [0.5, 0.5, 0.5]}, "battery_soc.soc0"),
        ({"soc0": "full"}, "battery_soc.soc0"),
        ({"current_sigma_a": -0.02}, "battery_soc.current_sigma_a"),
        ({"current_sigma_a": math.nan}, "battery_soc.current_sigma_a"),
        ({"n_packs": 0}, "battery_soc.n_packs"),
        ({"battery": "40 Wh"}, "battery_soc.battery"),
        ({"sigma_soc0": 0.0}, "battery_soc.sigma_soc0"),
        ({"capacity_ah": 0.0}, "battery_soc.capacity_ah"),
        ({"voltage_period_s": -1.0}, "battery_soc.voltage_period_s"),
        ({"t0_s": math.inf}, "battery_soc.t0_s"),
    ],
)
def test_bad_arguments_raise_naming_the_field(kwargs, field):
    args = {"battery": B, "n_packs": 2, "t0_s": T0, "soc0": 0.5, "current_sigma_a": SIGMA_I}
    with pytest.raises(EstimatorInputError, match=field.replace(".", r"\.")):
        CoulombCountingSoC(**{**args, **kwargs})


def test_bad_calls_raise_naming_the_field():
    f = CoulombCountingSoC.from_design(_design(2), SensorsConfig(), T0, 0.5)
    assert f.n_packs == 2 and f.capacity_ah == B.capacity_ah
    with pytest.raises(EstimatorInputError, match=r"sensors\.battery_voltage\.lsb"):
        no_voltage = SimpleNamespace(battery_current=SENSORS.battery_current)
        CoulombCountingSoC.from_design(_design(), no_voltage, T0, 0.5)
    with pytest.raises(EstimatorInputError, match=r"sensors\.battery_count"):
        CoulombCountingSoC.from_design(_design(2), SENSORS, T0, 0.5)
    with pytest.raises(EstimatorInputError, match=r"battery_soc\.p_gen_w"):
        f.set_power_prediction(math.nan, 10.0)
    with pytest.raises(EstimatorInputError, match=r"battery_soc\.p_load_w"):
        f.set_power_prediction(10.0, -1.0)
    with pytest.raises(EstimatorInputError, match="before the filter's time"):
        f.predict(T0 - 1.0)
    with pytest.raises(EstimatorInputError, match="^soc:"):
        energy_balance_soc(1.5, 10.0, 5.0, 60.0, B)
    with pytest.raises(EstimatorInputError, match="^n_packs:"):
        energy_balance_soc(0.5, 10.0, 5.0, 60.0, B, n_packs=0)
    with pytest.raises(EstimatorInputError, match="^dt_s:"):
        energy_balance_soc(0.5, 10.0, 5.0, -60.0, B)
