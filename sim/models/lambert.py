"""Lambert's problem by Izzo's algorithm (paper: TCM targeting, cites izzo2015revisiting).

D. Izzo, "Revisiting Lambert's problem", Celest. Mech. Dyn. Astron. 121, 1-15 (2015).
Notation follows the paper: ``lam`` (lambda, eq. 7), non-dimensional time of flight ``T``
(eq. 9), the free variable ``x`` with ``y = sqrt(1 - lam^2 (1 - x^2))`` (eq. 11 and 12), the
time-of-flight function ``T(x)`` in Lancaster's form (eq. 18) or Battin's hypergeometric form
(eq. 20, near ``x = 1`` and for short transfers), its derivatives (eq. 22), Householder iterations (eq. 30) from the
initial guesses of sec. 4, and the velocity reconstruction of Algorithm 1.

Two points where the code departs from the printed paper, both as in ESA's pykep (Izzo's own
reference implementation): the initial guess for ``T1 < T < T0`` is
``(T / T0)^(ln 2 / ln(T1 / T0)) - 1`` (the printed exponent is garbled; see poliastro issue
#1362), and the minimum ``T`` of the highest revolution count is found by Halley iterations on
``dT/dx = 0`` with ``T`` re-evaluated at every step.

Numerics beyond the paper (short transfers, ``lam`` close to 1, matter for approach targeting:
~0.01-0.07 rad transfers at 1 au, ``lam`` ~ 0.99-0.999): T(x) is evaluated so that it keeps a
few-ulp relative accuracy everywhere (see :func:`_tof`: Battin's series on a wider region,
cancellation-free ``y``, ``eta`` and angle), ``dT/dx`` comes from the series where that is used
(:func:`_dtdx`), and the Householder iteration also stops when ``T(x)`` matches to 4 ulps or when
the step stops shrinking in rounding noise (:func:`_householder`). With these, the solution
propagated by ``sim.models.environment.propagate_two_body`` reaches ``r2`` to ~1e-4 m at 1 au
(the rounding of the positions is 3e-5 m), so no refinement on the physical residual is done.
(pykep and lamberthub switch to Lagrange's form for ``0.01 < |x - 1| < 0.2``; its
``(alpha - sin alpha) - (beta - sin beta)`` cancels as ``lam -> 1`` too, so it is not used.)

Lambert is called once per trajectory-correction manoeuvre, not per simulation step, so plain
Python floats are used; there is no scipy Lambert solver to prefer.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import hyp2f1

from sim.models import portable

_HOUSEHOLDER_TOL = 1e-13
#: Residual |T(x) - T*| / T* below which a step that no longer shrinks means "converged, in
#: rounding noise" (T(x) is accurate to a few ulps, so this is a wide safety margin).
_STALL_RES_TOL = 1e-11
#: Battin's series form of T(x) is used for |S1| <= this (eq. 20; see _tof).
_SERIES_MAX_S1 = 0.5
_MAX_ITER = 50


def _require_vec3(name: str, x: np.ndarray) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3-vector, got {x!r}")
    return a


def _y(x: float, lam: float) -> float:
    """Eq. (12): ``y = sqrt(1 - lam^2 (1 - x^2))``, summed as ``(1 - lam^2) + lam^2 x^2``.

    Both terms are non-negative, so ``y`` keeps full relative precision for ``lam`` near 1 and
    small ``x``, where the printed form subtracts two numbers close to 1.
    """
    return math.sqrt((1.0 - lam) * (1.0 + lam) + lam * lam * x * x)


def _eta(x: float, lam: float, y: float) -> float:
    """``eta = y - lam x`` (Izzo 2015, eq. 20) without cancellation.

    ``y^2 - lam^2 x^2 = 1 - lam^2`` (eq. 12), so ``eta = (1 - lam^2) / (y + lam x)``; that
    quotient is used when ``lam x > 0``, where the difference cancels (``y -> x`` as
    ``lam -> 1``: short transfers), the difference itself otherwise.
    """
    if lam * x > 0.0:
        return (1.0 - lam) * (1.0 + lam) / (y + lam * x)
    return y - lam * x


def _series_s1(x: float, lam: float, eta: float) -> float:
    """Argument ``S1 = (1 - lam - x eta) / 2`` of Battin's hypergeometric function (eq. 20)."""
    return 0.5 * (1.0 - lam - x * eta)


