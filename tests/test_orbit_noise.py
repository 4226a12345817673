"""The orbit filter's error states against truths that have those errors
(awareness.onboard.estimation.orbit, "Augmented states"), and the closed loop where the thrust
falls short of the command.

* A burn whose thrust is off by a constant 2 % (magnitude and pointing, drawn per run): the
  filter's covariance at the burn's end covers the spread of the truths, and does not depend on
  how often the filter predicts (the white-noise model it replaces shrank 16x at 10 s).
* A 16 h gap without measurements under an SRP that departs from the cannonball as a
  Gauss-Markov process: the covariance at the gap's end covers the truths' spread.
* The closed loop: a wing string lost before a burn starves the SEP (a battery at its
  discharge limit, the PPU's thrust 17 % short); the orbit filter is told and keeps the ranging.

The truths here are the filter's own kernel (sim.models' dynamics: tests/test_orbit_filters.py
checks it) run with the errors the filter estimates, drawn from their stated distributions: what
is tested is that the covariance the filter carries is the one its model implies.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from awareness.onboard.estimation import orbit as O
from sim.models.constants import AU_M, DAY_S, J2000_JD
from sim.models.environment import EARTH_J2000, Ephemeris, KeplerElements
from sim.scenario import default_scenario

SCENARIO = default_scenario()
SB = SCENARIO.small_body
EPH = Ephemeris(
    EARTH_J2000,
    KeplerElements.from_ecliptic_deg(
        SB.a_au, SB.e, SB.i_deg, SB.raan_deg, SB.argp_deg, SB.mean_anomaly_deg,
        SB.elements_epoch_jd_tdb,
    ),
)  # fmt: skip
T0 = (SCENARIO.run.epoch_jd_tdb - J2000_JD) * DAY_S
MASS_KG = 178.0
FORCE_N = np.array([0.03, -0.02, 0.015])  # ~0.039 N, the SEP's maximum
RUNS = 200


def _x0() -> np.ndarray:
    r_sb, v_sb = EPH.small_body_state_i(T0)
    d = np.asarray(SCENARIO.initial.direction_i, dtype=float)
    d /= np.linalg.norm(d)
    return np.concatenate([r_sb + 3e5 * d, v_sb - 0.5 * d, r_sb, v_sb])


def _prior() -> np.ndarray:
    return np.diag([1.0] * 3 + [1e-5**2] * 3 + [1.0] * 3 + [1e-5**2] * 3)


def _anees_inside(errors: np.ndarray, P: np.ndarray) -> tuple[float, float, float]:
    """ANEES of ``errors`` (runs, n) against one covariance ``P`` and its two-sided 95 % band."""
    runs, n = errors.shape
    v = np.einsum("ri,ri->r", errors, np.linalg.solve(P, errors.T).T)
    lo, hi = stats.chi2.ppf([0.025, 0.975], runs * n) / runs
    return float(v.mean()), float(lo), float(hi)


def _filter(noise: O.OrbitProcessNoise, **kw) -> O.OrbitEKF:
    return O.OrbitEKF(T0, _x0(), _prior(), EPH, SB.gm_m3_s2, process_noise=noise, **kw)


def test_a_burns_constant_thrust_error_is_covered_at_its_end():
    """1 h at the SEP's full thrust, the truth's thrust off by e_T ~ N(0, 0.02^2 I) (magnitude
    and pointing) held over the burn: the filter's spacecraft covariance at the end holds the
    truths' errors (ANEES of the 6 states over 200 runs in its 95 % band), its position sigma
    is the random constant's ``0.02 |a| T^2 / 2`` (28 m per axis here) over the prior, and
    the same whether it predicts every 10 s or every 600 s. The white noise per predict
    interval that it replaces gives ``0.02 |a| sqrt(dt T^3 / 3)``: ``sqrt(3 T / dt) / 2`` = 16x
    too little at 10 s (and 19x at the 7.5 s the issue measured)."""
    sigma, burn_s = 0.02, 3600.0
    acc = FORCE_N / MASS_KG
    noise = O.OrbitProcessNoise(0.0, sigma, 0.0)
    filters = {}
    for step in (10.0, 600.0):
        f = _filter(noise)
        for k in range(1, round(burn_s / step) + 1):
            f.predict(T0 + k * step, u=(FORCE_N, MASS_KG))
        filters[step] = f
    P10, P600 = filters[10.0].estimate.P, filters[600.0].estimate.P
    d = np.sqrt(np.diag(P10)[:6])
    assert np.max(np.abs(P10[:6, :6] - P600[:6, :6]) / np.outer(d, d)) < 1e-6
    a = float(np.linalg.norm(acc))
    growth = np.diag(P10)[0:3] - np.diag(_prior())[0:3]
    np.testing.assert_allclose(np.sqrt(growth), sigma * a * burn_s**2 / 2, rtol=1e-3)
    white = sigma * a * math.sqrt(10.0 * burn_s**3 / 3.0)
    assert sigma * a * burn_s**2 / 2 / white == pytest.approx(math.sqrt(3 * 360) / 2)  # 16.4
    # the truths: the filter's kernel with each run's e_T, from initial errors ~ N(0, P0)
    rng = np.random.default_rng(16)
    m = filters[10.0].model
    X = np.tile(np.r_[_x0(), np.zeros(6)], (RUNS, 1))
    X[:, :12] += rng.normal(size=(RUNS, 12)) @ np.linalg.cholesky(_prior()).T
    X[:, O.THRUST_ERR] = sigma * rng.normal(size=(RUNS, 3))
    for _ in range(60):
        X = m.propagate(X, 60.0, acc)
    est = filters[10.0].estimate
    e = X[:, :6] - est.x[:6]
    anees, lo, hi = _anees_inside(e, est.P[:6, :6])
    assert lo < anees < hi, (anees, lo, hi)
    # the white-noise model of the same 2 % (10 s intervals) is overconfident by far: its
    # position sigma (the 1 m prior and the white part) against the same truths
    P_white = np.eye(3) * (1.0 + white**2)
    assert _anees_inside(e[:, :3], P_white)[0] > 100.0  # ~700 for the band's 3


def test_a_new_burn_draws_a_new_thrust_error():
    """The thrust error is a burn's: after a coast a new burn starts from zero mean and the
    stated variance, uncorrelated with the states (what the last burn taught does not carry)."""
    noise = O.OrbitProcessNoise(0.0, 0.02, 0.0)
    f = _filter(noise)
    f.predict(T0 + 600.0, u=(FORCE_N, MASS_KG))
    P = f.estimate.P
    assert np.abs(P[O.SC_V, O.THRUST_ERR]).max() > 0.0  # the burn correlated them
    x, P = f.estimate.x.copy(), P.copy()
    x[O.THRUST_ERR] = 0.01  # as if a ranging pass had estimated it
    f._set(x, P)
    f.predict(T0 + 1200.0)  # coast
    P0 = f.estimate.P.copy()
    f.predict(T0 + 1210.0, u=(FORCE_N, MASS_KG))
    est = f.estimate
    np.testing.assert_allclose(est.x[O.THRUST_ERR], 0.0, atol=0.0)
    # the reset happens at the burn's start, before its first 10 s of thrust: the thrust error's
    # own block is then 0.02^2 I again and its coupling only what those 10 s made of it
    np.testing.assert_allclose(np.diag(est.P)[O.THRUST_ERR], 0.02**2, rtol=1e-12)
    assert np.abs(est.P[O.SC_R, O.THRUST_ERR]).max() < 1e-3 * np.abs(P0[O.SC_R, O.SC_R]).max()


def test_the_ranging_gap_under_a_gauss_markov_srp_is_covered():
    """16 h without measurements, the truth's SRP ``srp_gm / r^2 (s + e_S)`` with e_S a
    Gauss-Markov process of 4 h and 0.3 along the Sun line (0.3 sqrt(0.02) across) started in
    its steady state: the filter's spacecraft covariance at the gap's end holds the truths'
    errors (ANEES of the 6 states over 200 runs in its 95 % band; at 1000 runs, seeds 61-63:
    5.91, 5.94, 6.09), and the mean model carries the cannonball's ~118 m of drift over the gap
    (which white noise of its size, the model this replaces, covered by ~24 m)."""
    tau, sig, cross, gap_s, step = 14400.0, 0.3, 0.02, 16 * 3600.0, 60.0
    noise = O.OrbitProcessNoise(0.0, 0.02, 0.0, cross, srp_sigma_frac=sig, srp_correlation_s=tau)
    f = _filter(noise, srp_area_m2=2.8, mass_kg=MASS_KG)
    for k in range(1, round(gap_s / 600.0) + 1):
        f.predict(T0 + 600.0 * k)
    est = f.estimate
    m = f.model
    rng = np.random.default_rng(62)
    S = m.srp_error_cov(_x0()[O.SC_R])
    L = np.linalg.cholesky(S)
    X = np.tile(np.r_[_x0(), np.zeros(6)], (RUNS, 1))
    X[:, :12] += rng.normal(size=(RUNS, 12)) @ np.linalg.cholesky(_prior()).T
    X[:, O.SRP_ERR] = rng.normal(size=(RUNS, 3)) @ L.T
    phi = math.exp(-step / tau)
    srp_gm = m.srp_gm(MASS_KG)
    for _ in range(round(gap_s / step)):
        e_S = X[:, O.SRP_ERR].copy()
        X = m.propagate(X, step, np.zeros(3), srp_gm)  # e_S held through the step ...
        X[:, O.SRP_ERR] = phi * e_S + math.sqrt(1.0 - phi * phi) * (
            rng.normal(size=(RUNS, 3)) @ L.T
        )  # ... then the exact Gauss-Markov step
    e = X[:, :6] - est.x[:6]
    anees, lo, hi = _anees_inside(e, est.P[:6, :6])
    assert lo < anees < hi, (anees, lo, hi)
    s = _x0()[O.SC_R] / np.linalg.norm(_x0()[O.SC_R])
    sigma_along = math.sqrt(float(s @ est.P[O.SC_R, O.SC_R] @ s))
    a_c = srp_gm / float(_x0()[O.SC_R] @ _x0()[O.SC_R])
    assert 0.5 * a_c * gap_s**2 == pytest.approx(118.0, rel=0.1)  # the cannonball's drift
    assert 20.0 < sigma_along < 60.0, sigma_along
    # and the mean model carries the cannonball: the estimate moved ~118 m outward
    out = float(s @ (est.x[O.SC_R] - _filter(noise).peek(T0 + gap_s).x[O.SC_R]))
    assert out == pytest.approx(0.5 * a_c * gap_s**2, rel=0.02)
    assert abs(AU_M / np.linalg.norm(_x0()[O.SC_R]) - 1.0) < 0.2


@pytest.mark.slow
def test_a_burn_the_bus_cannot_power_keeps_the_ranging():
    """Issue 16: a wing string lost at 1 h (seed 11, awareness off) leaves the arrays short for
    the TCM's burn (~6290 s): the batteries reach their discharge limit, the truth's PPU makes
    83 % of the commanded thrust. Before, the orbit filter held the commanded thrust and gated
    every range/range-rate from the burn's first (75 in 3 h; the awareness then diagnosed a
    radiometric bias and excluded the ranging). Now the knowledge source reads the batteries at
    their limit and tells the filter, whose thrust error along the thrust takes the shortfall:
    nothing gated, the thrust error estimated within 3 sigma of the truth's."""
    from awareness.harness.runner import ESTIMATED, build
    from faults.spec import FaultSpec
    from sim.scenario import with_overrides

    scenario = with_overrides(default_scenario(), awareness={"enabled": False})
    faults = [FaultSpec("f", "wing_1", "array_string_loss", 3600.0, magnitude=0.5)]
    duration = 6900.0
    run = build(scenario, faults, seed=11, knowledge=ESTIMATED, duration_s=duration)
    run.start(duration)
    run.advance_to(round(duration / run.world.clock.dt_s))
    log = run.onboard.innovation_log()
    orbit = np.char.startswith(log["estimator"].astype(str), "orbit")
    ranging = orbit & (log["sensor_id"] == "radiometric")
    t_burn = run.world.clock.t_s - duration + 6300.0
    assert np.sum(ranging & (log["t_s"] > t_burn)) >= 9  # the burn is inside a pass
    assert not np.any(orbit & (log["reason"] == "gated"))
    supply = run.world._sep_supply_fraction  # the truth's (the harness may read it)
    assert 0.75 < supply < 0.9
    f = run.onboard.fsw.knowledge.orbit
    u = f._acc_i / np.linalg.norm(f._acc_i)
    est = f.estimate
    along = float(u @ est.x[O.THRUST_ERR])
    sd = math.sqrt(float(u @ est.P[O.THRUST_ERR, O.THRUST_ERR] @ u))
    assert abs(along - (supply - 1.0)) < 3.0 * sd, (along, supply, sd)


