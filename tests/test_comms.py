"""Tests of sim.models.comms: link budget, antenna pattern, FER curves, Go-Back-N ARQ, and the
planned-rate / true-FER split (rate from the predicted link, frame errors from the true one)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from sim.models import comms
from sim.models.comms import (
    CONCATENATED_RS_CONV_R12,
    NAMED_CODES,
    PAPER_PRINTED_BEAMWIDTH_RAD,
    REQUIRED_EB_N0_TOLERANCE_DB,
    TURBO_R12_K8920,
    AntennaPattern,
    FrameErrorCurve,
    LinkParams,
)
from sim.models.constants import BOLTZMANN_DBW_K_HZ

R_1AU_M = 1.496e11  # the brief's rounded 1 au
CODES = (TURBO_R12_K8920, CONCATENATED_RS_CONV_R12)


# ---------------------------------------------------------------------------------------------
# (1) Reference values
# ---------------------------------------------------------------------------------------------


def test_db_undb_reference():
    # 10 log10(2) = 3.0103; 10 log10(50) = 16.9897; 10**(-3/10) = 0.501187.
    assert comms.db(2.0) == pytest.approx(3.010299957, abs=1e-9)
    assert comms.db(50.0) == pytest.approx(16.98970004, abs=1e-8)
    assert comms.undb(-3.0) == pytest.approx(0.5011872336, abs=1e-10)


def test_free_space_loss_reference():
    # Hand calculation, SMAD eq. 13-13, L = 20 log10(4 pi d f / c):
    # (a) GEO-like link, d = 3.6e7 m, f = 12 GHz:
    #     4 pi * 3.6e7 * 1.2e10 / 299792458 = 1.81083e10 -> 20 log10 = 205.158 dB.
    assert comms.free_space_loss_db(3.6e7, 12e9) == pytest.approx(205.158, abs=1e-3)
    # (b) d = 1.496e11 m, f = 8.45 GHz: 4 pi d f / c = 5.29880e13 -> 274.4835 dB.
    assert comms.free_space_loss_db(R_1AU_M, 8.45e9) == pytest.approx(274.4835, abs=1e-4)
    # (c) d = c / (4 pi f) is the unit-loss distance: 0 dB exactly.
    f = 1e9
    assert comms.free_space_loss_db(299792458.0 / (4 * math.pi * f), f) == pytest.approx(
        0.0, abs=1e-12
    )


def test_paper_link_budget_hand_worked():
    # The paper's link (sec:experiments), on axis, at d = 1.496e11 m, DSN 34 m BWG G/T 54.2 dB/K,
    # atmospheric 0.3 dB, polarization 0.2 dB:
    #   EIRP  = 10 log10(50) + 28.1 - 1        = 16.9897 + 27.1      = 44.0897 dBW
    #   FSL   = 20 log10(4 pi 1.496e11 8.45e9 / 299792458)
    #         = 20 log10(5.298799e13)                                = 274.4835 dB
    #   L     = 274.4835 + 0 (pointing) + 0.3 + 0.2                  = 274.9835 dB
    #   C/N0  = EIRP + G/T - L - k = 44.0897 + 54.2 - 274.9835 + 228.5992 = 51.9053 dB-Hz
    #   (eq:carrier-to-noise; with the paper's rounded k = -228.6 it is 51.9062)
    # eq:data-rate with the required Eb/N0 read off the turbo curve at FER 1e-4 (1.0 dB,
    # CCSDS 130.1-G-3) and M = 3 dB:
    #   Rb = 51.9053 - 1.0 - 3 = 47.9053 dB-Hz -> 10**4.79053 = 61 737 bps
    # (The paper's 4.2 dB would give 44.7053 dB-Hz = 29 548 bps: a 6.2 dB margin on this code.)
    p = LinkParams()
    assert comms.eirp_dbw(p) == pytest.approx(44.0897, abs=1e-4)
    cn0 = comms.carrier_to_noise_dbhz(p, R_1AU_M, 0.0)
    assert cn0 == pytest.approx(51.9053, abs=0.01)
    assert p.required_eb_n0_db == pytest.approx(1.0, abs=1e-12)
    rb = comms.data_rate_bps(p, cn0)
    assert comms.db(rb) == pytest.approx(47.9053, abs=0.01)
    assert rb == pytest.approx(61737.0, rel=3e-3)  # 0.01 dB = 0.23 %
    assert comms.planned_rate_bps(p, cn0) == rb


def test_antenna_reference_values():
    # SMAD eq. 13-20, G = 27000 / theta_deg^2:
    #   28.1 dBi -> theta = sqrt(27000 / 10**2.81) = sqrt(41.817) = 6.4667 deg
    #   0.1 deg  -> G = 10 log10(27000 / 0.01) = 64.314 dBi
    assert math.degrees(comms.beamwidth_from_gain_rad(28.1)) == pytest.approx(6.4667, abs=1e-4)
    assert comms.gain_from_beamwidth_dbi(PAPER_PRINTED_BEAMWIDTH_RAD) == pytest.approx(
        64.314, abs=1e-3
    )
    default = AntennaPattern(28.1)
    assert default.half_power_beamwidth_rad == pytest.approx(comms.beamwidth_from_gain_rad(28.1))
    printed = AntennaPattern(28.1, PAPER_PRINTED_BEAMWIDTH_RAD)
    assert math.degrees(printed.half_power_beamwidth_rad) == pytest.approx(0.1)


@pytest.mark.parametrize("pattern", [AntennaPattern(28.1), AntennaPattern(28.1, math.radians(0.1))])
def test_pointing_loss_half_beamwidth_is_3db(pattern):
    # SMAD eq. 13-21: L = 12 (e / theta_3dB)^2; at e = theta_3dB / 2, L = 12 / 4 = 3 dB.
    half = pattern.half_power_beamwidth_rad / 2
    assert comms.pointing_loss_db(half, pattern) == pytest.approx(3.0, abs=1e-12)
    assert comms.gain_db(half, pattern) == pytest.approx(25.1, abs=1e-12)
    assert comms.pointing_loss_db(0.0, pattern) == 0.0


def test_pointing_loss_floor():
    # Far off axis the gain sits on the -10 dBi floor: loss = 28.1 - (-10) = 38.1 dB, finite.
    pat = AntennaPattern(28.1)
    assert comms.pointing_loss_db(math.pi, pat) == pytest.approx(38.1)
    assert comms.gain_db(math.radians(90), pat) == pytest.approx(-10.0)


@pytest.mark.parametrize("code", CODES)
def test_fer_curve_through_source_points(code):
    for x, p in code.points:
        assert comms.fer_curve(x, code) == pytest.approx(p, rel=1e-9)
        assert comms.eb_n0_for_fer_db(p, code) == pytest.approx(x, abs=1e-9)


def test_turbo_fer_anchor():
    # Brief / CCSDS 130.1-G-3: turbo r=1/2, k=8920 reaches FER 1e-4 near Eb/N0 = 1.0 dB, and the
    # rate-1/2 binary-input capacity limit is 0.19 dB: the waterfall must lie above it.
    assert comms.eb_n0_for_fer_db(1e-4, TURBO_R12_K8920) == pytest.approx(1.0, abs=1e-9)
    assert comms.fer_curve(0.19, TURBO_R12_K8920) > 0.5
    # The turbo code beats the concatenated code by ~1.5 dB at FER 1e-4.
    assert comms.eb_n0_for_fer_db(1e-4, CONCATENATED_RS_CONV_R12) - 1.0 == pytest.approx(1.5)


def test_arq_limits_reference():
    # eq:arq-data-rate with f = 0 and P_ack = 0: R_eff = R_b / (1 + N*0/1) = R_b.
    rb = 1e4
    high_cn0 = 60.0  # Eb/N0 = 20 dB: FER = 0 to double precision for both codes
    assert comms.fer_curve(20.0, TURBO_R12_K8920) == 0.0
    for n in (1, 7, 1000):
        assert comms.go_back_n_rate_bps(rb, high_cn0, n, 0.0, TURBO_R12_K8920) == rb
    # Hand: P_ack = 0.1, f = 0, N = 4: s = 0.9; R_eff = Rb / (1 + 4*0.1/0.9) = Rb / 1.4444 = 0.6923 Rb
    assert comms.go_back_n_rate_bps(rb, high_cn0, 4, 0.1, TURBO_R12_K8920) == pytest.approx(
        rb * 0.9 / (0.9 + 4 * 0.1)
    )
    # f at its own mu (FER = 1/2), P_ack = 0, N = 1: R_eff = Rb / (1 + 0.5/0.5) = Rb / 2.
    cn0_mid = TURBO_R12_K8920.mu_db + comms.db(rb)
    assert comms.go_back_n_rate_bps(rb, cn0_mid, 1, 0.0, TURBO_R12_K8920) == pytest.approx(rb / 2)
    # Link closed or FER = 1: 0.0.
    assert comms.go_back_n_rate_bps(0.0, 50.0, 1, 0.0, TURBO_R12_K8920) == 0.0
    assert comms.go_back_n_rate_bps(rb, comms.db(rb) - 20.0, 1, 0.0, TURBO_R12_K8920) == 0.0


def test_required_eb_n0_comes_from_the_code_curve():
    # Read off the chosen code's curve at the target FER (CCSDS 130.1-G-3 points):
    # turbo r=1/2 k=8920: FER 1e-4 at 1.0 dB, FER 1e-1 at 0.7 dB; RS(255,223)+conv: 2.5 / 2.0 dB.
    assert LinkParams().required_eb_n0_db == pytest.approx(1.0, abs=1e-12)
    assert LinkParams(target_fer=1e-1).required_eb_n0_db == pytest.approx(0.7, abs=1e-12)
    conc = LinkParams(code=CONCATENATED_RS_CONV_R12)
    assert conc.required_eb_n0_db == pytest.approx(2.5, abs=1e-12)
    assert LinkParams(code=CONCATENATED_RS_CONV_R12, target_fer=0.1).required_eb_n0_db == (
        pytest.approx(2.0, abs=1e-12)
    )
    # A given value is kept when it agrees with the curve (within the read-off accuracy above it).
    assert LinkParams(required_eb_n0_db=1.05).required_eb_n0_db == 1.05
    assert LinkParams(required_eb_n0_db=1.0 + REQUIRED_EB_N0_TOLERANCE_DB).required_eb_n0_db == (
        pytest.approx(1.1)
    )
    # The paper's 4.2 dB with the turbo curve (a 3.2 dB hidden margin) and anything optimistic
    # (FER above the target at the threshold) are rejected, naming the field.
    for bad in (4.2, 0.95, 1.0 + REQUIRED_EB_N0_TOLERANCE_DB + 1e-6):
        with pytest.raises(ValueError, match="required_eb_n0_db"):
            LinkParams(required_eb_n0_db=bad)
    # The paper's 4.2 dB pairs with no named code at any usable FER (1e-4 to 1e-1): both curves
    # are far below FER 1e-4 there (turbo: Q(29.7) ~ 1e-194; concatenated: Q(12.0) ~ 1e-33).
    for code in NAMED_CODES.values():
        assert code.fer(4.2) < 1e-30


def test_named_codes():
    assert NAMED_CODES["turbo_r12_k8920"] is TURBO_R12_K8920
    assert NAMED_CODES["rs255_conv_r12"] is CONCATENATED_RS_CONV_R12
    for name, code in NAMED_CODES.items():
        assert comms.code_by_name(name) is code
    with pytest.raises(ValueError, match="code must be one of"):
        comms.code_by_name("ldpc_r12")
    with pytest.raises(TypeError):
        NAMED_CODES["x"] = TURBO_R12_K8920  # read-only mapping


def test_coding_gain_is_derived_from_the_code():
    # Uncoded BPSK: a 1-bit frame is one bit, BER 1e-5 at 9.588 dB (Proakis; "9.6 dB at 1e-5").
    assert comms.uncoded_bpsk_eb_n0_for_fer_db(1e-5, 1) == pytest.approx(9.588, abs=1e-3)
    # Round trip with the exact uncoded FER, 8920-bit frames.
    for fer in (1e-1, 1e-4):
        x = comms.uncoded_bpsk_eb_n0_for_fer_db(fer, 8920)
        assert comms.uncoded_bpsk_fer(x, 8920) == pytest.approx(fer, rel=1e-9)
    # Turbo at FER 1e-4: uncoded needs BER = 1 - (1 - 1e-4)^(1/8920) = 1.121e-8, i.e. 11.94 dB,
    # against the turbo code's 1.0 dB: 10.94 dB of coding gain; the concatenated code 1.5 dB less.
    g_turbo = comms.coding_gain_db(TURBO_R12_K8920, 1e-4)
    assert g_turbo == pytest.approx(10.94, abs=0.01)
    assert g_turbo - comms.coding_gain_db(CONCATENATED_RS_CONV_R12, 1e-4) == pytest.approx(1.5)


# ---------------------------------------------------------------------------------------------
# Planned rate, true FER (eq:data-rate from the prediction, eq:arq-data-rate from the truth)
# ---------------------------------------------------------------------------------------------

N_WINDOW = 7
P_ACK = 1e-3


@pytest.mark.parametrize("code", CODES)
@pytest.mark.parametrize("margin_db", [0.0, 1.0, 3.0, 6.0])
def test_fer_at_the_planned_eb_n0_is_at_or_below_the_target(code, margin_db):
    p = LinkParams(code=code, margin_db=margin_db)
    for predicted_cn0 in (30.0, 45.0, 60.0):
        rb = comms.planned_rate_bps(p, predicted_cn0)
        s = comms.link_state_at_rate(p, rb, predicted_cn0, N_WINDOW, P_ACK)
        # Delivered Eb/N0 when the truth is the prediction: the required one plus the margin.
        assert s.eb_n0_db == pytest.approx(p.required_eb_n0_db + margin_db, abs=1e-9)
        assert s.fer <= p.target_fer * (1 + 1e-9)
        if margin_db == 0.0:
            assert s.fer == pytest.approx(p.target_fer, rel=1e-9)


def test_three_db_drop_at_a_held_rate_raises_fer_per_the_curve():
    # Turbo code, target FER 1e-4 -> Eb/N0_req = 1.0 dB; M = 3 dB. Predicted C/N0 54.0 dB-Hz:
    #   Rb = 54.0 - 1.0 - 3.0 = 50.0 dB-Hz = 1e5 bps (eq:data-rate), delivered Eb/N0 = 4.0 dB.
    # Curve (probit through (0.7, 1e-1), (1.0, 1e-4)): mu = 0.5423 dB, sigma = 0.1231 dB, so
    #   FER(4.0) = Q((4.0 - 0.5423) / 0.1231) = Q(28.1) < 1e-100.
    # The true C/N0 falls by 3 dB at the held rate: Eb/N0 = 51.0 - 50.0 = 1.0 dB, FER = 1e-4,
    # the curve's own point; by 3.3 dB: Eb/N0 = 0.7 dB, FER = 1e-1 (the other point).
    p = LinkParams()
    rb = comms.planned_rate_bps(p, 54.0)
    assert rb == pytest.approx(1e5, rel=1e-12)
    nominal = comms.link_state_at_rate(p, rb, 54.0, N_WINDOW, P_ACK)
    assert nominal.eb_n0_db == pytest.approx(4.0) and nominal.fer < 1e-100
    drop3 = comms.link_state_at_rate(p, rb, 51.0, N_WINDOW, P_ACK)
    assert drop3.rate_bps == rb  # held: the rate does not follow the true C/N0
    assert drop3.cn0_dbhz == 51.0
    assert drop3.eb_n0_db == pytest.approx(1.0, abs=1e-12)
    assert drop3.fer == pytest.approx(1e-4, rel=1e-9)
    drop33 = comms.link_state_at_rate(p, rb, 50.7, N_WINDOW, P_ACK)
    assert drop33.fer == pytest.approx(1e-1, rel=1e-9)
    # The old behaviour (rate recomputed from the true C/N0) keeps Eb/N0 at 4.0 dB and FER ~ 0:
    # only the rate falls. Shown here so that the difference is explicit.
    rb_old = comms.data_rate_bps(p, 51.0)
    assert rb_old == pytest.approx(rb / 10**0.3)
    assert comms.link_state_at_rate(p, rb_old, 51.0).fer < 1e-100


def test_effective_rate_falls_as_eq_arq_data_rate_predicts():
    # eq:arq-data-rate, R_eff = Rb / (1 + N (1 - s) / s), s = (1 - f)(1 - P_ack), N = 7,
    # P_ack = 1e-3, Rb = 1e5 bps (as above), worked by hand:
    #   nominal, f ~ 0:   s = 0.999;                  R_eff = 1e5 / (1 + 7 * 0.001 / 0.999)
    #                                                       = 1e5 / 1.0070070 = 99 304.17 bps
    #   3 dB drop, f = 1e-4:  s = 0.9999 * 0.999 = 0.9989001;
    #                     R_eff = 1e5 / (1 + 7 * 0.0010999 / 0.9989001) = 1e5 / 1.0077077
    #                           = 99 235.12 bps
    #   3.3 dB drop, f = 0.1: s = 0.9 * 0.999 = 0.8991;
    #                     R_eff = 1e5 / (1 + 7 * 0.1009 / 0.8991) = 1e5 / 1.7855633 = 56 004.73 bps
    p = LinkParams()
    rb = comms.planned_rate_bps(p, 54.0)
    r0 = comms.link_state_at_rate(p, rb, 54.0, N_WINDOW, P_ACK).effective_rate_bps
    r3 = comms.link_state_at_rate(p, rb, 51.0, N_WINDOW, P_ACK).effective_rate_bps
    r33 = comms.link_state_at_rate(p, rb, 50.7, N_WINDOW, P_ACK).effective_rate_bps
    assert r0 == pytest.approx(99304.17, abs=0.01)
    assert r3 == pytest.approx(99235.12, abs=0.01)
    assert r33 == pytest.approx(56004.73, abs=0.01)
    assert rb > r0 > r3 > r33
    # Far down the waterfall nothing gets through.
    assert comms.link_state_at_rate(p, rb, 49.0, N_WINDOW, P_ACK).effective_rate_bps < 1e-6


def test_link_state_is_planned_on_boresight_and_flown_off_it():
    # link_state plans from the nominal link (boresight on the Earth) at the range and evaluates
    # the truth at the off-axis angle: a pointing loss of L dB lowers Eb/N0 by L at the same rate.
    p = LinkParams()
    s0 = comms.link_state(p, R_1AU_M, 0.0, N_WINDOW, P_ACK)
    assert s0.eb_n0_db == pytest.approx(4.0)
    assert s0.fer < 1e-100
    assert s0.rate_bps == comms.planned_rate_bps(p, comms.nominal_cn0_dbhz(p, R_1AU_M))
    theta = p.tx_antenna.half_power_beamwidth_rad
    off = theta * math.sqrt(3.2 / 12.0)  # SMAD eq. 13-21: 12 (off/theta)^2 = 3.2 dB
    s1 = comms.link_state(p, R_1AU_M, off, N_WINDOW, P_ACK)
    assert s1.rate_bps == s0.rate_bps
    assert s0.cn0_dbhz - s1.cn0_dbhz == pytest.approx(3.2)
    assert s1.eb_n0_db == pytest.approx(0.8)
    assert s1.fer == pytest.approx(TURBO_R12_K8920.fer(0.8))
    assert 1e-3 < s1.fer < 1e-1
    assert s1.effective_rate_bps < s0.effective_rate_bps
    # An extra loss acts the same way.
    s2 = comms.link_state(p, R_1AU_M, 0.0, N_WINDOW, P_ACK, extra_loss_db=3.2)
    assert s2.rate_bps == s0.rate_bps and s2.fer == pytest.approx(s1.fer)


def test_rate_cap_and_closed_link():
    p = LinkParams()
    # Close range: the rate is capped at 8 Mbit/s (paper's 1 MB/s).
    assert comms.data_rate_bps(p, comms.carrier_to_noise_dbhz(p, 1e9, 0.0)) == 8e6
    # C/N0 so low that R_b < min_rate_bps (10 bps = 10 dB-Hz): closed, 0.0.
    req = p.required_eb_n0_db
    assert comms.data_rate_bps(p, req + 3.0 + 9.99) == 0.0
    assert comms.data_rate_bps(p, req + 3.0 + 10.01) == pytest.approx(10**1.001)
    closed = comms.link_state(p, 1e15, 0.0)
    assert closed.rate_bps == 0.0 and closed.effective_rate_bps == 0.0
    assert math.isfinite(closed.eb_n0_db)
    # Capped: the delivered Eb/N0 is above the planned one, so the FER is lower still.
    capped = comms.link_state(p, 1e9, 0.0)
    assert capped.rate_bps == 8e6 and capped.eb_n0_db > req + p.margin_db


def test_boltzmann_enters_as_printed():
    # eq:carrier-to-noise: C/N0 = EIRP + G/T - L - k; a 1 dB lower G/T gives 1 dB lower C/N0,
    # and C/N0 - (EIRP + G/T - L) = -k = 228.599.
    p = LinkParams()
    cn0 = comms.carrier_to_noise_dbhz(p, R_1AU_M, 0.0)
    loss = comms.free_space_loss_db(R_1AU_M, p.frequency_hz) + 0.5
    assert cn0 - (comms.eirp_dbw(p) + p.rx_g_over_t_dbk - loss) == pytest.approx(
        -BOLTZMANN_DBW_K_HZ
    )
    p2 = LinkParams(rx_g_over_t_dbk=53.2)
    assert comms.carrier_to_noise_dbhz(p2, R_1AU_M, 0.0) == pytest.approx(cn0 - 1.0)


# ---------------------------------------------------------------------------------------------
# (2) Property invariants
# ---------------------------------------------------------------------------------------------

angles = st.floats(0.0, math.pi, allow_nan=False)
ebn0s = st.floats(-10.0, 30.0, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(a=angles, b=angles, g=st.floats(5.0, 60.0))
def test_pointing_loss_monotone_bounded(a, b, g):
    pat = AntennaPattern(g)
    lo, hi = sorted((a, b))
    la, lb = comms.pointing_loss_db(lo, pat), comms.pointing_loss_db(hi, pat)
    assert 0.0 <= la <= lb <= g - pat.floor_gain_dbi
    assert comms.gain_db(hi, pat) >= pat.floor_gain_dbi


@settings(max_examples=50, deadline=None)
@given(a=ebn0s, b=ebn0s)
def test_fer_monotone_in_unit_interval(a, b):
    lo, hi = sorted((a, b))
    for code in CODES:
        f_lo, f_hi = comms.fer_curve(lo, code), comms.fer_curve(hi, code)
        assert 0.0 <= f_hi <= f_lo <= 1.0


@settings(max_examples=50, deadline=None)
@given(
    rb=st.floats(1.0, 1e7),
    ebn0=st.floats(-1.0, 3.0),
    n1=st.integers(1, 1000),
    n2=st.integers(1, 1000),
    pa=st.floats(0.0, 0.99),
)
def test_arq_bounded_and_decreasing_in_n(rb, ebn0, n1, n2, pa):
    cn0 = ebn0 + comms.db(rb)
    lo, hi = sorted((n1, n2))
    r_lo = comms.go_back_n_rate_bps(rb, cn0, lo, pa, TURBO_R12_K8920)
    r_hi = comms.go_back_n_rate_bps(rb, cn0, hi, pa, TURBO_R12_K8920)
    assert 0.0 <= r_hi <= r_lo * (1 + 1e-12) <= rb * (1 + 1e-12)


@settings(max_examples=50, deadline=None)
@given(
    rb=st.floats(1.0, 1e7),
    e1=st.floats(-1.0, 3.0),
    e2=st.floats(-1.0, 3.0),
    n=st.integers(1, 64),
    p1=st.floats(0.0, 0.99),
    p2=st.floats(0.0, 0.99),
)
def test_arq_decreasing_in_fer_and_p_ack(rb, e1, e2, n, p1, p2):
    # Lower Eb/N0 -> higher FER -> lower R_eff; higher P_ack -> lower R_eff.
    lo, hi = sorted((e1, e2))
    r_low_ebn0 = comms.go_back_n_rate_bps(rb, lo + comms.db(rb), n, 0.0, TURBO_R12_K8920)
    r_high_ebn0 = comms.go_back_n_rate_bps(rb, hi + comms.db(rb), n, 0.0, TURBO_R12_K8920)
    assert r_low_ebn0 <= r_high_ebn0 * (1 + 1e-12)
    pa_lo, pa_hi = sorted((p1, p2))
    cn0 = hi + comms.db(rb)
    assert comms.go_back_n_rate_bps(rb, cn0, n, pa_hi, TURBO_R12_K8920) <= (
        comms.go_back_n_rate_bps(rb, cn0, n, pa_lo, TURBO_R12_K8920) * (1 + 1e-12)
    )


@settings(max_examples=50, deadline=None)
@given(r1=st.floats(1e6, 1e13), r2=st.floats(1e6, 1e13), a=angles, k=st.integers(0, 1))
def test_link_chain_monotone_in_range(r1, r2, a, k):
    p = LinkParams(code=CODES[k])
    lo, hi = sorted((r1, r2))
    s_lo, s_hi = comms.link_state(p, lo, a), comms.link_state(p, hi, a)
    # Inverse-square law: exactly 20 dB per decade of range.
    assert s_lo.cn0_dbhz - s_hi.cn0_dbhz == pytest.approx(20 * math.log10(hi / lo), abs=1e-9)
    assert s_hi.rate_bps <= s_lo.rate_bps <= p.max_rate_bps
    assert 0.0 <= s_lo.fer <= 1.0 and 0.0 <= s_lo.effective_rate_bps <= s_lo.rate_bps


@settings(max_examples=50, deadline=None)
@given(
    rb=st.floats(10.0, 8e6),
    c1=st.floats(0.0, 80.0),
    c2=st.floats(0.0, 80.0),
    k=st.integers(0, 1),
    n=st.integers(1, 64),
    pa=st.floats(0.0, 0.5),
)
def test_held_rate_fer_and_throughput_monotone_in_true_cn0(rb, c1, c2, k, n, pa):
    # At a held rate, a lower true C/N0 never lowers the FER nor raises the throughput; the rate
    # itself never moves and the throughput never exceeds it.
    p = LinkParams(code=CODES[k])
    lo, hi = sorted((c1, c2))
    s_lo = comms.link_state_at_rate(p, rb, lo, n, pa)
    s_hi = comms.link_state_at_rate(p, rb, hi, n, pa)
    assert s_lo.rate_bps == s_hi.rate_bps == rb
    assert 0.0 <= s_hi.fer <= s_lo.fer <= 1.0
    assert (
        0.0 <= s_lo.effective_rate_bps <= s_hi.effective_rate_bps * (1 + 1e-12) <= rb * (1 + 1e-12)
    )
    assert s_hi.eb_n0_db - s_lo.eb_n0_db == pytest.approx(hi - lo, abs=1e-9)


# ---------------------------------------------------------------------------------------------
# (3) Cross-checks
# ---------------------------------------------------------------------------------------------


def test_probit_fit_matches_exact_uncoded_bpsk():
    # Fit a FrameErrorCurve through the exact uncoded-BPSK FER (8920-bit frames) at FER 1e-1 and
    # 1e-4; the probit-in-dB model must reproduce the exact curve in between to < 0.1 dB.
    n = 8920

    def x_at(p):
        return brentq(lambda x: comms.uncoded_bpsk_fer(x, n) - p, 0.0, 20.0, xtol=1e-12)

    curve = FrameErrorCurve("uncoded BPSK", ((x_at(1e-1), 1e-1), (x_at(1e-4), 1e-4)))
    for p in (3e-2, 1e-2, 1e-3, 3e-4):
        assert abs(comms.eb_n0_for_fer_db(p, curve) - x_at(p)) < 0.1


def test_uncoded_bpsk_single_bit_is_ber():
    # One-bit frame: FER = BER = Q(sqrt(2 Eb/N0)). Eb/N0 = 9.5843 dB gives BER 1e-5
    # (Q(4.2649) = 1e-5, 4.2649^2 / 2 = 9.0948 -> 9.588 dB; textbook "9.6 dB at 1e-5").
    assert comms.uncoded_bpsk_fer(9.588, 1) == pytest.approx(1e-5, rel=0.01)


def test_data_rate_inverts_to_required_eb_n0():
    # eq:data-rate and the delivered Eb/N0 (C/N0 - Rb) are inverses when the cap is not active.
    for code in CODES:
        p = LinkParams(code=code)
        for cn0 in (30.0, 45.0, 60.0):
            rb = comms.data_rate_bps(p, cn0)
            assert comms.eb_n0_db(cn0, rb) == pytest.approx(p.required_eb_n0_db + p.margin_db)


def test_link_state_equals_planned_plus_true_composition():
    p = LinkParams()
    for rng, off, extra in ((R_1AU_M, 0.0, 0.0), (3e10, 0.02, 0.0), (1e11, 0.01, 1.5)):
        rb = comms.planned_rate_bps(p, comms.nominal_cn0_dbhz(p, rng))
        cn0 = comms.carrier_to_noise_dbhz(p, rng, off, extra)
        assert comms.link_state(p, rng, off, 3, 0.01, extra) == comms.link_state_at_rate(
            p, rb, cn0, 3, 0.01
        )
    assert comms.nominal_cn0_dbhz(p, R_1AU_M) == comms.carrier_to_noise_dbhz(p, R_1AU_M, 0.0)


def test_arq_printed_form_equals_simplified_form():
    # eq:arq-data-rate as printed vs the algebraically simplified R_b s / (s + N (1 - s)),
    # s = (1 - f)(1 - P_ack), evaluated independently.
    rb = 2e5
    for ebn0 in (0.6, 0.8, 1.0):
        f = comms.fer_curve(ebn0, TURBO_R12_K8920)
        for n in (1, 3, 50):
            for pa in (0.0, 0.05, 0.5):
                s = (1 - f) * (1 - pa)
                expected = rb * s / (s + n * (1 - s))
                got = comms.go_back_n_rate_bps(rb, ebn0 + comms.db(rb), n, pa, TURBO_R12_K8920)
                assert got == pytest.approx(expected, rel=1e-12)


def test_received_cn0_alias_and_g_over_t():
    p = LinkParams()
    assert comms.received_cn0_dbhz(p, R_1AU_M, 0.01) == comms.carrier_to_noise_dbhz(
        p, R_1AU_M, 0.01
    )
    # G/T = 68.2 - 10 log10(25) = 68.2 - 13.979 = 54.221 dB/K: the DSN default, rounded.
    assert comms.g_over_t_dbk(68.2, 25.0) == pytest.approx(54.221, abs=1e-3)
    # Pointing loss enters C/N0 one for one.
    pat = p.tx_antenna
    a = 0.3 * pat.half_power_beamwidth_rad
    assert comms.carrier_to_noise_dbhz(p, R_1AU_M, 0.0) - comms.carrier_to_noise_dbhz(
        p, R_1AU_M, a
    ) == pytest.approx(comms.pointing_loss_db(a, pat))


# ---------------------------------------------------------------------------------------------
# (4) Bad input raises ValueError naming the field
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"frequency_hz": 0.0}, "frequency_hz"),
        ({"tx_power_w": -1.0}, "tx_power_w"),
        ({"tx_antenna": 28.1}, "tx_antenna"),
        ({"line_loss_db": -0.5}, "line_loss_db"),
        ({"rx_g_over_t_dbk": math.nan}, "rx_g_over_t_dbk"),
        ({"system_noise_temp_k": 0.0}, "system_noise_temp_k"),
        ({"atmospheric_loss_db": -0.1}, "atmospheric_loss_db"),
        ({"polarization_loss_db": math.inf}, "polarization_loss_db"),
        ({"required_eb_n0_db": math.nan}, "required_eb_n0_db"),
        ({"required_eb_n0_db": 4.2}, "required_eb_n0_db"),
        ({"target_fer": 0.0}, "target_fer"),
        ({"target_fer": 0.5}, "target_fer"),
        ({"target_fer": math.nan}, "target_fer"),
        ({"margin_db": -3.0}, "margin_db"),
        ({"max_rate_bps": 5.0}, "max_rate_bps"),
        ({"min_rate_bps": 0.0}, "min_rate_bps"),
        ({"code": None}, "code"),
    ],
)
def test_link_params_validation(kwargs, name):
    with pytest.raises(ValueError, match=name):
        LinkParams(**kwargs)


@pytest.mark.parametrize(
    ("args", "name"),
    [
        ((math.nan,), "peak_gain_dbi"),
        ((28.1, 0.0), "half_power_beamwidth_rad"),
        ((28.1, 4.0), "half_power_beamwidth_rad"),
        ((28.1, None, 30.0), "floor_gain_dbi"),
        ((-5.0,), "gain_dbi"),  # beamwidth > 180 deg from the dish relation
    ],
)
def test_antenna_validation(args, name):
    with pytest.raises(ValueError, match=name):
        AntennaPattern(*args)


@pytest.mark.parametrize(
    ("points", "name"),
    [
        (((1.0, 1e-2),), "points"),
        (((1.0, 1e-2), (2.0, 0.0)), "fer"),
        (((1.0, 1e-2), (2.0, 1e-1)), "decreasing"),
        (((1.0, 1e-2), (1.0, 1e-3)), "distinct"),
        (((1.0, 1e-2), (math.inf, 1e-3)), "eb_n0_db"),
        ("not points", "points"),
    ],
)
def test_fer_curve_validation(points, name):
    with pytest.raises(ValueError, match=name):
        FrameErrorCurve("bad", points)


def test_function_argument_validation():
    p = LinkParams()
    pat = p.tx_antenna
    cases = [
        (lambda: comms.db(0.0), "x"),
        (lambda: comms.undb(math.nan), "x_db"),
        (lambda: comms.free_space_loss_db(-1.0, 8.45e9), "range_m"),
        (lambda: comms.free_space_loss_db(1.0, 0.0), "frequency_hz"),
        (lambda: comms.pointing_loss_db(-0.1, pat), "off_axis_rad"),
        (lambda: comms.pointing_loss_db(4.0, pat), "off_axis_rad"),
        (lambda: comms.gain_db(math.nan, pat), "off_axis_rad"),
        (lambda: comms.carrier_to_noise_dbhz(p, 1e9, 0.0, -1.0), "extra_loss_db"),
        (lambda: comms.carrier_to_noise_dbhz(p, 0.0, 0.0), "range_m"),
        (lambda: comms.data_rate_bps(p, math.nan), "cn0_dbhz"),
        (lambda: comms.fer_curve(math.nan, TURBO_R12_K8920), "eb_n0_db"),
        (lambda: comms.eb_n0_for_fer_db(1.0, TURBO_R12_K8920), "fer"),
        (lambda: comms.eb_n0_db(40.0, 0.0), "rb_bps"),
        (lambda: comms.uncoded_bpsk_fer(5.0, 0), "frame_bits"),
        (lambda: comms.go_back_n_rate_bps(1e3, 40.0, 0, 0.0, TURBO_R12_K8920), "window_n"),
        (lambda: comms.go_back_n_rate_bps(1e3, 40.0, 2.5, 0.0, TURBO_R12_K8920), "window_n"),
        (lambda: comms.go_back_n_rate_bps(1e3, 40.0, 1, 1.0, TURBO_R12_K8920), "p_ack"),
        (lambda: comms.go_back_n_rate_bps(1e3, 40.0, 1, -0.1, TURBO_R12_K8920), "p_ack"),
        (lambda: comms.go_back_n_rate_bps(-1.0, 40.0, 1, 0.0, TURBO_R12_K8920), "rb_bps"),
        (lambda: comms.go_back_n_rate_bps(1e3, math.inf, 1, 0.0, TURBO_R12_K8920), "cn0_dbhz"),
        (lambda: comms.go_back_n_rate_bps(1e3, 40.0, 1, 0.0, None), "fer_curve"),
        (lambda: comms.link_state(p, 1e9, 0.0, window_n=0), "window_n"),
        (lambda: comms.planned_rate_bps(p, math.nan), "predicted_cn0_dbhz"),
        (lambda: comms.link_state_at_rate(p, -1.0, 40.0), "rate_bps"),
        (lambda: comms.link_state_at_rate(p, 1e3, math.inf), "true_cn0_dbhz"),
        (lambda: comms.link_state_at_rate(p, 1e3, 40.0, 0), "window_n"),
        (lambda: comms.link_state_at_rate(p, 1e3, 40.0, 1, 1.0), "p_ack"),
        (lambda: comms.nominal_cn0_dbhz(p, 0.0), "range_m"),
        (lambda: comms.code_by_name(3), "code"),
        (lambda: comms.uncoded_bpsk_eb_n0_for_fer_db(0.0, 8920), "fer"),
        (lambda: comms.uncoded_bpsk_eb_n0_for_fer_db(1e-3, 0), "frame_bits"),
        (lambda: comms.uncoded_bpsk_eb_n0_for_fer_db(0.999999, 1), "fer"),
        (lambda: comms.coding_gain_db(TURBO_R12_K8920, 1.0), "fer"),
    ]
    for fn, name in cases:
        with pytest.raises(ValueError, match=name):
            fn()


def test_frame_error_rows_equal_the_scalar_curve():
    """FrameErrorCurve.fer_rows (arrays, for the stochastic link model) is the same probit as
    fer (scalar, checked): equal to rounding across the waterfall and its tails."""
    import numpy as np

    from sim.models.comms import CONCATENATED_RS_CONV_R12, TURBO_R12_K8920

    x = np.linspace(-2.0, 6.0, 161)
    for code in (TURBO_R12_K8920, CONCATENATED_RS_CONV_R12):
        ref = np.array([code.fer(v) for v in x])
        np.testing.assert_allclose(code.fer_rows(x), ref, rtol=1e-12, atol=1e-300)
