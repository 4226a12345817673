"""The paper's three uncertainty chains (awareness.uncertainty.chains), their figure and
``awareness propagate`` (awareness.uncertainty.cli)."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest
from scipy.special import ellipe

from awareness.onboard.estimation.link import LinkUncertainty, cn0_distribution
from awareness.uncertainty import cli
from awareness.uncertainty.chains import (
    build_case,
    link_case,
    recharge_case,
    spacecraft_context,
    tcm_case,
)
from awareness.uncertainty.plots import figure_case
from awareness.uncertainty.propagate import Chain, numerical_jacobian, propagate

SEED = 20241  # the default scenario's run.seed


@pytest.fixture(scope="module")
def ctx():
    return spacecraft_context()


def _stage_interval_checks(result, confidence=0.99, n_boot=400):
    """(stage, component, mean inside, variance inside) of the unscented transform against
    Monte Carlo's intervals, for every component that varies."""
    out = []
    for st in result.stages:
        mc, ut = st.monte_carlo, st.unscented
        lo, hi = mc.mean_interval(confidence)
        vlo, vhi = mc.variance_interval(confidence, "bootstrap", n_boot)
        for j in range(len(mc.mean)):
            if mc.std[j] <= 1e-9 * max(abs(mc.mean[j]), 1.0):
                continue  # a held rate: no spread to compare
            out.append((st.name, j, lo[j] <= ut.mean[j] <= hi[j], vlo[j] <= ut.cov[j, j] <= vhi[j]))
    return out


# --- (a) attitude -> pointing loss -> C/N0 -> rate -> Go-Back-N throughput ---------------------


def test_link_near_boresight_linearisation_says_no_loss_where_there_is_one(ctx):
    # On boresight the loss L = c theta^2 (SMAD eq. 13-21, c = 12 / theta_3dB^2) has zero
    # gradient: linearised, no loss and no spread. With phi ~ N(0, s^2 I) and the boresight
    # along body x, theta^2 = phi_y^2 + phi_z^2 to O(phi^3), so E[L] = 2 c s^2 (exact for the
    # unscented transform, which gets any quadratic's mean) and var L = 4 c^2 s^4, of which the
    # unscented transform (points at sqrt(3) s on the axes, no cross terms) has half.
    s = math.radians(0.5)
    case = link_case(attitude_sigma_rad=s)
    c = 12.0 / ctx.design.link.tx_antenna.half_power_beamwidth_rad**2
    r = propagate(case.chain, case.mean, case.cov, n_samples=20_000, seed=SEED)
    loss = r.stage("pointing_loss")
    assert loss.linear.mean[0] == 0.0 and loss.linear.std[0] == 0.0
    lo, hi = loss.monte_carlo.mean_interval(0.999)
    vlo, vhi = loss.monte_carlo.variance_interval(0.999, "bootstrap", 400)
    assert vlo[0] > 0.0  # Monte Carlo's spread is not zero: the linearisation is wrong
    assert lo[0] <= 2 * c * s**2 <= hi[0]  # the small-angle mean, 0.1435 dB
    assert loss.unscented.mean[0] == pytest.approx(2 * c * s**2, rel=2e-4)
    assert lo[0] <= loss.unscented.mean[0] <= hi[0]
    ratio = loss.unscented.cov[0, 0] / np.array([vhi[0], vlo[0]])
    assert ratio[0] <= 0.5 <= ratio[1]
    # the held rate keeps the throughput at its on-boresight value: a 3 dB margin is 3.2 deg
    # of mispointing, 6.5 sigma here
    thr = r.final.monte_carlo.samples[:, 0]
    assert np.ptp(thr) < 1e-6 * thr[0]


