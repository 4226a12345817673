"""Orbit propagation model: navigation dynamics, its Jacobian, sphere of influence, RK4.

Paper, sec:navigation: eq:nav-lf, eq:nav-dynamics-lf, eq:nav-integrate-lf and the matrix
F^nav of gravity partials.

Centre of integration
---------------------
The paper integrates the spacecraft's position from the Sun and notes (after
eq:nav-integrate-lf) that the centre of integration must switch to the small body once the
spacecraft enters its sphere of influence, to keep the state numerically precise (near the
small body a heliocentric position of 1.5e11 m resolves only ~3e-5 m). Both centres use the same
function, :func:`nav_acceleration_i`, with a different ``center_gm`` and perturber list:

* Sun-centred: ``r_sc_center_i = r_sc_sun_i``, ``center_gm = GM_sun``,
  ``perturbers = [(r_sb_sun_i, GM_sb)]``.
* Small-body-centred: ``r_sc_center_i = r_sc_sb_i``, ``center_gm = GM_sb``,
  ``perturbers = [(r_sun_sb_i, GM_sun)]`` with ``r_sun_sb_i = -r_sb_sun_i``.

Each perturber enters through :func:`sim.models.gravity.third_body_acceleration`, direct plus
indirect term, because the centre itself is accelerated by it. The two descriptions are exact
and equivalent provided the small body's heliocentric motion is propagated with
``GM_sun + GM_sb`` (its two-body relative motion); ``tests/test_orbit.py`` checks this.
Switch with :func:`sphere_of_influence_m`; position and velocity translate by the small body's
heliocentric state.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numba
import numpy as np

from sim.models.gravity import (
    point_mass_acceleration,
    point_mass_gradient,
    third_body_acceleration,
    third_body_gradient,
)

__all__ = [
    "nav_acceleration_i",
    "nav_jacobian",
    "rk4_step",
    "sphere_of_influence_m",
]

#: A perturbing body: (its position from the centre of integration, inertial [m], its GM [m^3/s^2]).
Perturber = tuple[np.ndarray, float]


def nav_acceleration_i(
    r_sc_center_i: np.ndarray,
    center_gm: float,
    perturbers: Sequence[Perturber] = (),
    force_i: np.ndarray | None = None,
    mass_kg: float = 1.0,
) -> np.ndarray:
    """Spacecraft acceleration about the centre of integration [m/s^2] (eq:nav-dynamics-lf).

    ``-mu_c r/|r|^3 + sum_k third_body(r, r_k, mu_k) + force_i / mass_kg``, where ``force_i``
    [N, inertial] is the sum of the non-gravitational forces: SRP, other disturbances and thrust
    (``F^rho + F^d + u^nav``). ``perturbers``: pairs ``(r_body_center_i, gm)``; see the module
    docstring for the centre switch. ``force_i=None`` means no non-gravitational force.
    """
    a = point_mass_acceleration(r_sc_center_i, center_gm)
    for k, pert in enumerate(perturbers):
        try:
            r_body, gm_body = pert
        except (TypeError, ValueError):
            raise ValueError(
                f"perturbers[{k}] must be a pair (r_body_center_i, gm), got {pert!r}"
            ) from None
        a = a + third_body_acceleration(r_sc_center_i, r_body, gm_body)
    if force_i is not None:
        f = np.asarray(force_i, dtype=float)
        if f.shape != (3,) or not np.isfinite(float(f @ f)):
            raise ValueError(f"force_i must be a finite (3,) vector [N], got {force_i!r}")
        m = float(mass_kg)
        if not (np.isfinite(m) and m > 0.0):
            raise ValueError(f"mass_kg must be finite and > 0, got {mass_kg!r}")
        a = a + f / m
    return a


def nav_jacobian(
    r_sc_center_i: np.ndarray, center_gm: float, perturbers: Sequence[Perturber] = ()
) -> np.ndarray:
    """Jacobian ``A = df/dx`` (6x6) of ``x_dot = [v, a(r)]`` for ``x = [r, v]``, for EKFs.

    ``A = [[0, I], [G, 0]]`` with ``G = da/dr``, the paper's F^nav (sec:navigation): the sum of
    the point-mass gradients of the centre and of each perturber at the spacecraft. SRP and
    other forces are taken as independent of the state (process noise), as in the paper.
    The discrete transition matrix over a short step is ``expm(A dt)`` (scipy.linalg.expm) or
    ``I + A dt + (A dt)^2 / 2``.
    """
    G = point_mass_gradient(r_sc_center_i, center_gm)
    for k, pert in enumerate(perturbers):
        try:
            r_body, gm_body = pert
        except (TypeError, ValueError):
            raise ValueError(
                f"perturbers[{k}] must be a pair (r_body_center_i, gm), got {pert!r}"
            ) from None
        G = G + third_body_gradient(r_sc_center_i, r_body, gm_body)
    A = np.zeros((6, 6))
    A[0:3, 3:6] = np.eye(3)
    A[3:6, 0:3] = G
    return A


def sphere_of_influence_m(a_m: float, gm_body: float, gm_primary: float) -> float:
    """Laplace sphere-of-influence radius ``a (mu / mu_p)^(2/5)`` [m].

    Vallado 2013, eq. 12-3; Curtis 2014, eq. 8.55 (Earth: 9.25e5 km, Curtis Table A.2).
    ``a_m``: semi-major axis of the body's orbit about the primary [m].
    """
    a = float(a_m)
    if not (np.isfinite(a) and a > 0.0):
        raise ValueError(f"a_m must be finite and > 0 [m], got {a_m!r}")
    g = float(gm_body)
    if not (np.isfinite(g) and g >= 0.0):
        raise ValueError(f"gm_body must be finite and >= 0 [m^3/s^2], got {gm_body!r}")
    gp = float(gm_primary)
    if not (np.isfinite(gp) and gp > 0.0):
        raise ValueError(f"gm_primary must be finite and > 0 [m^3/s^2], got {gm_primary!r}")
    return a * (g / gp) ** 0.4


def rk4_step(
    f: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray, dt: float
) -> np.ndarray:
    """One classical fixed-step Runge-Kutta 4 step of ``x_dot = f(t, x)`` (eq:nav-integrate-lf).

    ``f`` takes ``(t, x)`` like scipy.integrate.solve_ivp. Written out rather than calling
    solve_ivp: the truth world is a multi-rate loop that holds commands (thrust, attitude)
    constant over each step, so it needs exactly one step from t to t+dt; solve_ivp's setup
    costs ~1 ms per call, against ~20 us here, over ~1e4-1e6 steps per run.
    """
    h = float(dt)
    if not np.isfinite(h):
        raise ValueError(f"dt must be finite [s], got {dt!r}")
    x0 = np.asarray(x, dtype=float)
    half = 0.5 * h
    k1 = np.asarray(f(t, x0), dtype=float)
    if k1.shape != x0.shape:
        raise ValueError(f"f must return an array of shape {x0.shape}, got {k1.shape}")
    k2 = f(t + half, x0 + half * k1)
    k3 = f(t + half, x0 + half * k2)
    k4 = f(t + h, x0 + h * k3)
    x1 = x0 + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    if not np.all(np.isfinite(x1)):
        raise ValueError("x or f(t, x) is not finite: RK4 step produced non-finite state")
    return x1


@numba.njit(cache=True)
def taylor_kernel(tau, r0, v0, a0, r_out, v_out):
    """Second-order Taylor step of several bodies at once: ``r = r0 + tau (v0 + tau/2 a0)``,
    ``v = v0 + tau a0`` for (N, 3) rows, into ``r_out`` and ``v_out`` (the World's truth between
    orbit steps; the arithmetic of its former numpy form, element by element)."""
    h = 0.5 * tau
    for i in range(r0.shape[0]):
        for k in range(3):
            r_out[i, k] = r0[i, k] + tau * (v0[i, k] + h * a0[i, k])
            v_out[i, k] = v0[i, k] + tau * a0[i, k]


# --- compiled kernels: the conic ephemerides and the truth's orbit step -------------------------
#
# Together in this file: they call one another (the truth's step calls the conic ephemerides).

_KEPLER_MAX_ITER = 60  # Newton from Vallado's starting values converges in a few


@numba.njit(cache=True)
def _kepler_elliptic(M, e):
    """E with E - e sin E = M (Newton; Vallado 2013 Algorithm 2), as environment's solver;
    NaN if it does not converge."""
    # math.remainder(M, 2 pi), exactly: fmod is exact, and the correction by 2 pi is exact
    # (Sterbenz) since |fmod| lies in [pi, 2 pi) when it applies.
    M = np.fmod(M, 2.0 * math.pi)
    if M > math.pi:
        M -= 2.0 * math.pi
    elif M < -math.pi:
        M += 2.0 * math.pi
    E = M + e if M > 0.0 else M - e
    if e > 0.8:
        E = (math.pi if M > 0.0 else -math.pi) if M != 0.0 else 0.0
    prev = math.inf
    for _ in range(_KEPLER_MAX_ITER):
        f = E - e * math.sin(E) - M
        dE = f / (1.0 - e * math.cos(E))
        E -= dE
        adE = abs(dE)
        if adE <= 1e-15 * max(1.0, abs(E)) or (adE >= prev and adE <= 1e-10):
            return E
        prev = adE
    return math.nan


@numba.njit(cache=True)
def _kepler_hyperbolic(M, e):
    """H with e sinh H - H = M (Newton; Vallado 2013 Algorithm 4); NaN if not converged."""
    H = math.log(2.0 * abs(M) / e + 1.8)
    if M < 0.0:
        H = -H
    prev = math.inf
    for _ in range(_KEPLER_MAX_ITER):
        f = e * math.sinh(H) - H - M
        dH = f / (e * math.cosh(H) - 1.0)
        H -= dH
        adH = abs(dH)
        if adH <= 1e-15 * max(1.0, abs(H)) or (adH >= prev and adH <= 1e-10 * max(1.0, abs(H))):
            return H
        prev = adH
    return math.nan


@numba.njit(cache=True)
def conic_state_kernel(el, t, r_out, v_out):
    """Position and velocity on a conic at ``t`` into ``r_out``, ``v_out`` (3,): the arithmetic
    of sim.models.environment.state_at. ``el`` packs the elements (:func:`pack_conic`): a [m],
    e, M0 [rad], n [rad/s], epoch [s], gm, P (3), Q (3). Returns False if Kepler's equation did
    not converge."""
    a, e, M0, n, epoch, gm = el[0], el[1], el[2], el[3], el[4], el[5]
    M = M0 + n * (t - epoch)
    if e < 1.0:
        E = _kepler_elliptic(M, e)
        if not math.isfinite(E):
            return False
        cE, sE = math.cos(E), math.sin(E)
        b = math.sqrt((1.0 - e) * (1.0 + e))
        r = a * (1.0 - e * cE)
        k = math.sqrt(gm * a) / r
        x, y, vx, vy = a * (cE - e), a * b * sE, -k * sE, k * b * cE
    else:
        A = -a
        H = _kepler_hyperbolic(M, e)
        if not math.isfinite(H):
            return False
        cH, sH = math.cosh(H), math.sinh(H)
        b = math.sqrt((e - 1.0) * (e + 1.0))
        r = A * (e * cH - 1.0)
        k = math.sqrt(gm * A) / r
        x, y, vx, vy = A * (e - cH), A * b * sH, -k * sH, k * b * cH
    for i in range(3):
        r_out[i] = x * el[6 + i] + y * el[9 + i]
        v_out[i] = vx * el[6 + i] + vy * el[9 + i]
    return True


def pack_conic(elements) -> np.ndarray:
    """The float row :func:`conic_state_kernel` reads, from a sim.models.environment
    KeplerElements (its perifocal axes and mean motion precomputed)."""
    el = elements
    return np.array(
        [el.a_m, el.e, el.mean_anomaly_rad, el._n_rad_s, el.epoch_s, el.gm_m3_s2, *el._p, *el._q]
    )


@numba.njit(cache=True)
def _accel(x, gm_c, rb, gm_b, force, m, out):
    """``-mu_c r/|r|^3 + mu_b ((r_b - r)/|r_b - r|^3 - r_b/|r_b|^3) + F/m`` (nav_acceleration_i
    with one perturber, term by term in its order)."""
    r2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    k = -gm_c / (r2 * math.sqrt(r2))
    dx, dy, dz = rb[0] - x[0], rb[1] - x[1], rb[2] - x[2]
    d2 = dx * dx + dy * dy + dz * dz
    b2 = rb[0] * rb[0] + rb[1] * rb[1] + rb[2] * rb[2]
    kd = gm_b / (d2 * math.sqrt(d2))
    kb = gm_b / (b2 * math.sqrt(b2))
    out[0] = k * x[0] + (kd * dx - kb * rb[0]) + force[0] / m
    out[1] = k * x[1] + (kd * dy - kb * rb[1]) + force[1] / m
    out[2] = k * x[2] + (kd * dz - kb * rb[2]) + force[2] / m


@numba.njit(cache=True)
def truth_orbit_rk4_kernel(about_sun, t, dt, x0, sb, gm_sun, gm_sb, force, m, x_out):
    """One RK4 step of eq:nav-dynamics-lf (the World's orbit step): ``x0`` = [r, v] (6,) of the
    spacecraft about the Sun (``about_sun``) or about the small body, whose conic ``sb``
    (:func:`pack_conic`) is evaluated at each stage time; the other body a third-body term;
    ``force`` [N] inertial, held. Into ``x_out``; returns False if a stage was not finite."""
    rb = np.empty(3)
    vb = np.empty(3)
    a = np.empty(3)
    k = np.empty((4, 6))
    x = np.empty(6)
    h = dt
    half = 0.5 * h
    taus = (0.0, half, half, h)
    for s in range(4):
        if s == 0:
            for i in range(6):
                x[i] = x0[i]
        else:
            c = half if s < 3 else h
            for i in range(6):
                x[i] = x0[i] + c * k[s - 1, i]
        if not conic_state_kernel(sb, t + taus[s], rb, vb):
            return False
        if about_sun:
            _accel(x, gm_sun, rb, gm_sb, force, m, a)
        else:
            for i in range(3):
                rb[i] = -rb[i]  # the Sun from the small body
            _accel(x, gm_sb, rb, gm_sun, force, m, a)
        for i in range(3):
            k[s, i] = x[3 + i]
            k[s, 3 + i] = a[i]
    ok = True
    for i in range(6):
        x_out[i] = x0[i] + (h / 6.0) * (k[0, i] + 2.0 * (k[1, i] + k[2, i]) + k[3, i])
        ok = ok and math.isfinite(x_out[i])
    return ok
