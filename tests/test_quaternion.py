"""The quaternion convention (sim.models.quaternion), pinned against scipy and gtsam."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from sim.models import quaternion as Q

finite = st.floats(-1.0, 1.0, allow_nan=False)
quats = (
    st.tuples(finite, finite, finite, finite)
    .filter(lambda t: sum(x * x for x in t) > 1e-3)
    .map(lambda t: Q.normalize(np.array(t)))
)
vectors = st.tuples(
    st.floats(-5, 5, allow_nan=False),
    st.floats(-5, 5, allow_nan=False),
    st.floats(-5, 5, allow_nan=False),
).map(np.array)


@settings(max_examples=100, deadline=None)
@given(quats)
def test_matrix_is_scipy_rotation_body_to_inertial(q):
    """scipy is scalar-last Hamilton: Rotation.from_quat(q_i_b) is R_i_b."""
    np.testing.assert_allclose(Q.to_matrix(q), Rotation.from_quat(q).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(Q.to_matrix(Q.from_scipy(Q.to_scipy(q))), Q.to_matrix(q), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(quats)
def test_gtsam_round_trip_and_matrix(q):
    """gtsam's Rot3.Quaternion is scalar-first (w, x, y, z); to_gtsam hides that."""
    rot3 = Q.to_gtsam(q)
    np.testing.assert_allclose(rot3.matrix(), Q.to_matrix(q), atol=1e-12)
    back = Q.from_gtsam(rot3)
    assert back[3] >= 0.0
    np.testing.assert_allclose(Q.to_matrix(back), Q.to_matrix(q), atol=1e-12)
    if q[3] > 1e-9:  # away from the half-turn sign ambiguity the numbers themselves come back
        np.testing.assert_allclose(back, q, atol=1e-12)
    # The explicit scalar-first construction, to show where the order flips.
    x, y, z, w = q
    np.testing.assert_allclose(
        gtsam.Rot3.Quaternion(w, x, y, z).matrix(), Q.to_matrix(q), atol=1e-12
    )