def test_link_mildly_nonlinear_ut_and_monte_carlo_agree_at_every_stage():
    # The Earth 2 deg off the estimated boresight, a 0.25 deg attitude error: the loss is
    # nearly linear in the error (its curvature term is 0.8 % of the variance), the rate of
    # eq:data-rate exponential in it. The unscented transform's mean and variance fall inside
    # Monte Carlo's 99 % intervals at every stage that varies.
    case = link_case(
        attitude_sigma_rad=math.radians(0.25), offset_rad=math.radians(2.0), rate="adaptive"
    )
    r = propagate(case.chain, case.mean, case.cov, n_samples=20_000, seed=SEED)
    checks = _stage_interval_checks(r)
    assert {c[0] for c in checks} == {
        "off_axis",
        "pointing_loss",
        "cn0",
        "data_rate",
        "throughput",
    }
    assert all(c[2] and c[3] for c in checks), checks


def test_link_cn0_agrees_with_the_onboard_link_model(ctx):
    # awareness.onboard.estimation.link.cn0_distribution pushes the same attitude error through
    # its own code (2-D points in the plane of the boresight, Rodrigues rotations): with its dB
    # parameters at zero sigma, its linearised and unscented C/N0 must be ours.
    d = ctx.design
    range_m = float(np.linalg.norm(ctx.r_earth_sun_i - ctx.r_sc_sun_i))
    zero = LinkUncertainty(0.0, 0.0, 0.0, 0.0)
    for offset in (0.0, math.radians(2.0)):
        case = link_case(attitude_sigma_rad=math.radians(0.5), offset_rad=offset)
        target_b = case.chain.stages[0].func.keywords["target_b"]
        r = propagate(
            Chain(case.chain.stages[:3]), case.mean, case.cov, methods=["linear", "unscented"]
        )
        for method in ("linear", "unscented"):
            theirs = cn0_distribution(
                d.link, range_m, case.cov, d.antenna.boresight_b, target_b, zero, method
            )
            ours = getattr(r.final, method)
            assert ours.mean[0] == pytest.approx(theirs.mean_dbhz, abs=1e-9)
            assert ours.std[0] == pytest.approx(theirs.std_dbhz, rel=1e-9, abs=1e-12)


def test_link_planned_rate_loses_throughput_only_beyond_the_margin(ctx):
    # 2 deg per axis: P(theta > theta_3dB / 2, a 3 dB loss) = exp(-(3.23 deg)^2 / (2 (2 deg)^2))
    # = 0.27 (Rayleigh, small angle). Held at the planned rate, the delivered Eb/N0 is 4 dB less
    # the loss: below 2.5 dB of loss the frame error rate is ~1e-15 (the turbo curve, FER 1e-4 at
    # 1 dB), above 3.5 dB it is 0.6 and eq:arq-data-rate with N = 7 keeps under a tenth.
    case = link_case(attitude_sigma_rad=math.radians(2.0))
    r = propagate(
        case.chain, case.mean, case.cov, methods=["monte_carlo"], n_samples=4000, seed=SEED
    )
    loss = r.stage("pointing_loss").monte_carlo.samples[:, 0]
    thr = r.final.monte_carlo.samples[:, 0]
    nominal = link_case().tail.threshold / 0.9
    assert np.all(thr[loss < 2.5] >= 0.999 * nominal)
    assert np.all(thr[loss > 3.5] < 0.1 * nominal)
    half_beam = 0.5 * ctx.design.link.tx_antenna.half_power_beamwidth_rad
    p3 = r.stage("pointing_loss").monte_carlo.tail_probability(3.0, confidence=0.999)
    assert p3.low <= math.exp(-(half_beam**2) / (2 * math.radians(2.0) ** 2)) <= p3.high


def test_link_analytic_jacobians_match_numerical_ones():
    for rate in ("planned", "adaptive"):
        case = link_case(rate=rate)
        stages = {m.name: m for m in case.chain.stages}
        for name, x in (("pointing_loss", [0.02]), ("cn0", [0.7]), ("data_rate", [61.0])):
            m = stages[name]
            np.testing.assert_allclose(
                m.jacobian_at(np.array(x)),
                numerical_jacobian(m, np.array(x), step=1e-5),
                rtol=1e-6,
                atol=1e-9,
            )


# --- (b) orbit knowledge at a TCM -> miss at the aim point --------------------------------------