def _tof(x: float, lam: float, n_revs: int) -> float:
    """Non-dimensional time of flight T(x) for ``n_revs`` complete revolutions.

    Battin's hypergeometric form (eq. 20, plus ``N pi / (1 - x^2)^1.5``) wherever its argument
    ``|S1| <= 0.5``: the series converges geometrically, its terms have one sign for
    ``lam >= 0`` and ``eta`` is computed without cancellation (:func:`_eta`), so T has a
    relative error of a few ulps. That region holds ``|x - 1| -> 0`` (where Lancaster's form,
    eq. 18, divides by ``x^2 - 1``) and all ``x >= 0`` for ``lam`` close to 1 (short transfers,
    small chord over semi-perimeter: there ``|S1| <= (1 - lam) / 2``, while Lancaster's
    numerator ``x - lam y - d / rho`` cancels to ``T (x^2 - 1) = O(1 - lam)`` and ``acos`` of an
    argument near 1 loses half the digits: relative errors up to 1e-11 at ``lam = 0.996``, 5e-7
    at ``lam = 0.99999``, checked against 40-digit mpmath). Elsewhere Lancaster's form, with the
    angle ``d`` from ``atan2(eta rho, g)`` (elliptic; ``sin d = eta rho``, ``cos d = g``) or
    ``asinh(eta rho)`` (hyperbolic; ``sinh d = eta rho``) rather than ``acos(g)``,
    ``log(rho eta + g)``. Both forms agree with 40-digit mpmath to < 3e-15 (relative) over
    ``lam`` in [-0.999, 0.99999], ``x`` in (-1, 6) (tests/test_lambert.py).
    """
    y = _y(x, lam)
    eta = _eta(x, lam, y)
    E = (x - 1.0) * (x + 1.0)
    s1 = _series_s1(x, lam, eta)
    if abs(s1) <= _SERIES_MAX_S1:
        q = 4.0 / 3.0 * float(hyp2f1(3.0, 1.0, 2.5, s1))
        t = 0.5 * eta * (eta * eta * q + 4.0 * lam)
        if n_revs > 0:
            t += n_revs * math.pi / abs(E) ** 1.5
        return t
    rho = math.sqrt(abs(E))
    g = x * y - lam * E
    if E < 0.0:
        d = n_revs * math.pi + math.atan2(eta * rho, g)
    else:
        d = math.asinh(eta * rho)
    return (x - lam * y - d / rho) / E


def _dtdx(x: float, T: float, lam: float, n_revs: int) -> tuple[float, float, float]:
    """First three derivatives of T(x), given T at x.

    ``dT/dx`` by differentiating Battin's form where :func:`_tof` uses it (exact at
    ``x = 1``, where eq. 22 is 0/0): with ``deta/dx = -lam eta / y``,
    ``dS1/dx = -eta^2 / (2 y)`` and ``d/dz 2F1(3, 1; 5/2; z) = 6/5 2F1(4, 2; 7/2; z)``,

        ``dT/dx = -(3/2 lam eta^3 Q + 1/4 eta^5 Q' + 2 lam^2 eta) / y
        + 3 N pi x / (1 - x^2)^(5/2)``, ``Q' = dQ/dS1 = 8/5 2F1(4, 2; 7/2; S1)``;

    eq. (22) elsewhere. The second and third derivatives by eq. (22); within ``|1 - x^2| <
    1e-4`` (where they lose digits to the ``1 / (1 - x^2)`` factor) they are set to zero,
    so that the Householder step becomes a Newton step. Only the rate of convergence, not
    the root, depends on these.
    """
    umx2 = (1.0 - x) * (1.0 + x)
    l2 = lam * lam
    l3 = l2 * lam
    y = _y(x, lam)
    eta = _eta(x, lam, y)
    s1 = _series_s1(x, lam, eta)
    if abs(s1) <= _SERIES_MAX_S1:
        q = 4.0 / 3.0 * float(hyp2f1(3.0, 1.0, 2.5, s1))
        dq = 1.6 * float(hyp2f1(4.0, 2.0, 3.5, s1))
        e2 = eta * eta
        d1 = -(1.5 * lam * e2 * eta * q + 0.25 * e2 * e2 * eta * dq + 2.0 * l2 * eta) / y
        if n_revs > 0:
            d1 += 3.0 * n_revs * math.pi * x / abs(umx2) ** 2.5
    else:
        d1 = (3.0 * T * x - 2.0 + 2.0 * l3 * x / y) / umx2
    if abs(umx2) < 1e-4:
        return d1, 0.0, 0.0
    y3 = y**3
    d2 = (3.0 * T + 5.0 * x * d1 + 2.0 * (1.0 - l2) * l3 / y3) / umx2
    d3 = (7.0 * x * d2 + 8.0 * d1 - 6.0 * (1.0 - l2) * l2 * l3 * x / (y3 * y * y)) / umx2
    return d1, d2, d3