@settings(max_examples=100, deadline=None)
@given(quats)
def test_normalize_properizes(q):
    out = Q.normalize(-3.0 * q)
    assert out[3] >= 0.0
    assert abs(np.linalg.norm(out) - 1.0) < 1e-12
    np.testing.assert_allclose(Q.to_matrix(out), Q.to_matrix(q), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(quats, quats)
def test_multiply_composes_like_matrices(p, q):
    np.testing.assert_allclose(
        Q.to_matrix(Q.multiply(p, q)), Q.to_matrix(p) @ Q.to_matrix(q), atol=1e-12
    )
    expected = (Rotation.from_quat(p) * Rotation.from_quat(q)).as_matrix()
    np.testing.assert_allclose(Q.to_matrix(Q.multiply(p, q)), expected, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(quats, vectors)
def test_rotate_and_inverse(q, v):
    np.testing.assert_allclose(Q.rotate(q, v), Rotation.from_quat(q).apply(v), atol=1e-10)
    np.testing.assert_allclose(Q.rotate_inverse(q, Q.rotate(q, v)), v, atol=1e-10)


def test_omega_and_xi_forms_agree_with_derivative():
    """eq:att-kinematics-lf: 1/2 Omega(w) q == 1/2 Xi(q) w."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = Q.normalize(rng.normal(size=4))
        w = rng.normal(size=3)
        a = 0.5 * Q.omega_matrix(w) @ q
        b = 0.5 * Q.xi_matrix(q) @ w
        np.testing.assert_allclose(a, b, atol=1e-14)
        np.testing.assert_allclose(Q.derivative(q, w), a, atol=1e-14)


def test_kinematics_means_body_rates_and_body_to_inertial():
    """Integrating the paper's q_dot = 1/2 Omega(omega_b) q with constant body rate omega_b gives
    R_i_b(t) = R_i_b(0) exp(omega_b t): right multiplication, i.e. body rates, body-to-inertial.
    (scipy: Rotation.from_quat(q0) * Rotation.from_rotvec(omega_b t).)"""
    q0 = Q.normalize(np.array([0.3, -0.2, 0.5, 0.8]))
    w = np.array([0.02, -0.05, 0.03])
    t = 30.0
    sol = solve_ivp(lambda _t, q: 0.5 * Q.omega_matrix(w) @ q, (0, t), q0, rtol=1e-11, atol=1e-12)
    q_num = Q.normalize(sol.y[:, -1])
    expected = Rotation.from_quat(q0) * Rotation.from_rotvec(w * t)
    np.testing.assert_allclose(Q.to_matrix(q_num), expected.as_matrix(), atol=1e-8)
    np.testing.assert_allclose(Q.to_matrix(Q.propagate(q0, w, t)), expected.as_matrix(), atol=1e-12)
    # and gtsam agrees: Rot3 * Rot3.Expmap(w t)
    g = Q.to_gtsam(q0).compose(gtsam.Rot3.Expmap(w * t))
    np.testing.assert_allclose(g.matrix(), expected.as_matrix(), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(vectors)
def test_rotvec_round_trip_against_scipy(phi):
    phi = phi * (3.0 / max(1.0, np.linalg.norm(phi)))  # keep angle below pi
    q = Q.from_rotvec(phi)
    np.testing.assert_allclose(Q.to_matrix(q), Rotation.from_rotvec(phi).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(Q.to_rotvec(q), phi, atol=1e-9)


def test_error_rotvec_and_angle():
    q_ref = Q.normalize(np.array([0.1, 0.2, -0.3, 0.9]))
    phi = np.array([0.01, -0.02, 0.005])
    q = Q.multiply(q_ref, Q.from_rotvec(phi))
    np.testing.assert_allclose(Q.error_rotvec(q_ref, q), phi, atol=1e-12)
    assert abs(Q.angle_between(q_ref, q) - np.linalg.norm(phi)) < 1e-10
    assert abs(Q.angle_between(q, -q)) < 1e-7  # q and -q are one rotation


def test_bad_quaternion_raises():
    import pytest

    with pytest.raises(ValueError, match="quaternion"):
        Q.normalize(np.zeros(4))
    with pytest.raises(ValueError, match="quaternion"):
        Q.normalize(np.array([np.nan, 0, 0, 1]))


def test_compiled_rotation_matrix_equals_the_reference_bit_for_bit():
    """Q.to_matrix_kernel (the hot loops' compiled form) is Q.to_matrix, bit for bit."""
    rng = np.random.default_rng(11)
    for v in rng.normal(size=(200, 4)):
        q = Q.normalize(v)
        assert Q.to_matrix_kernel(q).tobytes() == Q.to_matrix(q).tobytes()


def test_multiply_rows_is_multiply_row_by_row_bit_for_bit():
    rng = np.random.default_rng(12)
    p = np.array([Q.normalize(v) for v in rng.normal(size=(50, 4))])
    q = Q.normalize(rng.normal(size=4))
    rows = Q.multiply_rows(p, q)
    for j in range(len(p)):
        assert rows[j].tobytes() == Q.multiply(p[j], q).tobytes()


def test_perturb_rows_kernel_is_the_scalar_composition_row_by_row():
    rng = np.random.default_rng(5)
    q = rng.standard_normal((64, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    phi = rng.standard_normal((64, 3)) * np.repeat([1e-4, 1e-9, 1.0, 3.0], 16)[:, None]
    phi[0] = 0.0  # the series branch at exactly zero
    q[1] = [1.0, 0.0, 0.0, 0.0]  # a half-turn with phi 0: the properisation's tie rule
    phi[1] = 0.0
    out = np.empty((64, 4))
    Q.perturb_rows_kernel(q, phi, out)
    want = np.array(
        [Q.normalize(Q.multiply(a, Q.from_rotvec(p))) for a, p in zip(q, phi, strict=True)]
    )
    np.testing.assert_allclose(out, want, rtol=0, atol=2e-16)
    assert np.all(out[:, 3] >= 0.0)
    with pytest.raises(ValueError, match="zero or non-finite"):
        Q.perturb_rows_kernel(np.full((1, 4), np.nan), np.zeros((1, 3)), out[:1])


def test_multiply_rows_kernel_is_multiply_row_by_row_bit_for_bit():
    rng = np.random.default_rng(6)
    p, q = rng.standard_normal((50, 4)), rng.standard_normal(4)
    out = np.empty((50, 4))
    Q.multiply_rows_kernel(p, q, out)
    for j in range(len(p)):
        assert out[j].tobytes() == Q.multiply(p[j], q).tobytes()