def test_tcm_b_plane_is_linear_and_the_miss_distance_is_not():
    case = tcm_case()
    r = propagate(case.chain, case.mean, case.cov, n_samples=6000, seed=SEED)
    bp = r.stage("b_plane")
    # nearly linear in the knowledge error: the linearised and unscented B-plane covariances
    # agree to 0.2 % of the variances (the second-order part: the approach direction turns by
    # the velocity error, 0.01 / 0.78 rad, under a km-scale along-track error)
    scale = float(np.max(np.diag(bp.linear.cov)))
    np.testing.assert_allclose(bp.unscented.cov, bp.linear.cov, rtol=0, atol=2e-3 * scale)
    vlo, vhi = bp.monte_carlo.variance_interval(0.999)
    assert np.all((vlo <= np.diag(bp.linear.cov)) & (np.diag(bp.linear.cov) <= vhi))
    # the miss distance |B|: linearised about the nominal (zero miss) it has no gradient
    miss = r.final
    assert miss.linear.mean[0] < 1.0 and miss.linear.std[0] < 1.0
    # its mean for B ~ N(0, P_B) with principal sigmas a >= b: sqrt(2/pi) a E(1 - b^2/a^2)
    # (E the complete elliptic integral of the second kind; a sqrt(pi/2) for a = b, Rayleigh)
    b2, a2 = np.linalg.eigvalsh(bp.linear.cov)
    exact = math.sqrt(2.0 / math.pi) * math.sqrt(a2) * ellipe(1.0 - b2 / a2)
    lo, hi = miss.monte_carlo.mean_interval(0.999)
    assert lo[0] <= exact <= hi[0]
    assert lo[0] > 1000.0  # kilometres, where the linearisation says millimetres
    # the unscented transform is near (within 5 %), not exact: |B| is not smooth at zero
    assert miss.unscented.mean[0] == pytest.approx(exact, rel=0.05)


def test_tcm_defaults_are_the_scenarios(ctx):
    est = ctx.scenario.estimation
    case = tcm_case()
    np.testing.assert_array_equal(
        np.diag(case.cov),
        [est.initial_position_sigma_m**2] * 3 + [est.initial_velocity_sigma_m_s**2] * 3,
    )
    assert case.tail.threshold == ctx.scenario.onboard.tcm_standoff_m
    smaller = tcm_case(velocity_sigma_m_s=1e-3)
    assert smaller.cov[3, 3] == pytest.approx(1e-6)
    with pytest.raises(ValueError, match="tcm_index must be in"):
        tcm_case(tcm_index=9)


# --- (c) array health and attitude -> generation -> recharge time -------------------------------


def test_recharge_ut_and_monte_carlo_agree_and_the_linearised_mean_is_short():
    # t = k / P_net: E[t] > k / E[P_net] (Jensen), by (sigma_P / P)^2 = 0.44 % here; the
    # linearisation has no such term, the unscented transform does.
    case = recharge_case()
    r = propagate(case.chain, case.mean, case.cov, n_samples=20_000, seed=SEED)
    checks = _stage_interval_checks(r)
    assert {c[0] for c in checks} == {"generation", "net_power", "recharge_time"}
    assert all(c[2] and c[3] for c in checks), checks
    t = r.final
    lo, _ = t.monte_carlo.mean_interval(0.999)
    assert t.linear.mean[0] < lo[0]
    jensen = (
        t.linear.mean[0]
        * (r.stage("net_power").linear.std[0] / r.stage("net_power").linear.mean[0]) ** 2
    )
    assert t.unscented.mean[0] - t.linear.mean[0] == pytest.approx(jensen, rel=0.1)