def _householder(T_target: float, x0: float, lam: float, n_revs: int) -> float:
    """Householder (fourth-order) iterations on T(x) - T_target = 0 (eq. 30).

    Stops when (a) ``|T(x) - T_target| <= 4 ulp(T_target)`` (x is then as good as T's
    rounding allows), (b) the step is below ``1e-13 max(1, |x|)``, or (c) after two
    iterations the step stops shrinking while ``|T(x) - T_target| <= 1e-11 T_target``: the
    iteration is then driven by rounding noise in T(x), and the iterate with the smallest
    residual is returned. (The step test alone can sit below that noise and then never
    fires.) A step that does not shrink far from the root (residual above 1e-11) keeps
    iterating; RuntimeError after ``_MAX_ITER`` iterations.
    """
    x = x0
    best_x = x0
    best_res = math.inf
    prev_step = math.inf
    res_tol = 4.0 * math.ulp(T_target)
    stall_tol = _STALL_RES_TOL * T_target
    for it in range(_MAX_ITER):
        T = _tof(x, lam, n_revs)
        delta = T - T_target
        if abs(delta) < best_res:
            best_x, best_res = x, abs(delta)
        if abs(delta) <= res_tol:
            return x
        d1, d2, d3 = _dtdx(x, T, lam, n_revs)
        d1sq = d1 * d1
        step = delta * (d1sq - 0.5 * delta * d2) / (d1 * (d1sq - delta * d2) + d3 * delta**2 / 6.0)
        if not math.isfinite(step):
            break
        if it >= 2 and abs(step) >= abs(prev_step) and best_res <= stall_tol:
            return best_x
        x -= step
        if abs(step) <= _HOUSEHOLDER_TOL * max(1.0, abs(x)):
            return x
        prev_step = step
    raise RuntimeError(
        f"Izzo Lambert: Householder iterations did not converge (lam={lam!r}, T={T_target!r}, "
        f"revolutions={n_revs})"
    )


def _t_min(lam: float, n_revs: int) -> float:
    """Minimum non-dimensional time of flight for ``n_revs >= 1`` (Halley on dT/dx = 0)."""
    x = 0.0
    T = _tof(x, lam, n_revs)
    for _ in range(_MAX_ITER):
        d1, d2, d3 = _dtdx(x, T, lam, n_revs)
        if d1 == 0.0:
            return T
        x_new = x - d1 * d2 / (d2 * d2 - 0.5 * d1 * d3)
        if not math.isfinite(x_new):
            break
        step = x_new - x
        x = x_new
        T = _tof(x, lam, n_revs)
        if abs(step) < 1e-13:
            return T
    raise RuntimeError(f"Izzo Lambert: T_min search did not converge (lam={lam!r}, N={n_revs})")


