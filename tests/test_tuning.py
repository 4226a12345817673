"""Estimator tuning by likelihood (awareness.tuning): the replay is the onboard filter, a noise
figure mis-set by 10x is fitted back within a stated factor with NIS and NEES back inside
their chi-square bands, a figure the data cannot hold is reported so, bad inputs are refused
naming the argument.

Seeded runs: two of 30 min (seeds 20 and 21), simulated once for the module. The bands are at
99 %: several streams and blocks are asserted at once, and a consistent filter leaves each
outside a 99 % band once in a hundred. The factors stated come from the curvature of the
likelihood (the 95 % factor of each fit is printed by ``awareness tune``; measured on 2 x 30
min, seeds 11-12 and 100-101: star tracker x/1.02, ARW x/1.09, current noise x/1.2).
"""

from __future__ import annotations

import argparse
import math
from types import SimpleNamespace

import numpy as np
import pytest

from awareness.harness.runner import simulate
from awareness.tuning import cli
from awareness.tuning.fit import (
    _LR_95,
    _standard_errors,
    effective_count,
    fit,
    log_likelihood,
    tune,
)
from awareness.tuning.replay import (
    nominal_parameters,
    record_runs,
    replay,
    resolve_parameters,
    run_data,
    truth_parameters,
)
from sim.scenario import default_scenario

SEEDS = (20, 21)
DURATION_S = 1800.0


@pytest.fixture(scope="module")
def runs():
    return record_runs(default_scenario(), SEEDS, DURATION_S)


def _ratio(fitted: float, truth: float) -> float:
    """How far a fitted value is from the truth, as a factor >= 1."""
    r = fitted / truth
    return max(r, 1.0 / r)


def _side(consistency, kind: str, key: str) -> str:
    mean, band = getattr(consistency, kind)[key]
    return "in" if band.contains(mean) else ("low" if mean < band.lo else "high")


def test_the_replay_is_the_onboard_filter(runs):
    # Cross-check: the standalone filters fed the recorded samples give the onboard filters'
    # NIS, sample by sample, once the different initial draws are forgotten (5 min; the SoC's
    # slower, 15 min).
    run = runs[0]
    log = run.onboard_innovations
    for filter, sensor, after_s, tol in (
        ("attitude", "star_tracker_1", 300.0, 1e-3),
        ("soc", "battery_voltage_1", 900.0, 1e-2),
    ):
        rep = replay(run, filter).innovations
        on = (log["sensor_id"] == sensor) & log["accepted"] & (log["dof"] > 0)
        mine = rep["sensor_id"] == sensor
        t, i_on, i_rep = np.intersect1d(log["t_s"][on], rep["t_s"][mine], return_indices=True)
        assert t.size == on.sum() == mine.sum()  # the same updates, no more, no fewer
        late = t > run.t0_s + after_s
        d = np.abs(log["nis"][on][i_on][late] - rep["nis"][mine][i_rep][late])
        assert late.sum() > 50 and float(d.max()) < tol


def test_star_tracker_noise_mis_set_10x_is_fitted_back(runs):
    t = tune(runs, "attitude", ["sigma_cross_rad"], 10.0, probability=0.99)
    truth = truth_parameters(runs[0].design, runs[0].estimation, "attitude")["sigma_cross_rad"]
    assert t.fit.identified("sigma_cross_rad")
    assert _ratio(t.fit.values["sigma_cross_rad"], truth) < 1.1
    assert t.fit.factor("sigma_cross_rad") < 1.1
    # Before: the tracker trusted 100x too little across its boresight: NIS about 1 of 3, and
    # NEES about 2 of 3 (steady state of the scalar filter per cross axis, gain K ~ sqrt(Q/R'):
    # its P ~ sqrt(Q R') against an error variance ~ (Q + K^2 R) / 2K, half of it); after: in
    for kind, key in (("nis", "star_tracker"), ("nees", "attitude")):
        assert _side(t.before, kind, key) == "low", (kind, key)
        assert _side(t.after, kind, key) == "in", (kind, key)


def test_gyro_arw_mis_set_a_tenth_is_fitted_back(runs):
    t = tune(runs, "attitude", ["sigma_v_rad_sqrt_s"], 0.1, probability=0.99)
    name = "sigma_v_rad_sqrt_s"
    truth = truth_parameters(runs[0].design, runs[0].estimation, "attitude")[name]
    assert t.fit.identified(name)
    # 1.3x: the 95 % factor is 1.09 on 2 x 30 min, and the fit leans 3-8 % high (the filter
    # holds each gyro rate over its 0.1 s, the truth's rate moves within it)
    assert _ratio(t.fit.values[name], truth) < 1.3
    # Before: the gyro trusted 10x too much: overconfident in both NIS and NEES; after: inside
    for kind, key in (("nis", "star_tracker"), ("nees", "attitude"), ("nees", "attitude+bias")):
        assert _side(t.before, kind, key) == "high", (kind, key)
        assert _side(t.after, kind, key) == "in", (kind, key)
    lo, hi = t.fit.ratio[name]
    assert max(lo, hi) < -100.0  # the likelihood holds the ARW tightly


