"""Heliocentric environment: two-body orbits, ephemerides, sunlight irradiance and pressure.

Contents
--------
* :class:`KeplerElements` and :func:`state_at`: classical elements (J2000 equatorial) and the
  state they give at any time (Kepler's equation by Newton's method).
* :func:`elements_from_state`: the inverse (Vallado 2013, Algorithm 9 RV2COE).
* :func:`propagate_two_body`: universal-variable propagation of a state, any conic, either sign of
  ``dt`` (Vallado 2013, Algorithm 8 KEPLER, with Laguerre-Conway iterations).
* :func:`solar_irradiance_w_m2`, :func:`srp_pressure_n_m2`: the paper's eq:light-irradiance and
  eq:light-srp.
* :class:`Ephemeris` and :data:`EARTH_J2000`: Earth (Earth-Moon barycentre) and small-body
  heliocentric states, the Sun fixed at the origin.

All functions are pure and work on plain floats and small numpy arrays (they run in the
simulation loop). Time is TDB seconds since J2000.0 (``t_s``); frame ``i`` is J2000 equatorial.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.models import portable
from sim.models.constants import (
    AU_M,
    C_M_S,
    DAY_S,
    GM_SUN_M3_S2,
    J2000_JD,
    SOLAR_IRRADIANCE_1AU_W_M2,
)
from sim.models.frames import R_EQ_ECL
from sim.models.orbit import conic_state_kernel, pack_conic

GM_SUN = GM_SUN_M3_S2

_TWO_PI = 2.0 * math.pi
# Below these, an orbit is treated as circular / equatorial in RV2COE (angles left undefined
# are set to zero, as in Vallado 2013 Algorithm 9).
_E_CIRCULAR = 1e-11
_I_EQUATORIAL = 1e-11
_MAX_ITER_UNIVERSAL = 200


def _require_finite_vec3(name: str, x: np.ndarray) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3-vector, got {x!r}")
    return a


def _require_positive(name: str, x: float) -> float:
    x = float(x)
    if not math.isfinite(x) or x <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {x!r}")
    return x


def _wrap_2pi(x: float) -> float:
    """Angle in [0, 2 pi) (the modulo alone can round up to exactly 2 pi)."""
    y = x % _TWO_PI
    return 0.0 if y >= _TWO_PI else y


def _perifocal_axes(
    raan: float, inc: float, argp: float
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Unit vectors P (to periapsis) and Q (90 deg ahead) of R3(raan) R1(i) R3(argp)."""
    cO, sO = math.cos(raan), math.sin(raan)
    ci, si = math.cos(inc), math.sin(inc)
    cw, sw = math.cos(argp), math.sin(argp)
    p = (cO * cw - sO * sw * ci, sO * cw + cO * sw * ci, sw * si)
    q = (-cO * sw - sO * cw * ci, -sO * sw + cO * cw * ci, cw * si)
    return p, q


