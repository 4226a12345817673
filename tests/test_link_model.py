"""Tests of awareness.onboard.estimation.link: the C/N0 distribution (linearised, unscented, Monte
Carlo), the margin probability, the planned rate, and the Go-Back-N closed form with the
round-trip light time against a packet-level simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from awareness.onboard.estimation import link as L
from sim.models import comms as C
from sim.models import quaternion as Q

LINK = C.LinkParams()  # the paper's link (sec:experiments), turbo r=1/2 code
THETA3 = LINK.tx_antenna.half_power_beamwidth_rad  # 6.47 deg, SMAD eq. 13-20
C_LOSS = 12.0 / THETA3**2  # SMAD eq. 13-21: L_p = c theta^2 [dB], c in dB/rad^2
RANGE_M = 1.496e11
BORE_B = np.array([0.0, 0.0, 1.0])
NO_PARAMS = L.LinkUncertainty(0.0, 0.0, 0.0, 0.0)
FRAME = C.CCSDS_FRAME_BITS


def _dists(sigma, target_b=None, uncertainty=None, n=20_000, seed=1):
    rng = np.random.default_rng(seed)
    return {
        m: L.cn0_distribution(
            LINK, RANGE_M, sigma, BORE_B, target_b, uncertainty, m, n_samples=n, rng=rng
        )
        for m in L.METHODS
    }


def _tilted(angle_rad):
    return np.array([math.sin(angle_rad), 0.0, math.cos(angle_rad)])


# ---------------------------------------------------------------------------------------------
# C/N0 distribution
# ---------------------------------------------------------------------------------------------


def test_linear_mean_is_the_comms_link_budget_at_the_mean_off_axis_angle():
    # The model's C/N0 = nominal - pointing loss + deviations is sim.models.comms'
    # eq:carrier-to-noise at the mean off-axis angle (1 deg here) with no deviation.
    d = L.cn0_distribution(LINK, RANGE_M, 1e-4, BORE_B, _tilted(math.radians(1.0)), NO_PARAMS)
    ref = C.carrier_to_noise_dbhz(LINK, RANGE_M, math.radians(1.0))
    assert d.mean_dbhz == pytest.approx(ref, abs=1e-9)
    assert d.mean_off_axis_rad == pytest.approx(math.radians(1.0), abs=1e-12)
    assert d.nominal_cn0_dbhz == pytest.approx(C.nominal_cn0_dbhz(LINK, RANGE_M), abs=1e-12)


def test_linear_sigma_from_the_analytic_partial_and_the_parameters():
    # Mispointed by theta0 = 1 deg, sigma 0.1 deg per axis: sigma_Lp = 24 theta0 / theta3^2 *
    # sigma (SMAD eq. 13-21 differentiated; the deflection along the mispointing has variance
    # sigma^2); plus the four parameter variances.
    theta0, sig = math.radians(1.0), math.radians(0.1)
    unc = L.LinkUncertainty()
    d = L.cn0_distribution(LINK, RANGE_M, sig, BORE_B, _tilted(theta0), unc)
    slope = 24.0 * theta0 / THETA3**2
    assert d.std_dbhz == pytest.approx(math.sqrt((slope * sig) ** 2 + unc.var_db2), rel=1e-9)
    # on target the partial is zero: only the parameters remain
    d0 = L.cn0_distribution(LINK, RANGE_M, sig, BORE_B, None, unc)
    assert d0.std_dbhz == pytest.approx(math.sqrt(unc.var_db2), rel=1e-12)


def test_off_boresight_cov_projects_on_the_plane_perpendicular_to_the_boresight():
    # Boresight +z: a rotation about x tilts it along -y, about y along +x, about z not at all;
    # so P_perp has eigenvalues {P_xx, P_yy} and trace P_xx + P_yy whatever P_zz.
    for pzz in (1e-8, 1e-2):
        P = np.diag([4e-6, 1e-6, pzz])
        Pp = L.off_boresight_cov(P, BORE_B)
        assert np.sort(np.linalg.eigvalsh(Pp)) == pytest.approx([1e-6, 4e-6], rel=1e-12)
    # a rotated frame: the same physical covariance seen with the boresight along (1,1,1)/sqrt 3
    R = Q.to_matrix(Q.from_rotvec(np.array([0.3, -0.2, 0.5])))
    Pp2 = L.off_boresight_cov(R @ np.diag([4e-6, 1e-6, 1e-2]) @ R.T, R @ BORE_B)
    assert np.sort(np.linalg.eigvalsh(Pp2)) == pytest.approx([1e-6, 4e-6], rel=1e-9)


def test_off_axis_angle_uses_the_toolkit_rotation_convention():
    # R(phi) b from scipy's from_rotvec equals sim.models.quaternion's exp map (q_true = q_est (x)
    # exp(phi_b), boresight R(phi_b) b in the estimated body axes).
    rng = np.random.default_rng(3)
    phi = rng.normal(0.0, 0.2, (20, 3))
    t = _tilted(0.1)
    got = L._off_axis_rad(phi, BORE_B, t)
    for k in range(20):
        bb = Q.rotate(Q.from_rotvec(phi[k]), BORE_B)
        assert got[k] == pytest.approx(math.acos(np.clip(bb @ t, -1, 1)), abs=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("sigma_deg", "target_deg", "uncertainty"),
    [
        (0.05, None, None),  # on target, star-tracker-class knowledge, default dB uncertainty
        # mispointed 1 deg, pointing only: the linear regime of L_p, where the mean loss the
        # linearisation misses, c tr(P_perp), is sigma / theta0 = 1 % of the spread
        (0.01, 1.0, NO_PARAMS),
        (0.1, 1.0, None),
    ],
)
def test_three_methods_agree_when_the_uncertainty_is_small(sigma_deg, target_deg, uncertainty):
    target = None if target_deg is None else _tilted(math.radians(target_deg))
    d = _dists(math.radians(sigma_deg), target, uncertainty)
    ref = d["monte_carlo"]  # sampling error of its std: 1/sqrt(2 n) = 0.5 %
    for m in ("linear", "unscented"):
        assert abs(d[m].mean_dbhz - ref.mean_dbhz) < 0.03 * ref.std_dbhz, m
        assert d[m].std_dbhz == pytest.approx(ref.std_dbhz, rel=0.03), m
        assert d[m].quantile(0.01) == pytest.approx(ref.quantile(0.01), abs=0.05 * ref.std_dbhz)


@pytest.mark.slow
def test_methods_diverge_as_stated_when_the_pointing_uncertainty_is_large():
    # On target, isotropic sigma = theta3 / 4 per axis, no parameter uncertainty. Pointing loss
    # c theta^2 with theta^2 ~ exponential of mean 2 sigma^2 (Rayleigh): mean loss 2 c sigma^2 =
    # 1.5 dB, std 2 c sigma^2 = 1.5 dB (far below the 38 dB floor, P ~ exp(-25)).
    sig = THETA3 / 4.0
    csig2 = C_LOSS * sig**2  # 0.75 dB
    d = _dists(sig, None, NO_PARAMS, n=40_000)
    lin, ut, mc = d["linear"], d["unscented"], d["monte_carlo"]
    nominal = lin.nominal_cn0_dbhz
    se = mc.std_dbhz / math.sqrt(40_000)
    # Monte Carlo: the Rayleigh reference
    assert nominal - mc.mean_dbhz == pytest.approx(2 * csig2, abs=4 * se + 0.01)
    assert mc.std_dbhz == pytest.approx(2 * csig2, rel=0.03)
    # linearised: no pointing loss at all (zero partial on target): mean too high by c tr(P_perp)
    assert lin.mean_dbhz == nominal and lin.std_dbhz == 0.0
    # unscented: the mean exactly (a quadratic), the spread sqrt(2) too small: variance
    # 2 c^2 (l1^2 + l2^2 - l1 l2) = 2 c^2 sigma^4 against the true 4 c^2 sigma^4
    assert nominal - ut.mean_dbhz == pytest.approx(2 * csig2, rel=1e-9)
    assert ut.std_dbhz == pytest.approx(math.sqrt(2) * csig2, rel=1e-9)
    assert ut.std_dbhz**2 == pytest.approx(0.5 * mc.std_dbhz**2, rel=0.06)
    # the lower tail the planner flies on: Gaussian quantiles are too optimistic
    assert lin.quantile(0.01) > ut.quantile(0.01) > mc.quantile(0.01) + 1.0


@pytest.mark.slow
def test_unscented_spread_is_exact_for_a_one_axis_error():
    # l2 -> 0: 2 c^2 (l1^2 + l2^2 - l1 l2) = 2 c^2 l1^2, the true variance of c u^2.
    sig = THETA3 / 4.0
    P = np.diag([sig**2, 1e-14, 1e-14])
    d = _dists(P, None, NO_PARAMS, n=40_000)
    assert d["unscented"].std_dbhz == pytest.approx(math.sqrt(2) * C_LOSS * sig**2, rel=1e-6)
    assert d["unscented"].std_dbhz == pytest.approx(d["monte_carlo"].std_dbhz, rel=0.03)


def test_monte_carlo_is_reproducible_and_read_only():
    a = _dists(0.01, n=500, seed=7)["monte_carlo"]
    b = _dists(0.01, n=500, seed=7)["monte_carlo"]
    assert np.array_equal(a.samples_dbhz, b.samples_dbhz)
    with pytest.raises(ValueError):
        a.samples_dbhz[0] = 0.0


# ---------------------------------------------------------------------------------------------
# Margin probability and the planned rate
# ---------------------------------------------------------------------------------------------


def test_margin_probability_gaussian_reference_values():
    d = L.Cn0Distribution.gaussian(50.0, 1.0)
    req = 1.0
    r0 = 10 ** ((50.0 - req) / 10)  # mean margin 0
    assert L.margin_probability(d, r0, req) == pytest.approx(0.5, abs=1e-12)
    # mean margin +1 sigma: Phi(1) = 0.8413447461 (standard normal table)
    r1 = 10 ** ((49.0 - req) / 10)
    assert L.margin_probability(d, r1, req) == pytest.approx(0.8413447461, abs=1e-9)


def test_margin_probability_is_monotone_in_rate():
    rates = np.geomspace(1e3, 1e6, 60)
    mc = _dists(math.radians(0.5), n=4000)["monte_carlo"]
    for d in (L.Cn0Distribution.gaussian(50.0, 1.0), mc):
        p = [L.margin_probability(d, r, LINK.required_eb_n0_db) for r in rates]
        assert np.all(np.diff(p) <= 0.0)
        assert p[0] > 0.99 and p[-1] < 0.01


def test_planned_rate_by_hand_on_a_gaussian():
    # C/N0 ~ N(50, 1) dB-Hz, required Eb/N0 1.0 dB (turbo code at FER 1e-4, CCSDS 130.1-G-3),
    # p = 0.99: z_0.99 = 2.326347874 (table), 10 log10 R = 50 - 2.326347874 - 1.0 = 46.673652,
    # R = 46 490.6 bps.
    d = L.Cn0Distribution.gaussian(50.0, 1.0)
    kw = {"frame_bits": FRAME, "rtt_s": 0.0, "window": 1}
    plan = L.plan_downlink_rate(d, LINK, p_required=0.99, **kw)
    assert LINK.required_eb_n0_db == pytest.approx(1.0, abs=1e-9)
    assert plan.rate_bps == pytest.approx(46_490.6, rel=1e-5)
    assert plan.p_margin == pytest.approx(0.99, abs=1e-9)
    cand = [1e4, 3e4, 4.6e4, 4.7e4, 1e5]
    assert L.plan_downlink_rate(d, LINK, candidates_bps=cand, **kw).rate_bps == 4.6e4
    # closed link: no rate closes at 99 %
    weak = L.Cn0Distribution.gaussian(5.0, 1.0)
    closed = L.plan_downlink_rate(weak, LINK, **kw)
    assert closed.rate_bps == 0.0 and closed.expected_throughput_bps == 0.0


def test_planned_rate_on_monte_carlo_holds_the_probability():
    mc = _dists(math.radians(1.0), n=5000)["monte_carlo"]
    kw = {"frame_bits": FRAME, "rtt_s": 0.0, "window": 1}
    plan = L.plan_downlink_rate(mc, LINK, p_required=0.95, **kw)
    frac = np.mean(mc.samples_dbhz - 10 * math.log10(plan.rate_bps) >= LINK.required_eb_n0_db)
    assert frac >= 0.95
    # and no higher rate does (up to one sample)
    frac_up = np.mean(
        mc.samples_dbhz - 10 * math.log10(plan.rate_bps * 1.001) >= LINK.required_eb_n0_db
    )
    assert frac_up < 0.95 + 1.0 / 5000


def test_throughput_plan_matches_a_continuous_optimiser():
    # Maximise E[R eta] over log R by scipy's bounded Brent (RTT 0, eta = 1 - FER: unimodal); the
    # 0.1 dB grid optimum must lie within one step of it and carry its throughput less 1 %. (With
    # a window shorter than the pipe, E[R eta] is a saw-tooth in R, through ceil(RTT / T_f): the
    # reason the planner searches a grid.)
    d = L.Cn0Distribution.gaussian(55.0, 1.0)
    kw = {"frame_bits": FRAME, "rtt_s": 0.0, "window": 1}

    def neg(x_db):
        return -L.gbn_throughput_distribution(d, 10 ** (x_db / 10), LINK.code, **kw).mean_bps

    best = minimize_scalar(neg, bounds=(40.0, 56.0), method="bounded", options={"xatol": 1e-4})
    plan = L.plan_downlink_rate(d, LINK, objective="throughput", **kw)
    assert 10 * math.log10(plan.rate_bps) == pytest.approx(best.x, abs=0.1)
    assert plan.expected_throughput_bps >= 0.99 * -best.fun
    # it flies above the 99 % rate: some frame errors pay for a higher rate
    margin = L.plan_downlink_rate(d, LINK, **kw)
    assert plan.rate_bps > margin.rate_bps


# ---------------------------------------------------------------------------------------------
# Go-Back-N: closed form
# ---------------------------------------------------------------------------------------------


def test_fer_array_matches_the_comms_curve():
    x = np.linspace(-2.0, 6.0, 81)
    for code in C.NAMED_CODES.values():
        assert L._fer(x, code) == pytest.approx([code.fer(v) for v in x], rel=1e-12, abs=1e-300)


def test_pipe_frames_and_light_time():
    # 1 au round trip: 2 * 149597870700 / 299792458 = 998.0096 s (IAU 2012 au, SI c)
    assert L.round_trip_light_time_s(149_597_870_700.0) == pytest.approx(998.0095677, abs=1e-6)
    assert L.pipe_frames(8920.0, 8920, 0.0) == 1  # feedback at the end of the frame
    assert L.pipe_frames(8920.0, 8920, 100.0) == 101  # exactly 100 frame times
    assert L.pipe_frames(8920.0, 8920, 100.2) == 102  # acted on at the next frame boundary


@pytest.mark.parametrize("p_ack", [0.0, 1e-3, 0.2])
@pytest.mark.parametrize("fer", [1e-5, 1e-3, 0.1, 0.5, 0.9])
def test_closed_form_reduces_to_the_paper_when_the_window_covers_the_round_trip(fer, p_ack):
    # eq:arq-data-rate (sim.models.comms.go_back_n_rate_bps) with N = beta, at the C/N0 that
    # gives this FER at the rate.
    rate = 8920.0
    for rtt, window in ((0.0, 1), (2.5, 4), (2.5, 50), (100.0, 101), (100.0, 500)):
        beta = L.pipe_frames(rate, FRAME, rtt)
        cn0 = C.eb_n0_for_fer_db(fer, LINK.code) + 10 * math.log10(rate)
        paper = C.go_back_n_rate_bps(rate, cn0, beta, p_ack, LINK.code)
        ours = L.go_back_n_throughput_bps(rate, LINK.code.fer(cn0 - 10 * math.log10(rate)),
                                          FRAME, rtt, window, p_ack)  # fmt: skip
        assert ours == pytest.approx(paper, rel=1e-9)


def test_closed_form_limits():
    # no error: W'/beta frames per slot; all lost: nothing; RTT 0 (beta = 1): eta = 1 - FER,
    # stop-and-wait with immediate feedback (Bertsekas & Gallager 1992, sec. 2.4.1).
    assert L.go_back_n_efficiency(0.0, 7, 101) == pytest.approx(7 / 101, rel=1e-12)
    assert L.go_back_n_efficiency(0.0, 500, 101) == pytest.approx(1.0, rel=1e-12)
    assert L.go_back_n_efficiency(1.0, 7, 101) == 0.0
    assert L.go_back_n_efficiency(0.3, 9, 1) == pytest.approx(0.7, rel=1e-12)
    # continuous at FER -> 0 (no 0/0 in the window-limited form)
    assert L.go_back_n_efficiency(1e-15, 7, 101) == pytest.approx(7 / 101, rel=1e-9)
    # non-increasing in FER, and in the pipe
    f = np.linspace(0.0, 1.0, 101)
    assert np.all(np.diff(L.go_back_n_efficiency(f, 7, 101)) <= 0.0)
    assert np.all(np.diff(L.go_back_n_efficiency(0.1, 7, np.arange(1, 300))) <= 0.0)


# ---------------------------------------------------------------------------------------------
# Go-Back-N: packet-level simulation against the closed form
# ---------------------------------------------------------------------------------------------

#: (rtt_s, window): no round trip (beta = 1, stop-and-wait), short round trip (beta = 4 <= W, the
#: paper's regime), long round trip with a window shorter than the pipe (beta = 101 > W = 7), and
#: long with a window covering it.
GBN_CONFIGS = ((0.0, 1), (2.5, 7), (100.0, 7), (100.0, 127))
GBN_FERS = (1e-5, 1e-4, 1e-3, 1e-2, 0.1, 0.3, 0.5)
GBN_RATE = 8920.0  # bps: one 8920-bit frame a second, so beta - 1 is the RTT in seconds
N_SLOTS = 1_000_000


@pytest.mark.slow
@pytest.mark.parametrize(("rtt_s", "window"), GBN_CONFIGS)
def test_closed_form_agrees_with_the_packet_simulation(rtt_s, window):
    # A sweep of C/N0 at the held rate, so of FER from 1e-5 to 0.5 on the turbo code's curve.
    # Interval: batch means (20 batches), Bonferroni over the 28 cases at family level 1e-3.
    rng = np.random.default_rng(20240101)
    conf = 1.0 - 1e-3 / (len(GBN_CONFIGS) * len(GBN_FERS))
    for fer_target in GBN_FERS:
        cn0 = C.eb_n0_for_fer_db(fer_target, LINK.code) + 10 * math.log10(GBN_RATE)
        fer = LINK.code.fer(cn0 - 10 * math.log10(GBN_RATE))
        closed = L.go_back_n_throughput_bps(GBN_RATE, fer, FRAME, rtt_s, window)
        sim = L.simulate_go_back_n(rng, fer, GBN_RATE, FRAME, rtt_s, window, n_frames=N_SLOTS)
        lo, hi = sim.interval_bps(conf)
        assert lo <= closed <= hi, (fer, closed, sim.delivered_bps, lo, hi)
        assert sim.delivered_frames <= sim.transmissions <= N_SLOTS
        if fer >= 1e-2 and rtt_s == 100.0 and window == 7:
            # the paper's equation with N = the window has no round trip: far outside
            paper = C.go_back_n_rate_bps(GBN_RATE, cn0, window, 0.0, LINK.code)
            assert paper > hi * 1.5


@pytest.mark.slow
def test_packet_simulation_with_lost_acknowledgements():
    rng = np.random.default_rng(5)
    for rtt_s, window in GBN_CONFIGS:
        closed = L.go_back_n_throughput_bps(GBN_RATE, 0.05, FRAME, rtt_s, window, p_ack=0.05)
        sim = L.simulate_go_back_n(
            rng, 0.05, GBN_RATE, FRAME, rtt_s, window, n_frames=N_SLOTS, p_ack=0.05
        )
        lo, hi = sim.interval_bps(1.0 - 1e-3 / len(GBN_CONFIGS))
        assert lo <= closed <= hi


def test_packet_simulation_exact_without_errors():
    # Error-free: bursts of W frames every beta slots, exactly, over a whole number of bursts.
    rng = np.random.default_rng(0)
    sim = L.simulate_go_back_n(rng, 0.0, GBN_RATE, FRAME, 100.0, 7, n_frames=101 * 50)
    assert sim.delivered_frames == 7 * 50 and sim.go_backs == 0
    assert sim.delivered_bps == pytest.approx(GBN_RATE * 7 / 101, rel=1e-12)
    full = L.simulate_go_back_n(rng, 0.0, GBN_RATE, FRAME, 100.0, 127, duration_s=5000.0)
    assert full.n_slots == 5000 and full.efficiency == 1.0
    dead = L.simulate_go_back_n(rng, 1.0, GBN_RATE, FRAME, 2.5, 7, n_frames=1000)
    assert dead.delivered_frames == 0 and dead.delivered_bps == 0.0


def test_packet_simulation_is_reproducible():
    a = L.simulate_go_back_n(np.random.default_rng(9), 0.2, GBN_RATE, FRAME, 10.0, 7, n_frames=5000)
    b = L.simulate_go_back_n(np.random.default_rng(9), 0.2, GBN_RATE, FRAME, 10.0, 7, n_frames=5000)
    assert a == b


# ---------------------------------------------------------------------------------------------
# Throughput distribution
# ---------------------------------------------------------------------------------------------


def test_throughput_distribution_deterministic_and_quantiles():
    rate, kw = 2e5, {"frame_bits": FRAME, "rtt_s": 30.0, "window": 7}
    cn0 = C.eb_n0_for_fer_db(0.05, LINK.code) + 10 * math.log10(rate)
    point = L.gbn_throughput_distribution(
        L.Cn0Distribution.gaussian(cn0, 0.0), rate, LINK.code, **kw
    )
    assert (
        point.mean_bps == pytest.approx(L.go_back_n_throughput_bps(rate, 0.05, **kw), rel=1e-9)
        and point.std_bps == 0.0
    )
    d = L.Cn0Distribution.gaussian(cn0, 0.5)
    td = L.gbn_throughput_distribution(d, rate, LINK.code, **kw)
    # the median maps the C/N0 median (monotone map), and the mean lies below the error-free cap
    assert td.quantile(0.5) == pytest.approx(point.mean_bps, rel=1e-9)
    assert td.quantile(0.05) < td.quantile(0.5) < td.quantile(0.95)
    assert 0.0 < td.mean_bps < rate * 7 / td.pipe


@pytest.mark.slow
def test_throughput_quadrature_agrees_with_monte_carlo_samples():
    # The Gaussian quadrature of E[R_eff] against the mean over 20 000 samples of that Gaussian.
    rate, kw = 1e5, {"frame_bits": FRAME, "rtt_s": 0.5, "window": 15}
    mu = C.eb_n0_for_fer_db(1e-2, LINK.code) + 10 * math.log10(rate)
    rng = np.random.default_rng(11)
    x = rng.normal(mu, 0.3, 20_000)
    mc = L.Cn0Distribution("monte_carlo", float(x.mean()), float(x.std(ddof=1)), x)
    g = L.gbn_throughput_distribution(L.Cn0Distribution.gaussian(mu, 0.3), rate, LINK.code, **kw)
    s = L.gbn_throughput_distribution(mc, rate, LINK.code, **kw)
    assert g.mean_bps == pytest.approx(s.mean_bps, abs=4 * s.std_bps / math.sqrt(x.size))
    assert g.std_bps == pytest.approx(s.std_bps, rel=0.05)
    assert s.samples_bps.shape == x.shape


# ---------------------------------------------------------------------------------------------
# Bad inputs
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"range_m": -1.0}, "range_m"),
        ({"range_m": math.nan}, "range_m"),
        ({"attitude_cov_b": np.diag([1e-6, -1e-6, 1e-6])}, "attitude_cov_b"),
        (
            {"attitude_cov_b": np.array([[1e-6, 1e-7, 0], [0, 1e-6, 0], [0, 0, 1e-6]])},
            "attitude_cov_b",
        ),
        ({"attitude_cov_b": np.full((3, 3), math.nan)}, "attitude_cov_b"),
        ({"attitude_cov_b": -0.1}, "attitude_cov_b"),
        ({"attitude_cov_b": np.eye(2)}, "attitude_cov_b"),
        ({"boresight_b": np.zeros(3)}, "boresight_b"),
        ({"target_b": [math.nan, 0.0, 1.0]}, "target_b"),
        ({"method": "sigma"}, "method"),
        ({"method": "monte_carlo", "rng": None}, "rng"),
        ({"method": "monte_carlo", "n_samples": 1}, "n_samples"),
    ],
)
def test_cn0_distribution_bad_inputs_name_the_argument(kwargs, name):
    args = {
        "link": LINK,
        "range_m": RANGE_M,
        "attitude_cov_b": 1e-3,
        "boresight_b": BORE_B,
        "rng": np.random.default_rng(0),
    }
    with pytest.raises(ValueError, match=name):
        L.cn0_distribution(**{**args, **kwargs})


def test_gbn_bad_inputs_name_the_argument():
    rng = np.random.default_rng(0)
    sim = {"rng": rng, "fer": 0.1, "rate_bps": 1e3, "frame_bits": FRAME, "rtt_s": 1.0, "window": 7}
    for bad, name in (
        ({"fer": 1.5}, "fer"),
        ({"fer": -0.1}, "fer"),
        ({"fer": math.nan}, "fer"),
        ({"rate_bps": math.nan}, "rate_bps"),
        ({"rtt_s": -1.0}, "rtt_s"),
        ({"window": 0}, "window"),
        ({"p_ack": 1.0}, "p_ack"),
        ({"rng": 3}, "rng"),
    ):
        with pytest.raises(ValueError, match=name):
            L.simulate_go_back_n(**{**sim, **bad}, n_frames=100)
    with pytest.raises(ValueError, match="n_frames"):
        L.simulate_go_back_n(**sim, n_frames=100, duration_s=1.0)
    for f in (1.5, math.nan, [0.1, -0.2]):
        with pytest.raises(ValueError, match="fer"):
            L.go_back_n_efficiency(f, 7, 10)
    d = L.Cn0Distribution.gaussian(50.0, 1.0)
    with pytest.raises(ValueError, match="rate_bps"):
        L.margin_probability(d, -1.0, 1.0)
    with pytest.raises(ValueError, match="required_eb_n0_db"):
        L.margin_probability(d, 1e3, math.nan)
    with pytest.raises(ValueError, match="p_required"):
        L.plan_downlink_rate(d, LINK, frame_bits=FRAME, rtt_s=0.0, window=1, p_required=1.0)
    with pytest.raises(ValueError, match="std_dbhz"):
        L.Cn0Distribution.gaussian(50.0, math.nan)
    with pytest.raises(ValueError, match="sigma_g_over_t_db"):
        L.LinkUncertainty(sigma_g_over_t_db=-0.1)