def test_gyro_rrw_is_not_identified_in_half_an_hour(runs):
    # The bias walks sigma_u sqrt(1800 s) = 1.3e-8 rad/s in the run; between two tracker
    # updates (1 s) that is 1e-8 rad against the tracker's 2e-4: the likelihood cannot tell a
    # tenth of the truth's rate random walk from it, while a tenth of the angle random walk
    # costs it thousands (the Allan deviations cross at sqrt(3) sigma_v / sigma_u = 47 h;
    # awareness.tuning.fit's docstring). fit() then reports it not identified
    # (test_attitude_tuned_jointly_from_10x, slow).
    nominal = _nominal(runs, "attitude")
    ll = log_likelihood(runs, "attitude")
    for name, tenth in (("sigma_u_rad_s1p5", "flat"), ("sigma_v_rad_sqrt_s", "steep")):
        change = log_likelihood(runs, "attitude", {name: 0.1 * nominal[name]}) - ll
        assert (abs(change) < _LR_95) == (tenth == "flat"), (name, change)
        assert tenth == "flat" or change < -1000.0


def test_soc_current_noise_mis_set_10x_is_fitted_back(runs):
    name = "current_sigma_a"
    t = tune(runs, "soc", [name], 10.0, probability=0.99)
    truth = truth_parameters(runs[0].design, runs[0].estimation, "soc")[name]
    assert t.fit.identified(name)
    # 1.5x: the 95 % factor is about 1.2, and the fit leans low (0.82-0.85x on seeds 11-12 and
    # 20-21): it trades the current's share of the voltage noise against the allowance
    assert _ratio(t.fit.values[name], truth) < 1.5
    for kind, key in (("nis", "battery_voltage"), ("nees", "soc")):
        assert _side(t.before, kind, key) == "low"
        assert getattr(t.after, kind)[key][0] > 10.0 * getattr(t.before, kind)[key][0]
    # What the current noise cannot mend, both still conservative, each asserted so that
    # mending it fails here: the voltage NIS with the [estimation] resistance allowance at its
    # 0.03 (README, "Consistency"; fitting the allowance too mends it:
    # test_soc_tuned_jointly, slow), and the SoC NEES of a short run, which the filter's
    # current-bias prior (CoulombCountingSoC sigma_bias0_a, 0.05 A, not a noise figure) holds
    # high while the truth's sensor has no bias (8 runs of 30 min at the nominal figures:
    # NEES 0.52, below its 99 % band [0.54, 1.63]; with the prior at 1e-4 A, 0.78, inside)
    assert _side(t.after, "nis", "battery_voltage") == "low"
    assert _side(t.after, "nees", "soc") == "low"


# The joint fits on the first run alone (30 min): the suite's default size (both runs took
# 100 s of the suite's 2 cores; the README's figures are from two runs).
@pytest.mark.slow
def test_soc_tuned_jointly(runs):
    t = tune(runs[:1], "soc", None, 10.0, probability=0.99)  # current noise, allowance; 10x
    truth = truth_parameters(runs[0].design, runs[0].estimation, "soc")["current_sigma_a"]
    assert _ratio(t.fit.values["current_sigma_a"], truth) < 1.3
    assert _side(t.before, "nis", "battery_voltage") == "low"
    assert _side(t.after, "nis", "battery_voltage") == "in"
    # the SoC NEES of a short run stays conservative (the bias prior: the test above)
    assert _side(t.before, "nees", "soc") == "low"
    assert _side(t.after, "nees", "soc") == "low"


@pytest.mark.slow
def test_attitude_tuned_jointly_from_10x(runs):
    t = tune(runs[:1], "attitude", None, 10.0, probability=0.99)  # ARW, RRW, tracker; 10x
    truth = truth_parameters(runs[0].design, runs[0].estimation, "attitude")
    for name, factor in (
        ("sigma_cross_rad", 1.1),
        ("sigma_about_rad", 1.1),
        ("sigma_v_rad_sqrt_s", 1.3),
    ):
        assert t.fit.identified(name) and _ratio(t.fit.values[name], truth[name]) < factor
    assert not t.fit.identified("sigma_u_rad_s1p5")
    for kind, key in (("nis", "star_tracker"), ("nees", "attitude")):
        assert _side(t.before, kind, key) == "low"
        assert _side(t.after, kind, key) == "in"


def _nominal(runs, filter: str) -> dict[str, float]:
    return nominal_parameters(runs[0].design, runs[0].estimation, filter)


# --- the statistics' helpers against reference values -----------------------------------