@dataclass(frozen=True)
class KeplerElements:
    """Classical orbital elements about a central body, J2000 equatorial (ICRF) components.

    Elliptic (``0 <= e < 1``, ``a_m > 0``) and hyperbolic (``e > 1``, ``a_m < 0``) conics are
    allowed; the parabola (``e == 1``) has no finite ``a`` and is refused (use
    :func:`propagate_two_body` for it). ``mean_anomaly_rad`` is the mean anomaly at ``epoch_s``
    (for a hyperbola, ``M = e sinh H - H``). Angles in radians; ``i_rad`` in ``[0, pi]``.

    Derived quantities (perifocal axes, mean motion) are precomputed once in ``__post_init__``
    so that :func:`state_at` costs a Kepler solve and a few multiplications.
    """

    a_m: float
    e: float
    i_rad: float
    raan_rad: float
    argp_rad: float
    mean_anomaly_rad: float
    epoch_s: float
    gm_m3_s2: float = GM_SUN

    _p: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    _q: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    _n_rad_s: float = field(init=False, repr=False, compare=False)
    _row: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("a_m", "e", "i_rad", "raan_rad", "argp_rad", "mean_anomaly_rad", "epoch_s"):
            v = getattr(self, name)
            if not math.isfinite(float(v)):
                raise ValueError(f"{name} must be finite, got {v!r}")
        _require_positive("gm_m3_s2", self.gm_m3_s2)
        if self.e < 0.0:
            raise ValueError(f"e must be >= 0, got {self.e!r}")
        if self.e == 1.0:
            raise ValueError("e == 1 (parabola) has no finite a_m; use propagate_two_body")
        if self.e < 1.0 and self.a_m <= 0.0:
            raise ValueError(f"a_m must be > 0 for an ellipse (e < 1), got {self.a_m!r}")
        if self.e > 1.0 and self.a_m >= 0.0:
            raise ValueError(f"a_m must be < 0 for a hyperbola (e > 1), got {self.a_m!r}")
        if not 0.0 <= self.i_rad <= math.pi:
            raise ValueError(f"i_rad must be in [0, pi], got {self.i_rad!r}")
        p, q = _perifocal_axes(self.raan_rad, self.i_rad, self.argp_rad)
        object.__setattr__(self, "_p", p)
        object.__setattr__(self, "_q", q)
        object.__setattr__(self, "_n_rad_s", math.sqrt(self.gm_m3_s2 / abs(self.a_m) ** 3))
        row = pack_conic(self)  # the row the compiled conic kernel reads (sim.models.orbit)
        row.setflags(write=False)
        object.__setattr__(self, "_row", row)

    @property
    def mean_motion_rad_s(self) -> float:
        """Mean motion ``n = sqrt(GM / |a|^3)`` [rad/s]."""
        return self._n_rad_s

    @property
    def period_s(self) -> float:
        """Orbital period ``2 pi / n`` [s] (ellipses only)."""
        if self.e >= 1.0:
            raise ValueError(f"period_s is defined for e < 1 only, got e={self.e!r}")
        return _TWO_PI / self._n_rad_s

    @classmethod
    def from_ecliptic_deg(
        cls,
        a_au: float,
        e: float,
        i_deg: float,
        raan_deg: float,
        argp_deg: float,
        M_deg: float,
        epoch_jd_tdb: float,
        gm: float = GM_SUN,
    ) -> KeplerElements:
        """Elements from heliocentric ecliptic-J2000 elements as JPL SBDB/Horizons publish them.

        Degrees, au and a TDB Julian date. The state at epoch is built in ecliptic components,
        rotated to equatorial with ``sim.models.frames.R_EQ_ECL`` and turned back into elements
        (:func:`elements_from_state`). A negative ``i_deg`` (as in Standish's table for the
        Earth-Moon barycentre) is accepted: it is the same orbit as ``|i|`` with the node
        turned by 180 deg.
        """
        for name, v in (
            ("a_au", a_au),
            ("e", e),
            ("i_deg", i_deg),
            ("raan_deg", raan_deg),
            ("argp_deg", argp_deg),
            ("M_deg", M_deg),
            ("epoch_jd_tdb", epoch_jd_tdb),
        ):
            if not math.isfinite(float(v)):
                raise ValueError(f"{name} must be finite, got {v!r}")
        if e < 0.0 or e == 1.0:
            raise ValueError(f"e must be >= 0 and != 1, got {e!r}")
        if (e < 1.0) != (a_au > 0.0):
            raise ValueError(f"a_au must be > 0 for e < 1 and < 0 for e > 1, got a_au={a_au!r}")
        epoch_s = (float(epoch_jd_tdb) - J2000_JD) * DAY_S
        # Build the ecliptic state directly (no validation of the sign of i here).
        a_m = float(a_au) * AU_M
        r_perifocal, v_perifocal = _perifocal_state(
            a_m, float(e), math.radians(M_deg), _require_positive("gm", gm)
        )
        p, q = _perifocal_axes(math.radians(raan_deg), math.radians(i_deg), math.radians(argp_deg))
        p_ecl, q_ecl = np.array(p), np.array(q)
        r_ecl = r_perifocal[0] * p_ecl + r_perifocal[1] * q_ecl
        v_ecl = v_perifocal[0] * p_ecl + v_perifocal[1] * q_ecl
        return elements_from_state(
            portable.matvec(R_EQ_ECL, r_ecl), portable.matvec(R_EQ_ECL, v_ecl), gm, epoch_s
        )