def _find_xy(lam: float, T: float, max_revs: int) -> list[tuple[float, float]]:
    """All (x, y) solutions with up to ``max_revs`` revolutions (Izzo 2015, Algorithm 1)."""
    n_max = int(T // math.pi)
    t00 = math.acos(lam) + lam * math.sqrt(1.0 - lam * lam)  # T(x=0, M=0), eq. 19
    if n_max > 0 and T < t00 + n_max * math.pi and T < _t_min(lam, n_max):
        n_max -= 1
    n_max = min(n_max, max_revs)

    # Zero revolutions: initial guess of sec. 4 (eq. 30 and the line after it, as in pykep).
    t1 = 2.0 / 3.0 * (1.0 - lam**3)  # parabolic T, eq. 21
    if T >= t00:
        x0 = (t00 / T) ** (2.0 / 3.0) - 1.0
    elif T < t1:
        x0 = 2.5 * t1 * (t1 - T) / (T * (1.0 - lam**5)) + 1.0
    else:
        x0 = (T / t00) ** (math.log(2.0) / math.log(t1 / t00)) - 1.0
    xs = [_householder(T, x0, lam, 0)]

    # Multiple revolutions: the left and right branch of each N.
    for n in range(1, n_max + 1):
        tmp = ((n * math.pi + math.pi) / (8.0 * T)) ** (2.0 / 3.0)
        xs.append(_householder(T, (tmp - 1.0) / (tmp + 1.0), lam, n))
        tmp = ((8.0 * T) / (n * math.pi)) ** (2.0 / 3.0)
        xs.append(_householder(T, (tmp - 1.0) / (tmp + 1.0), lam, n))
    return [(x, _y(x, lam)) for x in xs]


def lambert_izzo(
    r1_i: np.ndarray,
    r2_i: np.ndarray,
    tof_s: float,
    gm: float,
    prograde: bool = True,
    max_revs: int = 0,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """All solutions (v1, v2) of Lambert's problem from r1 to r2 in ``tof_s`` (Izzo 2015).

    ``prograde=True`` selects the transfer whose angular momentum has a positive z component in
    the frame of ``r1_i``, ``r2_i`` (for a heliocentric transfer in frame ``i``, prograde about
    the equatorial pole, which is prograde about the ecliptic pole too for orbits inclined less
    than 66 deg to the ecliptic); in a polar plane (h_z = 0) both flags mean the short way
    (transfer angle < 180 deg) and the opposite. The list holds the zero-revolution solution first, then, for
    N = 1 .. min(max_revs, feasible), the two N-revolution solutions (left then right branch of
    T(x), as in pykep). Velocities in m/s when positions are in m, ``tof_s`` in s and ``gm`` in
    m^3/s^2.

    Raises ValueError for ``tof_s <= 0``, ``gm <= 0``, ``max_revs < 0``, a zero ``r1_i`` or
    ``r2_i``, or ``r1_i`` and ``r2_i`` collinear (0 or 180 deg apart: no unique transfer plane).
    """
    r1 = _require_vec3("r1_i", r1_i)
    r2 = _require_vec3("r2_i", r2_i)
    tof = float(tof_s)
    if not math.isfinite(tof) or tof <= 0.0:
        raise ValueError(f"tof_s must be finite and > 0, got {tof_s!r}")
    mu = float(gm)
    if not math.isfinite(mu) or mu <= 0.0:
        raise ValueError(f"gm must be finite and > 0, got {gm!r}")
    if int(max_revs) != max_revs or max_revs < 0:
        raise ValueError(f"max_revs must be an integer >= 0, got {max_revs!r}")
    r1n = portable.norm(r1)
    r2n = portable.norm(r2)
    if r1n == 0.0:
        raise ValueError("r1_i must be non-zero")
    if r2n == 0.0:
        raise ValueError("r2_i must be non-zero")
    h = np.cross(r1, r2)
    hn = portable.norm(h)
    if hn <= 1e-10 * r1n * r2n:
        raise ValueError(
            "r1_i and r2_i are collinear (transfer angle 0 or 180 deg): the transfer plane is "
            "not unique"
        )

    c = portable.norm(r2 - r1)
    s = 0.5 * (r1n + r2n + c)
    ir1 = r1 / r1n
    ir2 = r2 / r2n
    ih = h / hn
    lam = math.sqrt(max(0.0, 1.0 - c / s))
    # Izzo 2015, Algorithm 1: a transfer angle above pi (h_z < 0 for a prograde transfer) gives
    # negative lambda; the tangential directions follow the motion.
    if ih[2] < 0.0:
        lam = -lam
        it1 = np.cross(ir1, ih)
        it2 = np.cross(ir2, ih)
    else:
        it1 = np.cross(ih, ir1)
        it2 = np.cross(ih, ir2)
    if not prograde:
        lam = -lam
        it1 = -it1
        it2 = -it2
    T = math.sqrt(2.0 * mu / s**3) * tof  # eq. 9

    gamma = math.sqrt(mu * s / 2.0)
    rho = (r1n - r2n) / c
    sigma = math.sqrt(max(0.0, 1.0 - rho * rho))
    out: list[tuple[np.ndarray, np.ndarray]] = []
    for x, y in _find_xy(lam, T, int(max_revs)):
        vr1 = gamma * ((lam * y - x) - rho * (lam * y + x)) / r1n
        vr2 = -gamma * ((lam * y - x) + rho * (lam * y + x)) / r2n
        vt = gamma * sigma * (y + lam * x)
        out.append((vr1 * ir1 + (vt / r1n) * it1, vr2 * ir2 + (vt / r2n) * it2))
    return out


def lambert(
    r1_i: np.ndarray, r2_i: np.ndarray, tof_s: float, gm: float, prograde: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Zero-revolution solution (v1, v2) of Lambert's problem (see :func:`lambert_izzo`)."""
    return lambert_izzo(r1_i, r2_i, tof_s, gm, prograde=prograde, max_revs=0)[0]