def test_standard_errors_of_a_quadratic_are_its_inverse_hessian():
    # -log-likelihood 0.5 x^T A x: the covariance of x is A^-1 exactly (a Gaussian's), so the
    # standard errors are sqrt(diag(A^-1)); central differences are exact on a quadratic.
    A = np.array([[400.0, 120.0], [120.0, 100.0]])
    se = _standard_errors(lambda x: 0.5 * float(np.asarray(x) @ A @ np.asarray(x)), np.zeros(2))
    np.testing.assert_allclose(se, np.sqrt(np.diag(np.linalg.inv(A))), rtol=1e-6)
    # a flat direction has no standard error (and leaves the other's its own curvature's)
    se = _standard_errors(lambda x: 200.0 * float(x[0]) ** 2, np.zeros(2))
    assert se[0] == pytest.approx(0.05, rel=1e-6) and math.isinf(se[1])


def test_effective_count_of_an_ar1_sequence():
    # An AR(1) sequence of lag-one correlation rho holds n (1 - rho) / (1 + rho) independent
    # values for its mean (Wilks 2011, eq. 5.12; 1 + 2 sum rho^k of Geyer's sum): 20000 at
    # rho = 0.8 hold 2222.
    rng = np.random.default_rng(3)
    x = np.empty(20000)
    x[0] = rng.standard_normal()
    for k in range(1, x.size):
        x[k] = 0.8 * x[k - 1] + 0.6 * rng.standard_normal()
    assert effective_count([x]) == pytest.approx(2222, rel=0.1)
    white = rng.standard_normal(2000)
    assert effective_count([white[:1000], white[1000:]]) > 1800
    assert effective_count([np.ones(5), np.ones(5)]) == 10  # no spread: as many as there are


# --- bad inputs -------------------------------------------------------------------------


def test_bad_inputs_are_refused_naming_the_argument(runs):
    with pytest.raises(ValueError, match="filter: unknown 'orbit'"):
        replay(runs[0], "orbit")
    with pytest.raises(ValueError, match="filter: unknown"):
        fit(runs, "kalman")
    with pytest.raises(ValueError, match="mis_set: must be a finite number > 0"):
        tune(runs, "soc", mis_set=0.0)
    with pytest.raises(ValueError, match="mis_set: must be a finite number > 0"):
        tune(runs, "soc", mis_set=-10.0)
    with pytest.raises(ValueError, match="parameter 'sigma_v_rad_sqrt_s': not one of the soc"):
        fit(runs, "soc", ["sigma_v_rad_sqrt_s"])
    with pytest.raises(ValueError, match="parameter sigma_cross_rad: must be a finite number > 0"):
        resolve_parameters(runs[0], "attitude", {"sigma_cross_rad": 0.0})
    with pytest.raises(ValueError, match="runs: at least one"):
        tune([], "attitude")
    with pytest.raises(ValueError, match="mis_set_names: 'sigma_u_rad_s1p5' is not one of"):
        tune(runs, "attitude", ["sigma_v_rad_sqrt_s"], mis_set_names=["sigma_u_rad_s1p5"])


def test_a_record_without_every_measurement_is_refused():
    with pytest.raises(ValueError, match=r"record\.measurements: none recorded"):
        run_data(SimpleNamespace(measurements=None))
    # the default record step (10 s) keeps one gyro sample in a hundred
    record = simulate(default_scenario(), seed=1, duration_s=60.0, record_measurements=True)
    with pytest.raises(ValueError, match=r"record\.measurements: the gyro's samples are 10 s"):
        run_data(record)


# --- the command line ---------------------------------------------------------------------


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="awareness tune")
    cli.add_arguments(parser)
    return parser.parse_args(argv)


def test_cli_prints_the_fit_and_the_consistency(capsys):
    argv = ["attitude", "--runs", "1", "--duration", "400", "--skip", "100"]
    assert cli.main(_parse([*argv, "--params", "sigma_cross_rad", "--seed", "5"])) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("sigma_cross_rad"))
    assert "x/" in row and "not identified" not in row  # fitted, with its factor
    fitted_over_truth = float(row.split()[4])
    assert 0.9 < fitted_over_truth < 1.1  # from 10x off
    assert "NIS star_tracker" in out and "NEES attitude" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["soc", "--mis-set", "0"], "--mis-set: must be a finite number > 0"),
        (["soc", "--mis-set", "-3"], "--mis-set: must be a finite number > 0"),
        (["soc", "--runs", "0"], "--runs: must be >= 1"),
        (["attitude", "--params", "current_sigma_a"], "--params: 'current_sigma_a' is not"),
        (["attitude", "--duration", "2min"], "--duration: must be longer than --skip"),
        (["attitude", "--duration", "soon"], "--duration: expected seconds"),
    ],
)
def test_cli_refuses_bad_arguments_before_simulating(argv, message, capsys):
    assert cli.main(_parse(argv)) == 2
    assert message in capsys.readouterr().err


def test_cli_refuses_an_unknown_filter(capsys):
    with pytest.raises(SystemExit) as exc:
        _parse(["orbit"])
    assert exc.value.code == 2
    assert "argument filter: invalid choice: 'orbit'" in capsys.readouterr().err