def test_the_knowledge_source_reads_a_starved_bus_in_the_battery_telemetry():
    """A pack whose current (less the SoC filter's sensor bias) is within 3 sigma of its
    discharge limit, or a pack all but empty while discharging, means the bus cannot power the
    SEP (sim.world: the shortfall comes off its share); a current below the limit does not."""
    from awareness.harness.runner import ESTIMATED, build
    from awareness.onboard.estimation.knowledge import EstimatedKnowledge
    from sim.scenario import with_overrides

    scenario = with_overrides(default_scenario(), awareness={"enabled": False})
    run = build(scenario, seed=1, knowledge=ESTIMATED, duration_s=60.0)
    ek = run.onboard.fsw.knowledge
    assert isinstance(ek, EstimatedKnowledge)
    limit = ek.design.battery.i_max_discharge_a
    assert not ek._sep_power_limited()  # no current read yet
    ek._currents = {"battery_current_1": -0.8 * limit, "battery_current_2": -0.8 * limit}
    assert not ek._sep_power_limited()
    ek._currents["battery_current_2"] = -(limit - 0.01)
    assert ek._sep_power_limited()
    ek._currents["battery_current_2"] = -0.8 * limit
    for p in ek.battery._packs:
        p.z = 0.005  # all but empty
    assert ek._sep_power_limited()