def _perifocal_state(
    a_m: float, e: float, M: float, gm: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Position and velocity in the perifocal (P, Q) plane from the mean anomaly: Kepler's
    equation by Newton's method (Vallado 2013, Algorithms 2 and 4), in the one compiled
    implementation (sim.models.orbit.conic_state_kernel) with P, Q the unit axes."""
    row = np.array([a_m, e, M, 0.0, 0.0, gm, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    r, v = np.empty(3), np.empty(3)
    if not conic_state_kernel(row, 0.0, r, v):
        raise RuntimeError(f"Kepler's equation did not converge (M={M!r}, e={e!r})")
    return (float(r[0]), float(r[1])), (float(v[0]), float(v[1]))


def state_at(elements: KeplerElements, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity [m, m/s] relative to the central body at ``t_s`` (frame ``i``).

    ``M = M0 + n (t - epoch)``, Kepler's equation by Newton's method (Vallado 2013,
    Algorithms 2 and 4), then the perifocal state rotated by R3(raan) R1(i) R3(argp).
    """
    t = float(t_s)
    if not math.isfinite(t):
        raise ValueError(f"t_s must be finite, got {t_s!r}")
    r, v = np.empty(3), np.empty(3)
    if not conic_state_kernel(elements._row, t, r, v):
        raise RuntimeError(f"Kepler's equation did not converge at t_s={t!r} ({elements!r})")
    return r, v


def elements_from_state(
    r_i: np.ndarray, v_i: np.ndarray, gm: float, epoch_s: float
) -> KeplerElements:
    """Classical elements of the state (r_i, v_i) at ``epoch_s`` (Vallado 2013, Algorithm 9).

    Angles come from ``atan2`` (not ``arccos``) for accuracy near 0 and pi. Special cases as in
    Vallado: equatorial orbits (i < 1e-11 rad or pi - i < 1e-11) get ``raan = 0`` and the
    argument of periapsis measured from the x axis (the longitude of periapsis); circular orbits
    (e < 1e-11) get ``argp = 0`` and the anomaly measured from the node (argument of latitude or
    true longitude). Raises ValueError for a (numerically) parabolic or degenerate state.
    """
    r = _require_finite_vec3("r_i", r_i)
    v = _require_finite_vec3("v_i", v_i)
    gm = _require_positive("gm", gm)
    if not math.isfinite(float(epoch_s)):
        raise ValueError(f"epoch_s must be finite, got {epoch_s!r}")
    rn = portable.norm(r)
    if rn == 0.0:
        raise ValueError("r_i must be non-zero")
    h = np.cross(r, v)
    hn = portable.norm(h)
    if hn <= 1e-12 * rn * portable.norm(v) or hn == 0.0:
        raise ValueError("r_i and v_i are parallel (rectilinear orbit): elements undefined")
    w = h / hn
    v2 = portable.dot(v, v)
    rv = portable.dot(r, v)
    e_vec = ((v2 - gm / rn) * r - rv * v) / gm
    e = portable.norm(e_vec)
    inv_a = 2.0 / rn - v2 / gm
    if abs(inv_a) * rn < 1e-12:
        raise ValueError("state is parabolic (e == 1): a is infinite; elements undefined")
    a = 1.0 / inv_a

    i = math.atan2(math.hypot(w[0], w[1]), w[2])
    equatorial = i < _I_EQUATORIAL or math.pi - i < _I_EQUATORIAL
    if equatorial:
        raan = 0.0
        n_hat = np.array([1.0, 0.0, 0.0])
    else:
        raan = _wrap_2pi(math.atan2(w[0], -w[1]))
        n_hat = np.array([-w[1], w[0], 0.0]) / math.hypot(w[0], w[1])

    def angle_about_w(a_vec: np.ndarray, b_vec: np.ndarray) -> float:
        """Angle from a_vec to b_vec about w (in the direction of motion)."""
        return math.atan2(portable.dot(w, np.cross(a_vec, b_vec)), portable.dot(a_vec, b_vec))

    if e < _E_CIRCULAR:
        argp = 0.0
        nu = angle_about_w(n_hat, r)
    else:
        argp = _wrap_2pi(angle_about_w(n_hat, e_vec))
        nu = angle_about_w(e_vec, r)

    snu, cnu = math.sin(nu), math.cos(nu)
    if e < 1.0:
        E = math.atan2(math.sqrt((1.0 - e) * (1.0 + e)) * snu, e + cnu)
        M = _wrap_2pi(E - e * math.sin(E))
    else:
        H = math.asinh(math.sqrt((e - 1.0) * (e + 1.0)) * snu / (1.0 + e * cnu))
        M = e * math.sinh(H) - H
    if (e >= 1.0 and a > 0.0) or (e < 1.0 and a < 0.0):
        # e and a disagree only for states within rounding of a parabola.
        raise ValueError("state is numerically parabolic: e and a are inconsistent")
    return KeplerElements(a, e, i, raan, argp, M, float(epoch_s), gm)


def _stumpff_c2_c3(psi: float) -> tuple[float, float]:
    """Stumpff functions c2(psi), c3(psi) (Vallado 2013, Algorithm 1).

    Series for |psi| < 1 to avoid the cancellation of the closed forms near psi = 0.
    """
    if abs(psi) < 1.0:
        # c2 = sum (-psi)^k / (2k+2)!, c3 = sum (-psi)^k / (2k+3)!; 10 terms: error < 1e-19.
        c2 = c3 = 0.0
        term2, term3 = 0.5, 1.0 / 6.0
        for k in range(10):
            c2 += term2
            c3 += term3
            term2 *= -psi / ((2 * k + 3) * (2 * k + 4))
            term3 *= -psi / ((2 * k + 4) * (2 * k + 5))
        return c2, c3
    if psi > 0.0:
        s = math.sqrt(psi)
        return 2.0 * math.sin(0.5 * s) ** 2 / psi, (s - math.sin(s)) / (psi * s)
    s = math.sqrt(-psi)
    if s > 700.0:  # cosh would overflow; only reached by trial steps far beyond the root
        return math.inf, math.inf
    return (math.cosh(s) - 1.0) / -psi, (math.sinh(s) - s) / (-psi * s)


def propagate_two_body(
    r0_i: np.ndarray, v0_i: np.ndarray, dt_s: float, gm: float
) -> tuple[np.ndarray, np.ndarray]:
    """Two-body state after ``dt_s`` by universal variables, any conic, either sign of dt.

    Vallado 2013, Algorithm 8 (KEPLER): initial guess of the universal anomaly chi, the universal
    Kepler equation, and the f, g functions. The root is found with the Laguerre-Conway iteration
    (Conway 1986, Celest. Mech. 39, 199) rather than Vallado's plain Newton, which can wander on
    near-parabolic and long hyperbolic arcs; since the equation is increasing in chi, the root is
    kept bracketed and a step leaving the bracket falls back to bisection, so the iteration
    cannot diverge. Ellipses are first reduced to less than one period. Raises ValueError on bad inputs, RuntimeError if the iteration does not converge.
    """
    r0 = _require_finite_vec3("r0_i", r0_i)
    v0 = _require_finite_vec3("v0_i", v0_i)
    gm = _require_positive("gm", gm)
    dt = float(dt_s)
    if not math.isfinite(dt):
        raise ValueError(f"dt_s must be finite, got {dt_s!r}")
    r0n = portable.norm(r0)
    if r0n == 0.0:
        raise ValueError("r0_i must be non-zero")
    if dt == 0.0:
        return r0.copy(), v0.copy()
    sqmu = math.sqrt(gm)
    v02 = portable.dot(v0, v0)
    rv0 = portable.dot(r0, v0)
    sigma0 = rv0 / sqmu
    alpha = 2.0 / r0n - v02 / gm  # 1/a

    # Initial guess (Vallado 2013, Algorithm 8), with alpha made dimensionless by r0.
    if alpha * r0n > 1e-6:  # ellipse
        period = _TWO_PI / (sqmu * alpha**1.5)
        if abs(dt) > period:
            dt = math.fmod(dt, period)
        chi = sqmu * dt * alpha
    elif alpha * r0n < -1e-6:  # hyperbola
        a = 1.0 / alpha
        sgn = math.copysign(1.0, dt)
        den = rv0 + sgn * math.sqrt(-gm * a) * (1.0 - r0n * alpha)
        arg = -2.0 * gm * alpha * dt / den if den != 0.0 else -1.0
        chi = sgn * math.sqrt(-a) * math.log(arg) if arg > 0.0 else 0.0
        # Vallado's guess is for long arcs; for short ones (where it has the wrong sign) use the
        # first-order guess chi = sqrt(mu) dt / r0.
        if chi * dt <= 0.0 or not math.isfinite(chi):
            chi = sqmu * dt / r0n
    else:  # near-parabola: Barker's solution
        h = np.cross(r0, v0)
        p = portable.dot(h, h) / gm
        if p > 0.0:
            s = 0.5 * math.atan2(1.0, 3.0 * math.sqrt(gm / p**3) * dt)  # 1/2 acot(...)
            wv = math.atan(math.copysign(abs(math.tan(s)) ** (1.0 / 3.0), math.tan(s)))
            chi = math.sqrt(p) * 2.0 / math.tan(2.0 * wv)
        else:
            chi = sqmu * dt / r0n
    if chi == 0.0:
        chi = sqmu * dt / r0n

    one_m_ar0 = 1.0 - alpha * r0n
    target = sqmu * dt
    n_lag = 5.0
    # F(chi) is increasing (F' = r > 0), so the root stays bracketed in [lo, hi]; a Laguerre step
    # leaving the bracket is replaced by bisection (or by doubling while one side is open).
    lo, hi = (0.0, math.inf) if dt > 0.0 else (-math.inf, 0.0)
    prev = math.inf
    for _ in range(_MAX_ITER_UNIVERSAL):
        psi = chi * chi * alpha
        c2, c3 = _stumpff_c2_c3(psi)
        chi2 = chi * chi
        t1, t2, t3 = sigma0 * chi2 * c2, one_m_ar0 * chi2 * chi * c3, r0n * chi
        F = t1 + t2 + t3 - target
        if not math.isfinite(F):  # overflow far beyond the root: F has the sign of chi
            F = math.copysign(math.inf, chi)
        if F == 0.0:
            break
        if F < 0.0:
            lo = max(lo, chi)
        else:
            hi = min(hi, chi)
        # Rounding level of F: its terms nearly cancel on long hyperbolic arcs.
        F_noise = 1e-15 * (abs(t1) + abs(t2) + abs(t3) + abs(target))
        dF = sigma0 * chi * (1.0 - psi * c3) + one_m_ar0 * chi2 * c2 + r0n  # = r
        ddF = sigma0 * (1.0 - psi * c2) + one_m_ar0 * chi * (1.0 - psi * c3)
        disc = abs((n_lag - 1.0) ** 2 * dF * dF - n_lag * (n_lag - 1.0) * F * ddF)
        delta = n_lag * F / (dF + math.copysign(math.sqrt(disc), dF))
        chi_new = chi - delta
        if not (math.isfinite(chi_new) and lo <= chi_new <= hi):
            if math.isfinite(lo) and math.isfinite(hi):
                chi_new = 0.5 * (lo + hi)
            else:
                chi_new = 2.0 * (hi if math.isinf(lo) else lo)
            delta = chi - chi_new
        chi = chi_new
        # Converged, stalled at the rounding level of F, or bracket closed.
        step = abs(delta)
        if step <= 1e-13 * abs(chi) or step <= 1e-300:
            break
        if step >= prev and abs(F) <= 8.0 * F_noise:
            break
        if math.isfinite(hi - lo) and hi - lo <= 1e-15 * max(abs(lo), abs(hi)):
            break
        prev = step
    else:
        raise RuntimeError(f"universal Kepler equation did not converge (dt_s={dt_s!r})")

    psi = chi * chi * alpha
    c2, c3 = _stumpff_c2_c3(psi)
    chi2 = chi * chi
    r = sigma0 * chi * (1.0 - psi * c3) + chi2 * c2 + r0n * (1.0 - psi * c2)
    f = 1.0 - chi2 / r0n * c2
    g = dt - chi2 * chi / sqmu * c3
    gdot = 1.0 - chi2 / r * c2
    fdot = sqmu / (r * r0n) * chi * (psi * c3 - 1.0)
    return f * r0 + g * v0, fdot * r0 + gdot * v0


def solar_irradiance_w_m2(d_m: float) -> float:
    """Solar irradiance [W/m^2] at distance ``d_m`` [m] from the Sun (paper eq:light-irradiance).

    The paper writes ``H(d) = H0 (r0 / d)^2`` with ``H0`` the irradiance at the solar surface
    and ``r0`` the solar radius. Since ``H(1 au) = H0 (r0 / 1 au)^2 = H_1au``,

        ``H(d) = H0 r0^2 / d^2 = H_1au (1 au)^2 / d^2 = H_1au (AU / d)^2``,

    which is computed here from ``SOLAR_IRRADIANCE_1AU_W_M2`` (1361 W/m^2, IAU 2015
    Resolution B3) and ``AU_M``, without needing ``H0`` (about 6.3e7 W/m^2).
    """
    d = float(d_m)
    if not math.isfinite(d) or d <= 0.0:
        raise ValueError(f"d_m must be finite and > 0, got {d_m!r}")
    x = AU_M / d
    return SOLAR_IRRADIANCE_1AU_W_M2 * x * x


def srp_pressure_n_m2(d_m: float) -> float:
    """Solar radiation pressure [N/m^2] at distance ``d_m`` [m]: ``H(d) / c`` (eq:light-srp)."""
    return solar_irradiance_w_m2(d_m) / C_M_S


@dataclass(frozen=True)
class Ephemeris:
    """Heliocentric two-body ephemerides of the Earth and the small body (Sun fixed at origin).

    Both element sets are heliocentric, J2000 equatorial. States are ``(r, v)`` of the body
    relative to the Sun [m, m/s], frame ``i``.
    """

    earth: KeplerElements
    small_body: KeplerElements

    def __post_init__(self) -> None:
        for name in ("earth", "small_body"):
            if not isinstance(getattr(self, name), KeplerElements):
                raise ValueError(f"{name} must be a KeplerElements, got {getattr(self, name)!r}")

    def earth_state_i(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(r_earth_sun_i, v_earth_sun_i) at ``t_s``."""
        return state_at(self.earth, t_s)

    def small_body_state_i(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(r_sb_sun_i, v_sb_sun_i) at ``t_s``."""
        return state_at(self.small_body, t_s)

    def r_earth_sun_i(self, t_s: float) -> np.ndarray:
        """Position of the Earth from the Sun at ``t_s`` [m], frame ``i``."""
        return state_at(self.earth, t_s)[0]


#: Earth-Moon barycentre at J2000, heliocentric, J2000 equatorial. From E. M. Standish,
#: "Keplerian Elements for Approximate Positions of the Major Planets" (JPL Solar System
#: Dynamics, https://ssd.jpl.nasa.gov/planets/approx_pos.html), Table 1 (valid 1800-2050 AD),
#: mean ecliptic and equinox of J2000: a = 1.00000261 au, e = 0.01671123, I = -0.00001531 deg,
#: L = 100.46457166 deg, long. peri. varpi = 102.93768193 deg, long. node Omega = 0 deg;
#: argp = varpi - Omega, M = L - varpi. The element rates of the table are ignored (fixed
#: two-body ellipse about GM_SUN): its period 2 pi sqrt(a^3/GM_SUN) = 365.2583 d is 0.0019 d
#: longer than Standish's mean rate of L (365.2564 d), an along-track drift of 1.9e-3 deg
#: (about 4900 km) per year, inside the table's stated error (20 arcsec, ~15000 km) for about
#: three years from J2000. The Earth-Moon barycentre is within 4700 km of the Earth's centre.
EARTH_J2000: KeplerElements = KeplerElements.from_ecliptic_deg(
    a_au=1.00000261,
    e=0.01671123,
    i_deg=-0.00001531,
    raan_deg=0.0,
    argp_deg=102.93768193 - 0.0,
    M_deg=100.46457166 - 102.93768193,
    epoch_jd_tdb=J2000_JD,
)
