"""The uncertainty propagation API (awareness.uncertainty.propagate): the three methods against
exact results, the Monte Carlo intervals' coverage, Jacobians, and refused inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from awareness.uncertainty.propagate import (
    Chain,
    Model,
    check_gaussian,
    linearised,
    monte_carlo,
    numerical_jacobian,
    propagate,
    psd_sqrt,
    unscented,
)

A = np.array([[1.0, 2.0], [0.5, -1.0], [3.0, 0.0]])
P2 = np.array([[2.0, 0.3], [0.3, 1.0]])


def _linear(jacobian: bool = True) -> Model:
    return Model(
        "linear",
        lambda x: x @ A.T + np.array([1.0, 0.0, -2.0]),
        ("a", "b"),
        ("m", "m"),
        ("p", "q", "r"),
        ("m", "m", "m"),
        jacobian=(lambda x: A) if jacobian else None,
    )


def _polar_rows(x: np.ndarray) -> np.ndarray:
    return np.column_stack([x[:, 0] * np.cos(x[:, 1]), x[:, 0] * np.sin(x[:, 1])])


def _polar_jacobian(x: np.ndarray) -> np.ndarray:
    r, th = x
    return np.array([[math.cos(th), -r * math.sin(th)], [math.sin(th), r * math.cos(th)]])


POLAR = Model(
    "polar_to_cartesian",
    _polar_rows,
    ("range", "bearing"),
    ("m", "rad"),
    ("x", "y"),
    ("m", "m"),
    jacobian=_polar_jacobian,
)


def _polar_exact(r0: float, sr: float, th0: float, sth: float):
    """Exact mean and covariance of (r cos th, r sin th) for independent Gaussian r, th: from
    the normal characteristic function, E[cos th] = cos(th0) exp(-s^2/2), E[sin th] = sin(th0)
    exp(-s^2/2), E[cos 2th] = cos(2 th0) exp(-2 s^2), E[sin 2th] = sin(2 th0) exp(-2 s^2), and
    E[r^2] = r0^2 + sr^2 (the moments behind the debiased converted measurements of Lerro &
    Bar-Shalom 1993, IEEE TAES 29(3))."""
    e1, e2, er2 = math.exp(-(sth**2) / 2), math.exp(-2 * sth**2), r0**2 + sr**2
    m = np.array([r0 * math.cos(th0) * e1, r0 * math.sin(th0) * e1])
    cxx = er2 * (1 + math.cos(2 * th0) * e2) / 2 - m[0] ** 2
    cyy = er2 * (1 - math.cos(2 * th0) * e2) / 2 - m[1] ** 2
    cxy = er2 * math.sin(2 * th0) * e2 / 2 - m[0] * m[1]
    return m, np.array([[cxx, cxy], [cxy, cyy]])


# --- the three methods against exact results ---------------------------------------------------


@pytest.mark.parametrize("analytic", [True, False])
def test_linear_model_all_methods_give_a_p_a_transpose(analytic):
    mean = np.array([1.0, 2.0])
    exact_mean, exact_cov = A @ mean + np.array([1.0, 0.0, -2.0]), A @ P2 @ A.T
    r = propagate(_linear(analytic), mean, P2, n_samples=20_000, seed=11)
    lin, ut, mc = r.final.linear, r.final.unscented, r.final.monte_carlo
    np.testing.assert_allclose(lin.mean, exact_mean, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(lin.cov, exact_cov, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ut.mean, exact_mean, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ut.cov, exact_cov, rtol=1e-12, atol=1e-12)
    lo, hi = mc.mean_interval(0.999)
    assert np.all((lo <= exact_mean) & (exact_mean <= hi))
    vlo, vhi = mc.variance_interval(0.999)
    assert np.all((vlo <= np.diag(exact_cov)) & (np.diag(exact_cov) <= vhi))
    # every entry of the sample covariance within 4 standard errors of the exact one
    # (Var(s_ij) = (P_ii P_jj + P_ij^2) / n for Gaussian rows, Anderson 2003 sec. 3.3)
    se = np.sqrt((np.outer(np.diag(exact_cov), np.diag(exact_cov)) + exact_cov**2) / mc.n)
    assert np.all(np.abs(mc.cov - exact_cov) < 4.0 * se)


def test_polar_to_cartesian_linearisation_is_wrong_where_ut_and_mc_are_not():
    # The textbook case (Julier & Uhlmann 1997, SPIE 3068; Simon 2006, Optimal State
    # Estimation, sec. 14.1): a range of 1 with a 15 deg bearing error. Exact: E[y] =
    # exp(-s^2/2) = 0.96631 (not 1); var(y) = 0.002568, var(x) = 0.064074 (_polar_exact).
    r0, sr, th0, sth = 1.0, 0.02, math.pi / 2, math.radians(15.0)
    m_exact, c_exact = _polar_exact(r0, sr, th0, sth)
    assert m_exact[1] == pytest.approx(0.96631, abs=1e-5)
    r = propagate(POLAR, [r0, th0], np.diag([sr**2, sth**2]), n_samples=40_000, seed=97)
    lin, ut, mc = r.final.linear, r.final.unscented, r.final.monte_carlo
    lo, hi = mc.mean_interval(0.999)
    vlo, vhi = mc.variance_interval(0.999, "bootstrap", 400)
    # Monte Carlo covers the exact values
    assert lo[1] <= m_exact[1] <= hi[1]
    assert np.all((vlo <= np.diag(c_exact)) & (np.diag(c_exact) <= vhi))
    # linearisation: the mean of y is 1, 0.034 (about 40 interval half-widths) too high, and
    # var(y) 0.0004 (the range's alone), a sixth of the truth
    assert lin.mean[1] == pytest.approx(1.0)
    assert lin.mean[1] - hi[1] > 20 * (hi[1] - lo[1]) / 2
    assert lin.cov[1, 1] < 0.2 * vlo[1]
    # the unscented transform: the mean inside Monte Carlo's interval, the variances within
    # 0.2 % (x) and 5 % (y: its points at sqrt(3) sigma overstate it by 4 %) of the exact
    assert lo[1] <= ut.mean[1] <= hi[1]
    assert ut.mean[1] == pytest.approx(m_exact[1], abs=1e-4)
    assert ut.cov[0, 0] == pytest.approx(c_exact[0, 0], rel=2e-3)
    assert ut.cov[1, 1] == pytest.approx(c_exact[1, 1], rel=5e-2)


def test_unscented_is_exact_for_a_quadratic_along_one_axis_with_a_singular_covariance():
    # y = x1^2 with x ~ N(0, diag(s^2, 0)): E y = s^2, var y = 2 s^4 (Gaussian fourth moment
    # 3 s^4); the Julier points at sqrt(3) s match it exactly. The covariance is singular:
    # the eigen square root takes it (filterpy's Cholesky would refuse it).
    square = Model("square", lambda x: x[:, :1] ** 2, ("x1", "x2"), ("1", "1"), ("y",), ("1",))
    s = 0.3
    (ut,) = unscented(square, [0.0, 0.0], np.diag([s**2, 0.0]))
    assert ut.mean[0] == pytest.approx(s**2, rel=1e-12)
    assert ut.cov[0, 0] == pytest.approx(2 * s**4, rel=1e-12)
    (lin,) = linearised(square, [0.0, 0.0], np.diag([s**2, 0.0]))
    assert lin.mean[0] == 0.0 and lin.cov[0, 0] == 0.0  # no gradient at the mean


# --- Monte Carlo intervals: they cover the truth as often as they say ---------------------------


def _coverage_band(reps: int, p: float) -> tuple[int, int]:
    """Counts a binomial(reps, p) falls outside with probability 1e-4 (two-sided)."""
    return int(stats.binom.ppf(5e-5, reps, p)), int(stats.binom.isf(5e-5, reps, p))


def test_monte_carlo_intervals_cover_the_true_values_at_their_confidence():
    # 2000 seeded experiments of n = 6 samples of y = A x: the t-interval of the mean and the
    # chi-square interval of the variance (exact for Gaussian outputs) cover the exact values
    # 95 % of the time (a z-interval would cover 0.89 at n = 6, outside the band), and the
    # Clopper-Pearson interval of P(p > 5) covers the exact tail at least 95 % of the time.
    reps, n, conf = 2000, 6, 0.95
    mean = np.array([1.0, 2.0])
    model = _linear()
    exact_mean = (A @ mean + np.array([1.0, 0.0, -2.0]))[0]
    exact_var = (A @ P2 @ A.T)[0, 0]
    exact_tail = float(stats.norm.sf(5.0, exact_mean, math.sqrt(exact_var)))
    hits = np.zeros(3, dtype=int)
    for seed in np.random.SeedSequence(2024).spawn(reps):
        (d,) = monte_carlo(model, mean, P2, n, seed)
        lo, hi = d.mean_interval(conf)
        vlo, vhi = d.variance_interval(conf)
        tail = d.tail_probability(5.0, "p", above=True, confidence=conf)
        hits += [
            lo[0] <= exact_mean <= hi[0],
            vlo[0] <= exact_var <= vhi[0],
            tail.low <= exact_tail <= tail.high,
        ]
    band = _coverage_band(reps, conf)
    assert band[0] <= hits[0] <= band[1], hits
    assert band[0] <= hits[1] <= band[1], hits
    assert hits[2] >= band[0], hits  # Clopper-Pearson is conservative: at least 95 %


def test_bootstrap_variance_interval_covers_a_skewed_output():
    # y = x^2, x ~ N(0, 1): var y = 2 (chi-square, 1 dof), kurtosis 15: the bootstrap interval
    # covers it where the chi-square interval (normal theory, much narrower) need not.
    square = Model("square", lambda x: x**2, ("x",), ("1",), ("y",), ("1",))
    (d,) = monte_carlo(square, [0.0], [[1.0]], 20_000, seed=5)
    blo, bhi = d.variance_interval(0.99, "bootstrap", 500)
    clo, chi = d.variance_interval(0.99, "chi2")
    assert blo[0] <= 2.0 <= bhi[0]
    assert (bhi - blo)[0] > 2.0 * (chi - clo)[0]
    again = d.variance_interval(0.99, "bootstrap", 500)
    assert np.array_equal(again[0], blo) and np.array_equal(again[1], bhi)  # seeded


def test_tail_probabilities_gaussian_and_clopper_pearson():
    mean = [1.0, 2.0]
    r = propagate(_linear(), mean, P2, n_samples=5000, seed=3)
    exact_mean, exact_std = 6.0, math.sqrt((A @ P2 @ A.T)[0, 0])
    lin = r.final.linear.tail_probability(8.0, "p")
    assert lin.probability == pytest.approx(stats.norm.sf(8.0, exact_mean, exact_std))
    below = r.final.linear.tail_probability(8.0, 0, above=False)
    assert below.probability == pytest.approx(1.0 - lin.probability)
    mc = r.final.monte_carlo.tail_probability(8.0, "p", confidence=0.999)
    assert mc.count == int(np.sum(r.final.monte_carlo.samples[:, 0] > 8.0))
    assert mc.low <= lin.probability <= mc.high
    # Clopper-Pearson of 0 successes in n: [0, 1 - (alpha/2)^(1/n)] (Clopper & Pearson 1934)
    # the beta form agrees with scipy's exact interval (binomtest's root finding)
    ci = stats.binomtest(mc.count, mc.n).proportion_ci(confidence_level=0.999, method="exact")
    assert (mc.low, mc.high) == pytest.approx((ci.low, ci.high), rel=1e-9)
    none = r.final.monte_carlo.tail_probability(1e6, 0, confidence=0.95)
    assert none.count == 0 and none.low == 0.0
    assert none.high == pytest.approx(1.0 - 0.025 ** (1.0 / 5000), rel=1e-9)


def test_monte_carlo_is_repeatable_from_its_seed_and_takes_a_sample_set():
    a = monte_carlo(_linear(), [1.0, 2.0], P2, 100, seed=np.random.SeedSequence(8))
    b = monte_carlo(_linear(), [1.0, 2.0], P2, 100, seed=8)
    c = monte_carlo(_linear(), [1.0, 2.0], P2, 100, seed=9)
    assert np.array_equal(a[0].samples, b[0].samples)
    assert not np.array_equal(a[0].samples, c[0].samples)
    x = np.random.default_rng(1).normal(size=(50, 2))
    r = propagate(_linear(), samples=x, seed=1)
    np.testing.assert_array_equal(r.final.monte_carlo.samples, _linear()(x))
    np.testing.assert_allclose(r.input.mean, x.mean(axis=0))
    np.testing.assert_allclose(r.final.linear.mean, _linear()(x.mean(axis=0)))


def test_psd_sqrt_and_the_sampler_reproduce_the_covariance():
    S = psd_sqrt(P2)
    np.testing.assert_allclose(S.T @ S, P2, rtol=1e-14)
    (d,) = monte_carlo(
        Model("id", lambda x: x, ("a", "b"), ("1", "1"), ("a", "b"), ("1", "1")),
        [0.0, 0.0],
        P2,
        50_000,
        seed=4,
    )
    se = np.sqrt((np.outer(np.diag(P2), np.diag(P2)) + P2**2) / d.n)
    assert np.all(np.abs(d.cov - P2) < 4.0 * se)


# --- chains and Jacobians ------------------------------------------------------------------------


def test_chain_reports_every_stage_and_linearises_by_the_chain_rule():
    double = Model(
        "double", lambda y: 2.0 * y[:, :1] - y[:, 1:2], ("x", "y"), ("m", "m"), ("z",), ("m",)
    )
    chain = Chain([POLAR, double])
    mean, cov = np.array([1.0, 0.3]), np.diag([0.01**2, 0.02**2])
    r = propagate(chain, mean, cov, n_samples=2000, seed=1)
    assert [s.name for s in r.stages] == ["polar_to_cartesian", "double"]
    assert r.stages[0].monte_carlo.samples.shape == (2000, 2)
    J = np.array([[2.0, -1.0]]) @ _polar_jacobian(mean)
    np.testing.assert_allclose(r.final.linear.cov, J @ cov @ J.T, rtol=1e-8)
    np.testing.assert_allclose(
        r.final.monte_carlo.samples, double(r.stages[0].monte_carlo.samples), rtol=0, atol=0
    )


@pytest.mark.parametrize("point", [(1.0, 0.3), (2.5, -2.0), (0.1, math.pi / 2)])
def test_numerical_jacobian_matches_the_analytic_one(point):
    x = np.array(point)
    np.testing.assert_allclose(
        numerical_jacobian(POLAR, x), _polar_jacobian(x), rtol=1e-8, atol=1e-9
    )
    np.testing.assert_allclose(
        numerical_jacobian(POLAR, x, step=[1e-4, 1e-4]), _polar_jacobian(x), rtol=1e-7, atol=1e-8
    )


# --- refused inputs: each error names the argument -----------------------------------------------


@pytest.mark.parametrize(
    ("mean", "cov", "match"),
    [
        ([1.0, 2.0], np.ones((2, 3)), "cov must be square"),
        ([1.0, 2.0], np.eye(3), "cov must be 2x2"),
        ([1.0, 2.0], [[1.0, 2.0], [2.0, 1.0]], "cov must be positive semi-definite"),
        ([1.0, 2.0], [[1.0, 0.5], [0.0, 1.0]], "cov must be symmetric"),
        ([1.0, np.nan], np.eye(2), "mean must be finite"),
        ([1.0, 2.0], [[1.0, np.inf], [np.inf, 1.0]], "cov must be finite"),
        ([[1.0, 2.0]], np.eye(2), "mean must be 1-D"),
        ([1.0, 2.0, 3.0], np.eye(3), "mean must have 2 components"),
        ([], np.zeros((0, 0)), "mean must have at least one component"),
        ("ab", np.eye(2), "mean must be an array of real numbers"),
    ],
)
def test_bad_gaussians_are_refused_naming_the_argument(mean, cov, match):
    for method in ("linear", "unscented", "monte_carlo"):
        with pytest.raises(ValueError, match=match):
            propagate(_linear(), mean, cov, methods=[method], seed=0)


def test_other_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="n_samples must be an int >= 2, got 0"):
        propagate(_linear(), [1.0, 2.0], P2, n_samples=0, seed=0)
    with pytest.raises(ValueError, match="samples must hold at least 2 rows"):
        propagate(_linear(), samples=np.ones((1, 2)))
    with pytest.raises(ValueError, match="samples must have 2 columns"):
        propagate(_linear(), samples=np.ones((5, 3)))
    with pytest.raises(ValueError, match="samples must be finite"):
        propagate(_linear(), samples=[[1.0, 2.0], [np.nan, 1.0]])
    with pytest.raises(ValueError, match="either samples or"):
        propagate(_linear(), [1.0, 2.0], P2, samples=np.ones((5, 2)))
    with pytest.raises(ValueError, match="mean and cov are required"):
        propagate(_linear(), [1.0, 2.0])
    with pytest.raises(ValueError, match="methods must be a non-empty subset"):
        propagate(_linear(), [1.0, 2.0], P2, methods=["kalman"])
    with pytest.raises(ValueError, match="seed must be an int >= 0"):
        propagate(_linear(), [1.0, 2.0], P2, seed=-1)
    with pytest.raises(ValueError, match="points must be filterpy sigma points for 2"):
        unscented(_linear(), [1.0, 2.0], P2, points=object())
    d = propagate(_linear(), [1.0, 2.0], P2, methods=["linear"]).final.linear
    with pytest.raises(ValueError, match="Monte Carlo results"):
        d.mean_interval()
    with pytest.raises(ValueError, match="component must be one of"):
        d.tail_probability(0.0, "nope")


def test_bad_models_and_wiring_are_refused():
    with pytest.raises(ValueError, match="output_units must have one unit per name"):
        Model("m", lambda x: x, ("a",), ("1",), ("b", "c"), ("1",))
    with pytest.raises(ValueError, match="input_names must be a sequence of strings"):
        Model("m", lambda x: x, "a", ("1",), ("b",), ("1",))
    with pytest.raises(ValueError, match=r"stage 'polar_to_cartesian' takes \(range \[m\]"):
        Chain([_linear(), POLAR])
    wrong = Model("wrong", lambda x: x[:, :1], ("a", "b"), ("m", "m"), ("y", "z"), ("1", "1"))
    with pytest.raises(ValueError, match=r"model 'wrong' must return shape \(4, 2\)"):
        monte_carlo(wrong, [0.0, 0.0], np.eye(2), 4, 0)
    nan = Model("log", lambda x: np.where(x > 0, x, np.nan), ("x",), ("1",), ("y",), ("1",))
    with pytest.raises(ValueError, match="model 'log' gave a non-finite output"):
        monte_carlo(nan, [0.0], [[1.0]], 100, 0)
    badjac = Model("j", lambda x: x, ("x",), ("1",), ("y",), ("1",), jacobian=lambda x: np.eye(2))
    with pytest.raises(ValueError, match=r"jacobian must return shape \(1, 1\)"):
        linearised(badjac, [0.0], [[1.0]])


def test_check_gaussian_symmetrises_within_rounding():
    P = np.array([[1.0, 0.3 + 1e-13], [0.3, 1.0]])
    _, Q = check_gaussian([0.0, 0.0], P)
    assert np.array_equal(Q, Q.T)
