"""The estimator interface (awareness.onboard.estimation.core), through a 1-D random-walk filter.

The scalar Kalman filter's steady state is known in closed form: for a random walk with process
PSD q observed every dt with noise variance r, the steady-state prior variance P- solves
P-^2 - q dt P- - q dt r = 0 (Brown & Hwang 2012, sec. 4.5; the discrete Riccati equation), so
P- = (q dt + sqrt(q^2 dt^2 + 4 q dt r)) / 2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from awareness.onboard.estimation.core import (
    REJECT_REASONS,
    Estimator,
    EstimatorInputError,
    chi2_gate,
    joseph_update,
    time_key,
)
from sim.models.interfaces import Measurement


class RandomWalk(Estimator):
    labels = ("x_m",)

    def __init__(self, t0_s=0.0, x0=0.0, p0=1.0, q=0.01, gate_probability=1 - 1e-6):
        super().__init__("random_walk", t0_s, gate_probability)
        self.x = np.array([x0])
        self.P = np.array([[p0]])
        self.q = q

    def _propagate(self, t_s, u=None):
        self.P = self.P + self.q * (t_s - self.t_s)

    def _update(self, m):
        if m.sensor_id != "pos":
            return self.reject(m, "unused", "not a position")
        z = np.asarray(m.value, dtype=float)
        if z.shape != (1,):
            return self.reject(m, "shape", f"value of shape {z.shape}, expected (1,)")
        H = np.eye(1)
        rec, dx, P = self.kalman_update(m, self.P, z - self.x, H, m.cov)
        if rec.accepted:
            self.x, self.P = self.x + dx, P
        return rec

    def _mean(self):
        return self.x

    def _cov(self):
        return self.P

    def _copy(self):
        twin = RandomWalk(self.t_s, 0.0, 1.0, self.q, self.gate_probability)
        twin.x, twin.P = self.x.copy(), self.P.copy()
        return twin


def meas(t, z, sid="pos", r=0.04, valid=True):
    return Measurement.trusted(t, sid, np.atleast_1d(np.asarray(z, float)), np.eye(1) * r, t, valid)


def test_steady_state_variance_matches_the_riccati_solution():
    f = RandomWalk(q=0.01, gate_probability=None)  # the variance does not depend on z
    rng = np.random.default_rng(1)
    for k in range(1, 200):
        assert f.update(meas(float(k), rng.normal())).accepted
    q, dt, r = 0.01, 1.0, 0.04
    p_prior = (q * dt + math.sqrt((q * dt) ** 2 + 4 * q * dt * r)) / 2
    p_post = p_prior * r / (p_prior + r)
    assert f.estimate.P[0, 0] == pytest.approx(p_post, rel=1e-9)


def test_innovation_record_carries_nis_and_loglikelihood():
    f = RandomWalk(p0=1.0, q=0.0)
    rec = f.update(meas(0.0, 2.0, r=1.0))
    # nu = 2, S = P + R = 2: NIS = 4/2 = 2; log N(2; 0, 2) = -0.5 (2 + ln 2 + ln 2 pi)
    assert rec.accepted and rec.dof == 1
    assert rec.nis == pytest.approx(2.0)
    assert rec.log_likelihood == pytest.approx(-0.5 * (2.0 + math.log(2.0) + math.log(2 * math.pi)))
    assert f.drain() == [rec] and f.innovations == []


@pytest.mark.parametrize(
    ("m", "reason"),
    [
        (meas(5.0, math.nan), "not_finite"),
        (meas(5.0, math.inf), "not_finite"),
        (meas(math.nan, 0.0), "not_finite"),
        (meas(5.0, 0.0, valid=False), "invalid"),
        (meas(5.0, [0.0, 1.0]), "shape"),
        (meas(5.0, 0.0, sid="other"), "unused"),
        (meas(1.0, 0.0), "out_of_order"),
        (meas(2.0, 0.0), "duplicate"),
        (meas(5.0, 1e3), "gated"),
    ],
)
def test_bad_measurements_are_rejected_with_their_reason(m, reason):
    f = RandomWalk()
    f.update(meas(2.0, 0.1))
    before = f.estimate
    rec = f.update(m)
    assert not rec.accepted and rec.reason == reason and rec.reason in REJECT_REASONS
    assert m.sensor_id in rec.detail
    after = f.estimate
    assert np.all(np.isfinite(after.x)) and np.all(np.isfinite(after.P))
    assert after.x[0] == before.x[0]
    if reason == "gated":
        assert rec.nis > chi2_gate(1, 1 - 1e-6)


def test_predict_backwards_raises_and_peek_leaves_the_filter_alone():
    f = RandomWalk(t0_s=10.0)
    with pytest.raises(EstimatorInputError, match="before the filter's time"):
        f.predict(5.0)
    e = f.peek(20.0)
    assert e.t_s == 20.0 and f.t_s == 10.0
    assert e.P[0, 0] == pytest.approx(1.0 + 0.01 * 10.0)
    with pytest.raises(ValueError):
        e.x[0] = 1.0  # snapshots are read-only


def test_joseph_update_refuses_a_covariance_that_is_not_positive_definite():
    P = np.eye(2)
    H = np.array([[1.0, 0.0]])
    assert joseph_update(P, np.array([[0.5], [0.0]]), H, np.eye(1)) is not None
    assert joseph_update(P, np.array([[math.nan], [0.0]]), H, np.eye(1)) is None


def test_time_key_puts_bad_times_first():
    ms = [meas(3.0, 0), meas(1.0, 0), meas(math.nan, 0)]
    assert [m.t_s for m in sorted(ms, key=time_key)][1:] == [1.0, 3.0]
    assert time_key(meas(2.5, 0)) == 2.5 and time_key(meas(math.inf, 0)) == -math.inf


@pytest.mark.parametrize(("n", "m"), [(1, 1), (6, 3), (12, 2), (3, 1)])
def test_compiled_kalman_update_equals_the_numpy_reference(n, m):
    """kalman_kernel against the numpy formulas (joseph_update, innovation_stats) on random
    positive-definite covariances: the same update to rounding."""
    from awareness.onboard.estimation.core import innovation_stats, kalman_kernel, symmetrize

    rng = np.random.default_rng(n * 10 + m)
    for _ in range(20):
        A = rng.normal(size=(n, n))
        P = A @ A.T + 0.1 * np.eye(n)
        B = rng.normal(size=(m, m))
        R = B @ B.T + 0.05 * np.eye(m)
        H = rng.normal(size=(m, n))
        nu = rng.normal(size=m)
        code, nis, ll, dx, P_new, S = kalman_kernel(P, H, R, nu)
        S_ref = symmetrize(H @ P @ H.T + R)
        K = np.linalg.solve(S_ref, H @ P).T
        assert code == 0
        np.testing.assert_allclose(S, S_ref, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(dx, K @ nu, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(P_new, joseph_update(P, K, H, R), rtol=1e-9, atol=1e-12)
        nis_ref, ll_ref = innovation_stats(nu, S_ref)
        assert nis == pytest.approx(nis_ref, rel=1e-10) and ll == pytest.approx(ll_ref, rel=1e-10)


def test_compiled_kalman_update_flags_a_covariance_that_is_not_positive_definite():
    from awareness.onboard.estimation.core import kalman_kernel

    P, H = np.eye(2), np.array([[1.0, 0.0]])
    code, *_ = kalman_kernel(P, H, np.array([[-2.0]]), np.array([0.1]))  # S = 1 - 2 < 0
    assert code == 1
    f = RandomWalk()
    rec = f.update(Measurement.trusted(1.0, "pos", np.array([0.0]), np.array([[-5.0]]), 1.0, True))
    assert not rec.accepted and rec.reason == "numerical"


@pytest.mark.parametrize("n", [1, 3, 6, 12])
def test_the_shared_compiled_cholesky_equals_numpy(n):
    """core.cholesky_lower, the one Cholesky of the estimators' kernels (the attitude sigma
    points and the orbit UKF's predict call it too), against np.linalg.cholesky; a matrix that
    is not positive definite, or not finite, is refused without raising."""
    from awareness.onboard.estimation.core import cholesky_lower

    rng = np.random.default_rng(n)
    for _ in range(20):
        A = rng.normal(size=(n, n))
        P = A @ A.T + 0.1 * np.eye(n)
        ok, L = cholesky_lower(P)
        assert ok
        np.testing.assert_allclose(L, np.linalg.cholesky(P), rtol=1e-12, atol=1e-14)
        assert np.all(np.triu(L, 1) == 0.0)
    bad = -np.eye(n)
    assert not cholesky_lower(bad)[0]
    inf = np.eye(n)
    inf[0, 0] = math.inf
    assert not cholesky_lower(inf)[0]
    if n > 1:
        indefinite = np.eye(n)
        indefinite[0, 1] = indefinite[1, 0] = 2.0
        assert not cholesky_lower(indefinite)[0]