def test_recharge_defaults_and_jacobians(ctx):
    from awareness.onboard.fusion.graph import FusionConfig

    case = recharge_case()
    n_arr = len(ctx.design.arrays)
    sh = FusionConfig().health_prior_sigma
    s_att = math.radians(ctx.scenario.estimation.initial_attitude_sigma_deg)
    np.testing.assert_allclose(np.diag(case.cov), [sh**2] * n_arr + [s_att**2] * 3)
    stages = {m.name: m for m in case.chain.stages}
    for name, x in (("net_power", [600.0]), ("recharge_time", [500.0])):
        m = stages[name]
        np.testing.assert_allclose(
            m.jacobian_at(np.array(x)), numerical_jacobian(m, np.array(x)), rtol=1e-6
        )
    # eq:power-charge-lf by hand: 2 packs of 40 Wh from 30 % to 95 % at 0.96 with 500 W
    # net: 0.65 * 40 Wh * 3600 / (0.96 * 250 W) = 390 s
    assert stages["recharge_time"](np.array([500.0]))[0] == pytest.approx(390.0, rel=1e-12)
    # the generation at the mean is the best-power attitude's (awareness.onboard.pointing)
    from awareness.onboard.pointing import best_sun_direction_b
    from sim.models.power import solar_irradiance_w_m2_at

    h = solar_irradiance_w_m2_at(float(np.linalg.norm(ctx.r_sc_sun_i)))
    p_best = best_sun_direction_b(ctx.design.arrays, h)[1]
    assert stages["generation"](case.mean)[0] == pytest.approx(p_best, rel=1e-9)
    with pytest.raises(ValueError, match="need 0 <= soc_from < soc_to <= 1"):
        recharge_case(soc_from=0.9, soc_to=0.5)
    with pytest.raises(ValueError, match="model 'recharge_time' gave a non-finite output"):
        stages["recharge_time"](np.array([[-5.0]]))  # a deficit never recharges


# --- figure and command line ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "settings"),
    [("link", {}), ("link", {"rate": "adaptive"}), ("tcm", {}), ("recharge", {})],
)
def test_figure_has_a_labelled_panel_per_shown_stage(key, settings):
    case = build_case(key, **settings)
    r = propagate(case.chain, case.mean, case.cov, n_samples=500, seed=1)
    fig = figure_case(r, case)
    axes = fig.get_axes()
    assert len(axes) == 2
    assert case.title in fig._suptitle.get_text()
    for ax in axes:
        assert ax.get_title()
        if ax.get_xticks().size:  # a histogram or a scatter (not the no-spread text panel)
            assert "[" in ax.get_xlabel() and ax.get_legend() is not None


def _args(*argv):
    parser = argparse.ArgumentParser(prog="awareness propagate")
    cli.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_cli_prints_the_three_methods_and_writes_the_figure(tmp_path, capsys):
    out = tmp_path / "prop"
    code = cli.main(
        _args(
            "link",
            "--samples",
            "400",
            "--seed",
            "3",
            "--out",
            str(out),
            "--sigma",
            "attitude_deg=1.5",
            "--rate",
            "adaptive",
        )
    )
    assert code == 0
    text = capsys.readouterr().out
    for word in (
        "linearised mean",
        "unscented mean",
        "Monte Carlo mean",
        "pointing_loss",
        "Clopper-Pearson",
        "1.5 deg per body axis (given)",
    ):
        assert word in text
    png = (out / "propagate_link.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((out / "propagate_link.json").read_text())
    assert data["n_samples"] == 400 and data["seed"] == 3
    assert [s["stage"] for s in data["stages"]][-1] == "throughput"
    assert data["inputs"]["cov"][0][0] == pytest.approx(math.radians(1.5) ** 2)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (("tcm", "--sigma", "attitude_deg=1"), "unknown key 'attitude_deg'"),
        (("link", "--sigma", "attitude_deg"), "expected KEY=VALUE"),
        (("link", "--sigma", "attitude_deg=-1"), "must be finite and > 0"),
        (("tcm", "--offset-deg", "2"), "apply to the link chain only"),
        (("link", "--samples", "1"), "--samples: must be >= 2"),
    ],
)
def test_cli_refuses_bad_input_with_exit_code_2(argv, message, tmp_path, capsys):
    assert cli.main(_args(*argv, "--out", str(tmp_path / "x"))) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
