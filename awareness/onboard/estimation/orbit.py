"""Onboard orbit determination: an EKF and a UKF sharing one model (paper, sec:navigation).

State (18, :data:`LABELS`, named slices :data:`SC_R` ...)
------------------------------------------------------------
``x = [r_sc_sun_i, v_sc_sun_i, r_sb_sun_i, v_sb_sun_i, e_T, e_S]``: the spacecraft's
heliocentric state and the small body's (the 12 orbit states, :data:`N_ORBIT`), then two error
states (see "Augmented states" below). Why the small body too: on approach the two data types
see different things. Two-way range and range-rate from the Earth observe the spacecraft's
*heliocentric* state; the navigation camera's line of sight observes the *relative* position
``r_sc - r_sb``. With the small body fixed to its design ephemeris (errors of kilometres before
the approach), a camera fix would be read as a spacecraft error and fight the ranging; carrying
the ephemeris error as a state, with the design ephemeris as the prior mean and an approach
covariance (:func:`prior_with_ephemeris`: 10 km, 1 cm/s by default), lets the filter fuse both:
relative navigation, the camera fixing ``r_sc - r_sb`` to metres while the ranging ties the
spacecraft to the Sun (DESIGN.md, "Estimators": "the relative state to the body during
approach"). :func:`relative` gives ``(r_sc_sb, v_sc_sb)`` and its covariance. Both bodies stay
heliocentric (no centre switch): positions of 1.5e11 m resolve 3e-5 m, far below the camera's
6 m at 300 km, and each body's dynamics stay a plain two-body problem.

Dynamics (:class:`OrbitModel`, eq:nav-dynamics-lf)
------------------------------------------------
Spacecraft: the Sun's point mass, the small body as a third body (direct and indirect terms,
sim.models.orbit.nav_acceleration_i), the commanded thrust ``u = (force_i [N], mass [kg])``
held over the predict interval, and the cannonball SRP ``P(1 au) (au / r)^2 Cr A / m`` along
the Sun line (eq:light-srp, Montenbruck & Gill 2000, eq. 3.75; the design's ``srp_area_m2``,
``Cr = 1``, the mass of the last control input; a repulsive point mass of
``srp_gm = P(1 au) au^2 Cr A / m``, so in the kernel and the Jacobian it is the Sun's GM less
``srp_gm``). Small body: two-body about the Sun (the Keplerian ephemeris the truth flies,
sim.models.environment.Ephemeris). Integrated by classical RK4 in sub-steps of at most
``max_step_s`` (60 s: local error ~ r (n h)^5 ~ 1e-14 m at 1 au), all rows of a batch at once
in one compiled kernel (:func:`propagate_kernel`): the UKF pushes its 37 sigma points through
it together; the EKF pushes its mean.

Augmented states
----------------
* ``e_T`` (:data:`THRUST_ERR`): the thrust error, a fraction of the commanded acceleration per
  inertial axis (magnitude and pointing), ``a = a_cmd + |a_cmd| e_T``. A Hall thruster's thrust
  and its gimbal's pointing are off by an amount that holds over a burn: a random constant, not
  a white noise. Drawn afresh at each burn's start (:meth:`_OrbitFilter._start_burn`: zero mean,
  ``sigma_thrust_frac^2 I``, uncorrelated with the rest), constant over the burn (no process
  noise), so that the covariance over a burn grows as the truth's error does
  (``sigma |a| t^2 / 2`` in position; tests/test_orbit_noise.py). As white noise per predict
  interval (this module before) the same 2 % gave ``sigma |a| sqrt(dt) t^{3/2} / sqrt(3)``:
  19x too little over a 1 h burn at the closed loop's 10 s predicts, and less the more often the
  filter predicted. While the bus cannot power the thruster (:meth:`set_thrust_limited`; the
  knowledge source reads it in the batteries' telemetry), the thrust the PPU makes of the power
  it gets is unknown: the along-thrust variance grows by ``sigma_thrust_limited_frac^2`` once
  per burn and walks (:data:`_LIMITED_WALK_S`), and the ranging estimates it.
* ``e_S`` (:data:`SRP_ERR`): the SRP's departure from the cannonball, a fraction of the
  cannonball acceleration per inertial axis, ``a_srp = srp_gm / r^2 (s + e_S)``: a first-order
  Gauss-Markov process (Tapley, Schutz & Born 2004, *Statistical Orbit Determination*, sec.
  4.9: the dynamic model compensation), ``e_S_dot = -e_S / tau + w``, correlation time
  ``tau = srp_correlation_s`` and steady-state covariance
  ``sigma^2 (f I + (1 - f) s s^T)`` (``sigma = srp_sigma_frac`` along the Sun line ``s``, a
  fraction ``f = srp_cross_fraction`` of its variance across). The truth's box-wing SRP is not
  the cannonball: 0.70 of it in the science attitude, 1.1-1.2 in the burn and downlink
  attitudes, and a few percent across the Sun line; a mode changes it, and it holds between
  (hence a correlation time of hours rather than white noise: white noise of the cannonball's
  size gave ~24 m along the Sun line over the 16 h ranging gap against ~118 m of real drift).

Process noise (:meth:`OrbitModel.process_noise`)
------------------------------------------------
* The SRP error's driving noise, PSD ``2 Sigma / tau``, with its integrated effect on the
  spacecraft's velocity and position (the chain ``r_dot = v``, ``v_dot = g e_S``,
  ``g = srp_gm / r^2``: :func:`_integrated_noise`), scaled so that ``e_S``'s own variance is the
  exact Gauss-Markov ``Sigma (1 - exp(-2 T / tau))``.
* Optionally a white SRP remainder, a continuous white acceleration of PSD ``psd_srp_m2_s3``
  (the continuous white-noise acceleration model, Bar-Shalom, Li & Kirubarajan 2001, sec.
  6.2.2, eq. 6.2.2-12: ``Q = q [[T^3/3, T^2/2], [T^2/2, T]]`` per axis): :func:`srp_psd_m2_s3`
  sizes it as ``sigma_a^2 tau``. The closed loop (knowledge.estimated_knowledge) sets it to 0:
  the Gauss-Markov state carries the SRP.
* The thrust error's walk while the bus cannot power the thruster (see above); otherwise none.
* The small body's unmodelled accelerations (planets): optional CWNA ``psd_sb_m2_s3``.

Over one interval ``Q`` is added once, without its coupling to the gravity gradient (a
relative error ~ ``|G| T^2``: 1e-10 over a 60 s step, 3e-4 over a 16 h gap between passes),
identically in both filters.

Measurements
------------
* ``"radiometric"``: ``[range_m, range_rate_m_s]``, two-way with light time from the Earth's
  centre, ``t_s`` the reception time (sim.sensors.nav_sensors.Radiometric). The prediction at
  the mean ``x`` is sim.models.measurements.two_way_range_and_rate, the spacecraft's earlier
  positions from the same RK4 run backwards (thrust held, its error and the SRP's with it), the
  Earth's from the ephemeris. The
  model is ``h(x') = h_lt(x) + g(x') - g(x)`` with ``g`` the geometric range and rate of the
  spacecraft at the bounce, a light time ``tau`` before reception, ``r_b = r - tau v``, from the
  station at reception (sim.models.measurements.range_and_rate_rows, Jacobian
  ``range_and_rate_jacobian`` chained with ``d r_b / d v = -tau I``). That velocity partial
  ``-tau u^T`` is what matters (tau ~ 100-500 s: a mm/s error moves the range by as much as its
  1 m noise; without it the NIS of 50 closed-loop runs was 7 % low). The error states'
  acceleration ``e = |a_cmd| e_T + srp_gm / r^2 e_S`` acts over the light time too,
  ``r_b = r - tau v + tau^2 e / 2``, ``v_b = v - tau e``: the range-rate's partial in ``e_T`` is
  ``|a_cmd| tau`` (2 cm/s for a 0.3 thrust error at tau ~ 300 s, against a 0.1 mm/s noise),
  which without it the filter read as a velocity error. What is still neglected is the change
  of tau itself with the state (relative size |v|/c ~ 1e-4).
* ``"nav_camera"``: the unit line of sight to the small body in camera axes
  (sim.models.measurements.line_of_sight_b, the truth of sim.sensors.nav_sensors.NavCamera),
  needing the attitude: :meth:`set_attitude` (``q_i_b`` and the covariance of the body-axes
  rotation error, mapped into R through ``d u_cam / d phi_b = R_b_cam^T [u_b x]``). A unit
  vector has two degrees of freedom, so the residual is 2-D: the measured and predicted lines of
  sight projected on two axes ``E`` perpendicular to the line of sight predicted at the mean,
  ``R = E^T cov E``: the sensor's cov is the QUEST measurement model's rank-2
  ``sigma^2 (I - u u^T)`` (Shuster & Oh 1981, J. Guid. Control 4(1)), regularised along ``u``,
  whose projection is ``sigma^2 I_2``.
* Any other ``sensor_id``: rejected ``"unused"`` before anything else (no prediction).

EKF and UKF: one model, two linearisations
------------------------------------------
:class:`OrbitEKF` propagates the covariance with the transition matrix of the variational
equations (``A`` from sim.models.orbit.nav_jacobian and the gravity gradients,
``Phi = I + A h + (A h)^2 / 2`` per sub-step with ``A`` at its start; Montenbruck & Gill 2000,
ch. 7) and updates with the measurement Jacobian, optionally iterated (``iterations``, the
iterated EKF: the line of sight is nonlinear when the prior is kilometres at 300 km).
:class:`OrbitUKF` (Julier & Uhlmann 2004;
van der Merwe's scaled points, filterpy) propagates sigma points and, for the update, uses the
statistical linearisation of ``h`` over its sigma points (Lefebvre, Bruyninckx & De Schutter
2002, IEEE TAC 47(8); Sarkka 2013, *Bayesian Filtering and Smoothing*, ch. 5):
``H = Pxz^T P^-1`` and
``R' = R + Pzz - H P H^T``. With these the Joseph-form update of the core
(:meth:`Estimator.kalman_update`: gate, gain, SPD check) is algebraically the UKF's
``P - K S K^T`` with ``K = Pxz S^-1``, ``S = Pzz + R``: both filters share gating, rejection and
the symmetric positive-definite covariance. Sigma points: ``alpha = 1, beta = 2, kappa = 0``
(points at ``sqrt(12) sigma``, all covariance weights >= 0): a small alpha would put them
millimetres from a heliocentric mean known to 3e-5 m and lose the covariance to rounding.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numba
import numpy as np
from filterpy.kalman import (
    ExtendedKalmanFilter,
    MerweScaledSigmaPoints,
    UnscentedKalmanFilter,
    unscented_transform,
)

from awareness.onboard.estimation.core import (
    DEFAULT_GATE_PROBABILITY,
    Estimate,
    Estimator,
    EstimatorInputError,
    Innovation,
    cholesky_lower,
    symmetrize,
)
from sim.models import measurements as M
from sim.models import quaternion as Q
from sim.models.constants import AU_M, GM_SUN_M3_S2
from sim.models.environment import Ephemeris, srp_pressure_n_m2
from sim.models.frames import skew
from sim.models.gravity import point_mass_gradient, third_body_gradient
from sim.models.orbit import nav_jacobian

__all__ = [
    "DEFAULT_PSD_SRP_M2_S3",
    "DEFAULT_SRP_SIGMA_FRAC",
    "LABELS",
    "N_ORBIT",
    "N_STATE",
    "SB_R",
    "SB_V",
    "SC_R",
    "SC_V",
    "SRP_ERR",
    "THRUST_ERR",
    "OrbitEKF",
    "OrbitModel",
    "OrbitProcessNoise",
    "OrbitUKF",
    "orbit_filter_from_design",
    "prior_with_ephemeris",
    "propagate_kernel",
    "relative",
    "srp_psd_m2_s3",
]

#: Named slices of the state.
SC_R, SC_V, SB_R, SB_V = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
#: The per-burn thrust error (fraction of the modelled thrust acceleration, inertial axes) and
#: the SRP acceleration's departure from the cannonball (fraction of the cannonball's, inertial
#: axes): module docstring, "Augmented states".
THRUST_ERR, SRP_ERR = slice(12, 15), slice(15, 18)
#: The heliocentric states of the spacecraft and the small body (what NEES is computed on).
N_ORBIT = 12
N_STATE = 18
LABELS: tuple[str, ...] = tuple(
    f"{q}_{body}_sun_{axis}_{unit}"
    for body in ("sc", "sb")
    for q, unit in (("r", "m"), ("v", "m_s"))
    for axis in "xyz"
) + tuple(f"{q}_{axis}_frac" for q in ("thrust_err", "srp_err") for axis in "xyz")
SENSORS: tuple[str, ...] = ("radiometric", "nav_camera")
_MEAS_SIZE = {"radiometric": 2, "nav_camera": 3}
#: Light-time tolerance [s]. Not sim.models' default 1e-11 s: at t ~ 1e9 s TDB a time resolves
#: only 1.2e-7 s, in which the Earth moves 3.6 mm, i.e. 1.2e-11 s of light time, so the iteration
#: can cycle above 1e-11 s. The fixed point contracts by |v|/c ~ 1e-4 per step, so stopping at
#: a change of 1e-9 s leaves ~1e-13 s (3e-5 m).
_LIGHT_TIME_TOL_S = 1e-9


#: The solar radiation pressure at 1 au [N/m^2] (eq:light-srp).
_SRP_1AU_N_M2 = srp_pressure_n_m2(AU_M)


def _vector(name: str, v, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise EstimatorInputError(f"{name}: must be a finite ({n},) vector, got shape {a.shape}")
    return a.copy()


def _spd(name: str, P, n: int, semi: bool = False) -> np.ndarray:
    a = np.asarray(P, dtype=float)
    if a.shape != (n, n) or not np.all(np.isfinite(a)):
        raise EstimatorInputError(f"{name}: must be a finite ({n}, {n}) matrix, got {a.shape}")
    if not np.allclose(a, a.T, rtol=1e-9, atol=0.0):
        raise EstimatorInputError(f"{name}: must be symmetric")
    w = np.linalg.eigvalsh(a)
    bad = w[0] < -1e-12 * max(w[-1], 0.0) if semi else w[0] <= 0.0
    if bad:
        raise EstimatorInputError(
            f"{name}: must be positive {'semi-' if semi else ''}definite, smallest eigenvalue {w[0]:.3g}"
        )
    return symmetrize(a)


def _positive(name: str, v, allow_zero: bool = False) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise EstimatorInputError(f"{name}: must be a number, got {v!r}") from None
    if not math.isfinite(f) or f < 0.0 or (f == 0.0 and not allow_zero):
        raise EstimatorInputError(f"{name}: must be finite and {'>=' if allow_zero else '>'} 0")
    return f


def srp_psd_m2_s3(
    area_m2: float,
    mass_kg: float,
    correlation_s: float = 3600.0,
    d_m: float = AU_M,
    cr: float = 1.0,
) -> float:
    """PSD [m^2/s^3] of the white acceleration standing for unmodelled SRP: ``sigma_a^2 tau``.

    ``sigma_a = P(d) Cr A / m`` is the cannonball acceleration (Montenbruck & Gill 2000,
    eq. 3.75; ``P`` from sim.models.environment.srp_pressure_n_m2, eq:light-srp) and
    ``tau = correlation_s`` the interval over which the velocity change ``sqrt(q tau)`` should
    match ``sigma_a tau`` (Bar-Shalom et al. 2001, sec. 6.2.2): a tuning choice.
    """
    sigma_a = srp_pressure_n_m2(d_m) * cr * area_m2 / mass_kg
    return sigma_a * sigma_a * correlation_s


#: The default spacecraft's (sim/scenarios/default.toml: srp_area_m2 2.8, wet mass 178 kg):
#: sigma_a = 7.1e-8 m/s^2 at 1 au, q = 1.8e-11 m^2/s^3.
DEFAULT_PSD_SRP_M2_S3: float = srp_psd_m2_s3(2.8, 178.0)
#: The SRP error's steady-state 1-sigma along the Sun line, a fraction of the Cr = 1 cannonball:
#: the default scenario's box-wing truth pushes 0.70 of it in the science attitude and 1.1-1.2
#: in the burn and downlink attitudes (a day of seed 7000, sampled every 5 min).
DEFAULT_SRP_SIGMA_FRAC: float = 0.3


@dataclass(frozen=True)
class OrbitProcessNoise:
    """Process-noise and error-state figures (module docstring, "Process noise" and "Augmented
    states"):

    * ``psd_srp_m2_s3``: a white acceleration [m^2/s^3] for the SRP that the mean model and its
      Gauss-Markov error leave out; ``srp_cross_fraction`` of it across the Sun line;
    * ``sigma_thrust_frac``: the per-burn thrust error, 1-sigma per axis as a fraction of the
      commanded acceleration (assumed 2 %: Hall-thruster thrust and gimbal pointing), constant
      over a burn and drawn afresh at each burn's start;
    * ``psd_sb_m2_s3``: the small body's unmodelled accelerations [m^2/s^3];
    * ``srp_cross_fraction``: the variance across the Sun line as a fraction of the variance
      along it (1: isotropic), for the white part and the Gauss-Markov error alike;
    * ``srp_sigma_frac``: the steady-state 1-sigma along the Sun line of the SRP acceleration's
      departure from the cannonball, as a fraction of the cannonball's (0: none beyond the
      floor :data:`_SIGMA_FLOOR`);
    * ``srp_correlation_s``: its correlation time [s] (first-order Gauss-Markov);
    * ``sigma_thrust_limited_frac``: the 1-sigma along the thrust, as a fraction of the
      commanded, while the bus cannot power the thruster (:meth:`_OrbitFilter.set_thrust_limited`:
      the PPU makes thrust of the power it gets, which the onboard software does not know).
    """

    psd_srp_m2_s3: float = DEFAULT_PSD_SRP_M2_S3
    sigma_thrust_frac: float = 0.02
    psd_sb_m2_s3: float = 0.0
    #: SRP acts mostly along the Sun line: the PSD across it is this fraction of the PSD along it
    #: (1: isotropic).
    srp_cross_fraction: float = 1.0
    srp_sigma_frac: float = 0.0
    srp_correlation_s: float = 14400.0
    sigma_thrust_limited_frac: float = 0.3

    def __post_init__(self) -> None:
        for name in (
            "psd_srp_m2_s3",
            "sigma_thrust_frac",
            "psd_sb_m2_s3",
            "srp_cross_fraction",
            "srp_sigma_frac",
            "sigma_thrust_limited_frac",
        ):
            _positive(f"process_noise.{name}", getattr(self, name), allow_zero=True)
        _positive("process_noise.srp_correlation_s", self.srp_correlation_s)
        if self.srp_cross_fraction > 1.0:
            raise EstimatorInputError(
                f"process_noise.srp_cross_fraction: must be in [0, 1], got {self.srp_cross_fraction}"
            )


#: The smallest 1-sigma of an error state (its fraction): a state of zero variance would make the
#: covariance singular (the UKF's Cholesky, the NEES); 1e-6 of the thrust or of the cannonball is
#: far below anything measurable.
_SIGMA_FLOOR = 1e-6
#: While the bus cannot power the thruster the supply changes as the batteries' voltage falls:
#: the along-thrust error walks with PSD sigma_thrust_limited_frac^2 / this [s] (a third of the
#: sigma in an hour).
_LIMITED_WALK_S = 36000.0


# --- the compiled dynamics: one kernel for the mean, the sigma points and the light time ------


@numba.njit(cache=True)
def _derivative(x, gm_sun, gm_sb, acc, srp_gm, tau_inv, out):
    """``x_dot`` of the state (12 or :data:`N_STATE`): eq:nav-dynamics-lf for the spacecraft
    (the Sun, the small body as third body, direct and indirect, as
    sim.models.orbit.nav_acceleration_i, plus ``acc``) and the cannonball SRP
    ``srp_gm r / |r|^3`` (``srp_gm = P(1 au) au^2 Cr A / m`` [m^3/s^2]: a repulsive point mass),
    and two-body motion of the small body about the Sun. With the error states (18 rows): the
    thrust error ``|acc| e_T`` and the SRP error ``srp_gm / |r|^2 e_S`` on the spacecraft,
    ``e_T`` constant and ``e_S`` a first-order Gauss-Markov mean (``-tau_inv e_S``)."""
    r2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    k = (srp_gm - gm_sun) / (r2 * math.sqrt(r2))
    b2 = x[6] * x[6] + x[7] * x[7] + x[8] * x[8]
    kb = -gm_sun / (b2 * math.sqrt(b2))
    kd = 0.0
    ki = 0.0
    if gm_sb != 0.0:
        d0, d1, d2 = x[6] - x[0], x[7] - x[1], x[8] - x[2]
        dd = d0 * d0 + d1 * d1 + d2 * d2
        kd = gm_sb / (dd * math.sqrt(dd))
        ki = gm_sb / (b2 * math.sqrt(b2))
    for i in range(3):
        out[i] = x[3 + i]
        out[3 + i] = k * x[i] + (kd * (x[6 + i] - x[i]) - ki * x[6 + i]) + acc[i]
        out[6 + i] = x[9 + i]
        out[9 + i] = kb * x[6 + i]
    if x.shape[0] > 12:
        a_t = math.sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2])
        a_s = srp_gm / r2
        for i in range(3):
            out[3 + i] += a_t * x[12 + i] + a_s * x[15 + i]
            out[12 + i] = 0.0
            out[15 + i] = -tau_inv * x[15 + i]


@numba.njit(cache=True)
def propagate_kernel(X, h, nsteps, gm_sun, gm_sb, acc, srp_gm, tau_inv, out):
    """``nsteps`` classical RK4 steps of ``h`` [s] (eq:nav-integrate-lf) of every row of ``X``
    (N, 12 or 18) into ``out`` (same shape), ``acc`` (3,) [m/s^2] held, SRP and the error
    states as :func:`_derivative`. False if a result is not finite."""
    n = X.shape[1]
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    x = np.empty(n)
    y = np.empty(n)
    half = 0.5 * h
    sixth = h / 6.0
    ok = True
    for j in range(X.shape[0]):
        for i in range(n):
            x[i] = X[j, i]
        for _ in range(nsteps):
            _derivative(x, gm_sun, gm_sb, acc, srp_gm, tau_inv, k1)
            for i in range(n):
                y[i] = x[i] + half * k1[i]
            _derivative(y, gm_sun, gm_sb, acc, srp_gm, tau_inv, k2)
            for i in range(n):
                y[i] = x[i] + half * k2[i]
            _derivative(y, gm_sun, gm_sb, acc, srp_gm, tau_inv, k3)
            for i in range(n):
                y[i] = x[i] + h * k3[i]
            _derivative(y, gm_sun, gm_sb, acc, srp_gm, tau_inv, k4)
            for i in range(n):
                x[i] = x[i] + sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
        for i in range(n):
            out[j, i] = x[i]
            ok = ok and math.isfinite(x[i])
    return ok


@numba.njit(cache=True)
def ukf_predict_kernel(x, P, Q, scale, Wm, Wc, h, nsteps, gm_sun, gm_sb, acc, srp_gm, tau_inv):
    """The UKF's whole predict in one compiled call: van der Merwe's sigma points
    ``x, x + U_j, x - U_j`` with ``U`` the columns of the Cholesky factor of ``scale P``
    (``scale = alpha^2 (n + kappa)``: filterpy's MerweScaledSigmaPoints, same order), all
    propagated by :func:`propagate_kernel` (the Cholesky is core.cholesky_lower), and the
    unscented transform
    ``x- = sum Wm_i Y_i``, ``P- = sum Wc_i (Y_i - x-)(Y_i - x-)^T + Q`` (symmetrised).
    Returns ``(code, x-, P-)``: code 0, 1 when ``P`` is not positive definite, 2 when a
    propagated state is not finite."""
    n = x.size
    ok, L = cholesky_lower(scale * P)
    if not ok:
        return 1, x.copy(), P.copy()
    X = np.empty((2 * n + 1, n))
    for i in range(n):
        X[0, i] = x[i]
    for j in range(n):
        for i in range(n):
            X[1 + j, i] = x[i] + L[i, j]
            X[1 + n + j, i] = x[i] - L[i, j]
    Y = np.empty_like(X)
    if not propagate_kernel(X, h, nsteps, gm_sun, gm_sb, acc, srp_gm, tau_inv, Y):
        return 2, x.copy(), P.copy()
    m = np.zeros(n)
    for r in range(2 * n + 1):
        for i in range(n):
            m[i] += Wm[r] * Y[r, i]
    Pn = Q.copy()
    for r in range(2 * n + 1):
        for i in range(n):
            di = Y[r, i] - m[i]
            for j in range(i + 1):
                Pn[i, j] += Wc[r] * di * (Y[r, j] - m[j])
    for i in range(n):
        for j in range(i):
            Pn[j, i] = Pn[i, j]
    return 0, m, Pn


# --- the shared model ---------------------------------------------------------------------


class MeasurementModel(NamedTuple):
    """One measurement ready to linearise: ``z`` and ``R`` (k,), (k, k); ``h_rows`` maps states
    (N, 12) to predictions (N, k) (batched: the UKF's sigma points); ``jacobian(x)`` (k, 12) its
    Jacobian at a state (the EKF's)."""

    z: np.ndarray
    R: np.ndarray
    h_rows: Callable[[np.ndarray], np.ndarray]
    jacobian: Callable[[np.ndarray], np.ndarray]


# [r, v] blocks of a per-axis 2x2 noise matrix: Q6 = c_rr K_RR + c_rv K_RV + c_vv K_VV
# (np.kron costs ~20 us per call; this runs at every predict).
_K_RR, _K_RV, _K_VV = (
    np.kron(c, np.eye(3)) for c in ([[1, 0], [0, 0]], [[0, 1], [1, 0]], [[0, 0], [0, 1]])
)


def _cwna(T: float, q: float) -> np.ndarray:
    """Continuous white-noise acceleration Q (6x6, [r, v]) of PSD ``q`` over ``T`` on each axis,
    ``q [[T^3/3, T^2/2], [T^2/2, T]]`` (Bar-Shalom et al. 2001, eq. 6.2.2-12)."""
    return q * (T**3 / 3.0 * _K_RR + T**2 / 2.0 * _K_RV + T * _K_VV)


def _dwna(T: float, var: float) -> np.ndarray:
    """Discrete white-noise acceleration Q (6x6): an acceleration of variance ``var`` constant
    over ``T`` on each axis, ``var [[T^4/4, T^3/2], [T^3/2, T^2]]`` (Bar-Shalom et al. 2001,
    eq. 6.3.2-4)."""
    return var * (T**4 / 4.0 * _K_RR + T**3 / 2.0 * _K_RV + T**2 * _K_VV)


def _range_and_rate_rows(X: np.ndarray, r_gs_i: np.ndarray, v_gs_i: np.ndarray) -> np.ndarray:
    """Range and range-rate of every row (N, 12) -> (N, 2) (sim.models.measurements)."""
    return M.range_and_rate_rows(X[:, SC_R], X[:, SC_V], r_gs_i, v_gs_i)


def _los_rows(X: np.ndarray, R_i_cam: np.ndarray) -> np.ndarray:
    """Line of sight to the small body of every row (N, 12) -> (N, 3), camera axes
    (sim.models.measurements)."""
    return M.line_of_sight_rows(X[:, SC_R], X[:, SB_R], R_i_cam)


def _perpendicular_axes(u: np.ndarray) -> np.ndarray:
    """Two unit axes (3, 2) perpendicular to the unit vector ``u`` and to each other."""
    a = np.zeros(3)
    a[int(np.argmin(np.abs(u)))] = 1.0
    e1 = skew(u) @ a  # u x a (np.cross costs ~30 us on 3-vectors)
    e1 /= math.sqrt(float(e1 @ e1))
    return np.column_stack((e1, skew(u) @ e1))


_EYE3 = np.eye(3)
#: index grids (np.ix_) of the [r, v, error] blocks of the spacecraft with each error state
_IDX_SRP = np.r_[0:6, 15:18][:, None]
_IDX_THRUST = np.r_[0:6, 12:15][:, None]


def _integrated_noise(T: float, Qc: np.ndarray, g: float) -> np.ndarray:
    """Q (9x9, ``[r, v, e]``) over ``T`` of an error ``e`` (3) driven by white noise of PSD
    matrix ``Qc`` and acting on the velocity with gain ``g`` (``v_dot = g e``): the integrated
    random walk's ``Qc [[g^2 T^5/20, g^2 T^4/8, g T^3/6], [., g^2 T^3/3, g T^2/2], [., ., T]]``
    (Van Loan's integral of the chain, Bar-Shalom et al. 2001, sec. 6.2.3: the continuous
    Wiener-process acceleration model one order up)."""
    c = np.array(
        [
            [g * g * T**5 / 20.0, g * g * T**4 / 8.0, g * T**3 / 6.0],
            [g * g * T**4 / 8.0, g * g * T**3 / 3.0, g * T**2 / 2.0],
            [g * T**3 / 6.0, g * T**2 / 2.0, T],
        ]
    )
    return np.kron(c, Qc)


@dataclass(frozen=True, eq=False)
class OrbitModel:
    """The dynamics, process noise and measurement functions both filters share. ``srp_area_m2``
    and ``srp_cr``: the cannonball of the mean model's SRP (0: no SRP in the mean)."""

    ephemeris: Ephemeris
    gm_sun: float
    gm_sb: float
    q_b_cam: np.ndarray
    R_b_cam: np.ndarray
    noise: OrbitProcessNoise
    max_step_s: float
    srp_area_m2: float = 0.0
    srp_cr: float = 1.0

    @property
    def tau_inv(self) -> float:
        """``1 / srp_correlation_s`` [1/s] of the SRP error state."""
        return 1.0 / self.noise.srp_correlation_s

    def srp_gm(self, mass_kg: float) -> float:
        """``P(1 au) au^2 Cr A / m`` [m^3/s^2]: the cannonball SRP is ``srp_gm r / |r|^3``
        (eq:light-srp, Montenbruck & Gill 2000, eq. 3.75)."""
        if self.srp_area_m2 == 0.0:
            return 0.0
        return _SRP_1AU_N_M2 * AU_M * AU_M * self.srp_cr * self.srp_area_m2 / mass_kg

    def _steps(self, dt: float) -> tuple[float, int]:
        n = max(1, math.ceil(abs(dt) / self.max_step_s - 1e-9))
        return dt / n, n

    def propagate(
        self, X: np.ndarray, dt: float, acc_i: np.ndarray, srp_gm: float = 0.0
    ) -> np.ndarray:
        """States (N, 12 or 18) after ``dt`` [s] (either sign), RK4 sub-steps <=
        ``max_step_s``, thrust acceleration ``acc_i`` [m/s^2] held, cannonball SRP of
        ``srp_gm``."""
        X = np.ascontiguousarray(X, dtype=float)
        h, n = self._steps(dt)
        out = np.empty_like(X)
        acc = np.ascontiguousarray(acc_i, dtype=float)
        if not propagate_kernel(X, h, n, self.gm_sun, self.gm_sb, acc, srp_gm, self.tau_inv, out):
            raise FloatingPointError("orbit propagation produced a non-finite state")
        return out

    def derivative(self, x: np.ndarray, acc_i: np.ndarray, srp_gm: float = 0.0) -> np.ndarray:
        """``x_dot`` (the kernel's right-hand side, for checks)."""
        x = np.asarray(x, dtype=float)
        out = np.empty(x.size)
        acc = np.ascontiguousarray(acc_i, dtype=float)
        _derivative(x, self.gm_sun, self.gm_sb, acc, srp_gm, self.tau_inv, out)
        return out

    def jacobian(self, x: np.ndarray, acc_i=None, srp_gm: float = 0.0) -> np.ndarray:
        """``A = d x_dot / d x`` (n x n, n = x.size): sim.models.orbit.nav_jacobian for the
        spacecraft (the paper's F^nav; the cannonball SRP is a repulsive point mass, so the
        Sun's GM less ``srp_gm``), the third body's pull on it wrt the small body's position
        (direct minus the indirect term's gradient), and the small body's own two-body
        gradient; with the error states, ``|acc| I`` and ``srp_gm / |r|^2 I`` on the velocity
        and ``-I / tau`` of the SRP error (the SRP error's own gradient in ``r``,
        ``2 srp_gm |e| / |r|^3 ~ 1e-19 s^-2``, is left out: 1e-5 of the Sun's)."""
        r_sc, r_sb = x[SC_R], x[SB_R]
        n = x.size
        A = np.zeros((n, n))
        A[0:6, 0:6] = nav_jacobian(r_sc, self.gm_sun - srp_gm, [(r_sb, self.gm_sb)])
        A[SC_V, SB_R] = point_mass_gradient(r_sb, self.gm_sb) - third_body_gradient(
            r_sc, r_sb, self.gm_sb
        )
        A[SB_R, SB_V] = np.eye(3)
        A[SB_V, SB_R] = point_mass_gradient(r_sb, self.gm_sun)
        if n > N_ORBIT:
            a_t = 0.0 if acc_i is None else math.sqrt(float(np.dot(acc_i, acc_i)))
            r2 = float(r_sc @ r_sc)
            for i in range(3):
                A[3 + i, 12 + i] = a_t
                A[3 + i, 15 + i] = srp_gm / r2
                A[15 + i, 15 + i] = -self.tau_inv
        return A

    def propagate_with_stm(
        self, x: np.ndarray, dt: float, acc_i: np.ndarray, srp_gm: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """The mean after ``dt`` and the transition matrix: per sub-step
        ``Phi_k = I + A h + (A h)^2 / 2`` with ``A`` at its start (the variational equations to
        second order in ``h``: ``|A| h^2`` ~ 1e-10 for 60 s at 1 au)."""
        h, n = self._steps(dt)
        X = np.ascontiguousarray(x, dtype=float)[None, :]
        eye = np.eye(X.shape[1])
        Phi = eye
        for _ in range(n):
            Ah = self.jacobian(X[0], acc_i, srp_gm) * h
            Phi = (eye + Ah + 0.5 * (Ah @ Ah)) @ Phi
            X = self.propagate(X, h, acc_i, srp_gm)
        return X[0], Phi

    def srp_error_cov(self, r_sc_sun_i: np.ndarray) -> np.ndarray:
        """The steady-state covariance (3x3) of the SRP error state at ``r_sc_sun_i``:
        ``sigma^2 (f I + (1 - f) s s^T)``, ``s`` the Sun line, ``sigma = srp_sigma_frac``
        (floored at :data:`_SIGMA_FLOOR`), ``f = srp_cross_fraction``."""
        nz = self.noise
        s_i = np.asarray(r_sc_sun_i, dtype=float)
        s_i = s_i / math.sqrt(float(s_i @ s_i))
        var = max(nz.srp_sigma_frac, _SIGMA_FLOOR) ** 2
        f = nz.srp_cross_fraction
        return var * (f * np.eye(3) + (1.0 - f) * np.outer(s_i, s_i))

    def thrust_error_var(self) -> float:
        """The per-burn thrust error's variance per axis (a fraction^2, floored)."""
        return max(self.noise.sigma_thrust_frac, _SIGMA_FLOOR) ** 2

    def process_noise(
        self,
        dt: float,
        acc_i=None,
        r_sc_sun_i: np.ndarray | None = None,
        srp_gm: float = 0.0,
        limited: bool = False,
    ) -> np.ndarray:
        """``Q`` (18x18) over ``dt``, thrust acceleration ``acc_i`` (None: coasting):

        * the white SRP part ``psd (f I + (1 - f) s s^T)`` per unit time, ``s`` the Sun line at
          ``r_sc_sun_i`` and ``f = srp_cross_fraction`` (1: isotropic; None position: isotropic);
        * the SRP error's Gauss-Markov noise, PSD ``2 Sigma / tau`` (``Sigma``:
          :meth:`srp_error_cov`), with its integrated effect on the velocity and position
          through the gain ``srp_gm / |r|^2`` (:func:`_integrated_noise`), scaled by
          ``(1 - exp(-2 T / tau)) / (2 T / tau)`` so that its own variance is the exact
          Gauss-Markov one (a positive factor: Q stays positive semi-definite);
        * ``limited``: the along-thrust error's random walk while the bus cannot power the
          thruster (:data:`_LIMITED_WALK_S`), with its effect through ``|acc|``;
        * the small body's CWNA of ``psd_sb_m2_s3``.

        The thrust error itself is constant over a burn: no noise (the filter draws it afresh
        at each burn's start, :meth:`_OrbitFilter._start_burn`)."""
        nz = self.noise
        Qd = np.zeros((N_STATE, N_STATE))
        if dt <= 0.0:
            return Qd
        f = nz.srp_cross_fraction
        if nz.psd_srp_m2_s3 > 0.0:
            if f == 1.0 or r_sc_sun_i is None:
                Qd[0:6, 0:6] = _cwna(dt, nz.psd_srp_m2_s3)
            else:
                s_i = np.asarray(r_sc_sun_i, dtype=float)
                s_i = s_i / math.sqrt(float(s_i @ s_i))
                Qa = nz.psd_srp_m2_s3 * (f * np.eye(3) + (1.0 - f) * np.outer(s_i, s_i))
                Qd[0:6, 0:6] = np.kron([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]], Qa)
        x = 2.0 * dt * self.tau_inv
        scale = -math.expm1(-x) / x
        if r_sc_sun_i is None:  # (no Sun line: isotropic, and no gain without a distance)
            Qc = (2.0 * self.tau_inv * scale * max(nz.srp_sigma_frac, _SIGMA_FLOOR) ** 2) * _EYE3
            g = 0.0
        else:
            r = np.asarray(r_sc_sun_i, dtype=float)
            Qc = (2.0 * self.tau_inv * scale) * self.srp_error_cov(r)
            g = srp_gm / float(r @ r)
        Qd[_IDX_SRP, _IDX_SRP.T] += _integrated_noise(dt, Qc, g)
        if limited and acc_i is not None:
            a_t = math.sqrt(float(np.dot(acc_i, acc_i)))
            if a_t > 0.0:
                u = np.asarray(acc_i, dtype=float) / a_t
                Qc = nz.sigma_thrust_limited_frac**2 / _LIMITED_WALK_S * np.outer(u, u)
                Qd[_IDX_THRUST, _IDX_THRUST.T] += _integrated_noise(dt, Qc, a_t)
        Qd[6:12, 6:12] = _cwna(dt, nz.psd_sb_m2_s3)
        return Qd

    def radiometric(
        self,
        x: np.ndarray,
        t_s: float,
        acc_i: np.ndarray,
        z: np.ndarray,
        R: np.ndarray,
        srp_gm: float = 0.0,
    ) -> MeasurementModel:
        """Two-way range and rate received at ``t_s``, light time solved at the mean ``x``
        (module docstring), the thrust ``acc_i`` and SRP ``srp_gm`` held over it."""
        cache: dict[float, np.ndarray] = {}

        def sc(t: float) -> np.ndarray:  # the spacecraft's state at an earlier event
            s = cache.get(t)
            if s is None:
                s = cache[t] = self.propagate(x[None, :], t - t_s, acc_i, srp_gm)[0]
            return s

        earth = self.ephemeris.earth_state_i
        rho, rate, t_bounce, _ = M.two_way_range_and_rate(
            lambda t: sc(t)[SC_R],
            lambda t: sc(t)[SC_V],
            t_s,
            lambda t: earth(t)[0],
            lambda t: earth(t)[1],
            tol_s=_LIGHT_TIME_TOL_S,
        )
        r_gs, v_gs = earth(t_s)
        # How the measurement varies with the state (at t_s): through the spacecraft at the
        # bounce, a light time tau earlier, r_b = r - tau v (the velocity partial -tau u^T of
        # the range matters: tau v_err is metres for tau ~ 100 s and mm/s errors, against a 1 m
        # range noise); the mean's full light-time solution is kept exactly by the offset.
        tau = t_s - t_bounce
        # The error states' acceleration e (thrust |acc| e_T, SRP srp_gm / |r|^2 e_S) acts over
        # the light time too: r_b = r - tau v + tau^2 e / 2, v_b = v - tau e (a thrust error of
        # 0.3 moves the bounce's velocity by 0.3 |acc| tau ~ 2 cm/s at tau ~ 300 s, against a
        # 0.1 mm/s noise: the partials of the range-rate in e_T are not small).
        r2 = float(x[SC_R] @ x[SC_R])
        a_t = math.sqrt(float(np.dot(acc_i, acc_i)))
        a_s = srp_gm / r2
        half = 0.5 * tau * tau

        def geometric(X: np.ndarray) -> np.ndarray:
            r_b = X[:, SC_R] - tau * X[:, SC_V]
            v_b = X[:, SC_V]
            if X.shape[1] > N_ORBIT:
                e = a_t * X[:, THRUST_ERR] + a_s * X[:, SRP_ERR]
                r_b = r_b + half * e
                v_b = v_b - tau * e
            return M.range_and_rate_rows(r_b, v_b, r_gs, v_gs)

        offset = np.array([rho, rate]) - geometric(x[None, :])[0]

        def jacobian(xl: np.ndarray) -> np.ndarray:
            r_b, v_b = xl[SC_R] - tau * xl[SC_V], xl[SC_V]
            if xl.size > N_ORBIT:
                e = a_t * xl[THRUST_ERR] + a_s * xl[SRP_ERR]
                r_b, v_b = r_b + half * e, v_b - tau * e
            Hb = M.range_and_rate_jacobian(r_b, v_b, r_gs, v_gs)
            H = np.zeros((2, xl.size))
            H[:, 0:3] = Hb[:, 0:3]
            H[:, 3:6] = Hb[:, 3:6] - tau * Hb[:, 0:3]  # d r_b / d v = -tau I
            if xl.size > N_ORBIT:
                He = half * Hb[:, 0:3] - tau * Hb[:, 3:6]  # d (r_b, v_b) / d e
                H[:, THRUST_ERR] = a_t * He
                H[:, SRP_ERR] = a_s * He
            return H

        return MeasurementModel(z, R, lambda X: geometric(X) + offset, jacobian)

    def camera(
        self, x: np.ndarray, q_i_b: np.ndarray, P_att: np.ndarray, z: np.ndarray, R: np.ndarray
    ) -> MeasurementModel:
        """The line of sight to the small body, projected on the two axes perpendicular to its
        prediction at the mean ``x`` (module docstring); attitude covariance ``P_att`` (body-axes
        rotation error) added to R."""
        R_i_cam = Q.to_matrix(q_i_b) @ self.R_b_cam
        u = _los_rows(x[None, :], R_i_cam)[0]
        E = _perpendicular_axes(u)
        J = self.R_b_cam.T @ skew(self.R_b_cam @ u)  # d u_cam / d phi_b
        R2 = symmetrize(E.T @ (R + J @ P_att @ J.T) @ E)

        def jacobian(xl: np.ndarray) -> np.ndarray:
            L = M.line_of_sight_jacobian_position(xl[SC_R], xl[SB_R], q_i_b, self.q_b_cam)
            H = np.zeros((3, xl.size))
            H[:, SC_R] = L
            H[:, SB_R] = -L
            return E.T @ H

        return MeasurementModel(
            E.T @ (z / np.linalg.norm(z)), R2, lambda X: _los_rows(X, R_i_cam) @ E, jacobian
        )


# --- the filters ----------------------------------------------------------------------------


class _OrbitFilter(Estimator):
    """What the EKF and UKF share: inputs, attitude, control, measurement models, the update.

    Constructor: ``t0_s`` [s TDB], ``x0`` and ``P0`` (SPD) in :data:`LABELS` order, either the
    12 heliocentric states (:func:`prior_with_ephemeris` builds them; the error states are then
    added with their priors: the thrust error's ``sigma_thrust_frac``, the SRP error's
    steady state) or all :data:`N_STATE`; the ``ephemeris`` (Earth for the station, the small
    body's design conic), ``gm_sb`` [m^3/s^2]; keywords ``gm_sun``, the camera mount ``q_b_cam``
    (camera to body, scalar last; None: identity), ``process_noise``
    (:class:`OrbitProcessNoise`), ``max_step_s`` (RK4 sub-step), the mean model's cannonball
    SRP ``srp_area_m2`` (0: none) and ``srp_cr`` with the spacecraft's ``mass_kg`` until a
    control input gives it, ``gate_probability`` (core), ``name``. A bad one raises
    EstimatorInputError naming it.

    ``u`` of :meth:`predict` / :meth:`update`: ``None`` (coasting) or ``(force_i [N] (3,),
    mass_kg)``, the commanded thrust in inertial axes, held over the interval.
    """

    labels = LABELS
    kind = ""

    def __init__(
        self,
        t0_s: float,
        x0: np.ndarray,
        P0: np.ndarray,
        ephemeris: Ephemeris,
        gm_sb: float,
        *,
        gm_sun: float = GM_SUN_M3_S2,
        q_b_cam: np.ndarray | None = None,
        process_noise: OrbitProcessNoise | None = None,
        max_step_s: float = 60.0,
        srp_area_m2: float = 0.0,
        srp_cr: float = 1.0,
        mass_kg: float | None = None,
        gate_probability: float | None = DEFAULT_GATE_PROBABILITY,
        name: str | None = None,
    ) -> None:
        name = name or f"orbit_{self.kind}"
        super().__init__(name, t0_s, gate_probability)
        n0 = np.asarray(x0).shape[:1] == (N_ORBIT,)
        x0 = _vector(f"{name}.x0", x0, N_ORBIT if n0 else N_STATE)
        P0 = _spd(f"{name}.P0", P0, x0.size)
        if not isinstance(ephemeris, Ephemeris):
            raise EstimatorInputError(f"{name}.ephemeris: must be a sim.models Ephemeris")
        try:
            q_cam = Q.normalize(Q.IDENTITY if q_b_cam is None else _vector("q", q_b_cam, 4))
        except (ValueError, EstimatorInputError):
            raise EstimatorInputError(
                f"{name}.q_b_cam: must be a finite non-zero (4,) quaternion"
            ) from None
        if process_noise is None:
            process_noise = OrbitProcessNoise()
        elif not isinstance(process_noise, OrbitProcessNoise):
            raise EstimatorInputError(f"{name}.process_noise: must be an OrbitProcessNoise")
        area = _positive(f"{name}.srp_area_m2", srp_area_m2, allow_zero=True)
        self.model = OrbitModel(
            ephemeris,
            _positive(f"{name}.gm_sun", gm_sun),
            _positive(f"{name}.gm_sb", gm_sb, allow_zero=True),
            q_cam,
            Q.to_matrix(q_cam),
            process_noise,
            _positive(f"{name}.max_step_s", max_step_s),
            area,
            _positive(f"{name}.srp_cr", srp_cr, allow_zero=True),
        )
        if mass_kg is None and area > 0.0:
            raise EstimatorInputError(f"{name}.mass_kg: needed with srp_area_m2 > 0")
        #: the spacecraft's mass [kg] of the last control input (the SRP's acceleration)
        self.mass_kg = None if mass_kg is None else _positive(f"{name}.mass_kg", mass_kg)
        self._acc_i = np.zeros(3)  # the thrust acceleration of the last interval
        self._limited = False  # the bus cannot power the thruster (set_thrust_limited)
        self._limited_burn = False  # ... and the thrust error has been widened for it
        self._q_i_b: np.ndarray | None = None
        self._P_att = np.zeros((3, 3))
        if n0:
            x0 = np.concatenate([x0, np.zeros(N_STATE - N_ORBIT)])
            P = np.zeros((N_STATE, N_STATE))
            P[:N_ORBIT, :N_ORBIT] = P0
            P[THRUST_ERR, THRUST_ERR] = self.model.thrust_error_var() * _EYE3
            P[SRP_ERR, SRP_ERR] = self.model.srp_error_cov(x0[SC_R])
            P0 = P
        self._init_kf(x0, P0)

    @property
    def srp_gm(self) -> float:
        """The mean model's cannonball SRP ``P(1 au) au^2 Cr A / m`` [m^3/s^2] now."""
        return 0.0 if self.mass_kg is None else self.model.srp_gm(self.mass_kg)

    # --- the calls the knowledge source makes ---------------------------------------------

    def set_thrust_limited(self, limited: bool) -> None:
        """Whether the bus can power the thruster as commanded (the knowledge source reads it in
        the batteries' telemetry: a pack at its discharge current limit, or empty). While it
        cannot, the thrust the PPU makes of the power it gets is unknown: from the first
        interval of thrust so limited, the thrust error's variance along the thrust grows by
        ``sigma_thrust_limited_frac^2`` once, and walks (:meth:`OrbitModel.process_noise`)."""
        self._limited = bool(limited)

    def set_attitude(self, q_i_b: np.ndarray, P_att_3x3: np.ndarray | None = None) -> None:
        """The attitude the camera updates use: ``q_i_b`` (scalar last) and the covariance
        [rad^2] of its error ``phi_b`` in body axes, ``q_true = q_i_b (x) exp(phi_b)``
        (sim.models.quaternion.error_rotvec; None: known exactly)."""
        try:
            q = Q.normalize(_vector(f"{self.name}.q_i_b", q_i_b, 4))
        except ValueError as exc:
            raise EstimatorInputError(f"{self.name}.q_i_b: {exc}") from None
        P = (
            np.zeros((3, 3))
            if P_att_3x3 is None
            else _spd(f"{self.name}.P_att_3x3", P_att_3x3, 3, True)
        )
        self._q_i_b, self._P_att = q, P

    def update(self, m, u=None) -> Innovation:
        """As :meth:`Estimator.update`; a sensor this filter does not process is rejected
        ``"unused"`` first, without predicting (cheap: the knowledge source hands every filter
        every measurement)."""
        if m.sensor_id not in _MEAS_SIZE:
            rec = self.reject(m, "unused", f"not an orbit measurement ({', '.join(SENSORS)})")
            self.innovations.append(rec)
            return rec
        return super().update(m, u)

    # --- Estimator hooks --------------------------------------------------------------------

    def _control(self, u) -> tuple[np.ndarray, float, float | None]:
        """``(acc_i, |acc|, mass_kg)`` of the control input (mass None when coasting)."""
        if u is None:
            return np.zeros(3), 0.0, None
        try:
            force, mass = u
        except (TypeError, ValueError):
            raise EstimatorInputError(
                f"{self.name}.predict: u must be (force_i, mass_kg) or None"
            ) from None
        mass = _positive(f"{self.name}.predict: u mass_kg", mass)
        acc = _vector(f"{self.name}.predict: u force_i", force, 3) / mass
        return acc, float(np.linalg.norm(acc)), mass

    def _start_burn(self, acc_i: np.ndarray, a: float) -> None:
        """A burn starts (thrust after none): its thrust error is drawn afresh, zero mean,
        ``sigma_thrust_frac^2 I`` and uncorrelated with the rest (the last burn's error, which
        the state carried, says nothing of this one's)."""
        x, P = self._mean().copy(), self._cov().copy()
        x[THRUST_ERR] = 0.0
        P[THRUST_ERR, :] = 0.0
        P[:, THRUST_ERR] = 0.0
        P[THRUST_ERR, THRUST_ERR] = self.model.thrust_error_var() * _EYE3
        self._limited_burn = False
        self._set(x, P)

    def _widen_for_limit(self, acc_i: np.ndarray, a: float) -> None:
        """The first interval of thrust the bus cannot fully power: the along-thrust error's
        variance grows by ``sigma_thrust_limited_frac^2`` (see :meth:`set_thrust_limited`)."""
        u = acc_i / a
        P = self._cov().copy()
        P[THRUST_ERR, THRUST_ERR] += self.model.noise.sigma_thrust_limited_frac**2 * np.outer(u, u)
        self._limited_burn = True
        self._set(self._mean(), P)

    def _propagate(self, t_s: float, u=None) -> None:
        acc, a, mass = self._control(u)
        if mass is not None:
            self.mass_kg = mass
        if a > 0.0:
            if not self._acc_i.any():
                self._start_burn(acc, a)
            if self._limited and not self._limited_burn:
                self._widen_for_limit(acc, a)
        dt = t_s - self.t_s
        srp_gm = self.srp_gm
        Qd = self.model.process_noise(
            dt, acc, self._mean()[SC_R], srp_gm, self._limited and a > 0.0
        )
        try:
            self._predict(dt, acc, srp_gm, Qd)
        except FloatingPointError:
            raise EstimatorInputError(
                f"{self.name}.predict: the state propagated to t_s = {t_s!r} is not finite"
            ) from None
        self._acc_i = acc

    def _update(self, m) -> Innovation:
        k = _MEAS_SIZE[m.sensor_id]
        z = np.asarray(m.value, dtype=float)
        R = np.asarray(m.cov, dtype=float)
        if z.shape != (k,) or R.shape != (k, k):
            return self.reject(
                m, "shape", f"value {z.shape} / cov {R.shape}, expected ({k},) / ({k}, {k})"
            )
        if not np.all(np.isfinite(R)):
            return self.reject(m, "not_finite", "cov is not finite")
        x = self._mean()
        if m.sensor_id == "nav_camera":
            if self._q_i_b is None:
                return self.reject(m, "unused", "no attitude yet (set_attitude)")
            if abs(float(np.linalg.norm(z)) - 1.0) > 1e-3:
                return self.reject(m, "shape", "value is not a unit line of sight")
        try:
            if m.sensor_id == "radiometric":
                meas = self.model.radiometric(x, self.t_s, self._acc_i, z, R, self.srp_gm)
            else:
                meas = self.model.camera(x, self._q_i_b, self._P_att, z, R)
        except (ValueError, FloatingPointError) as exc:  # light time, a singular geometry
            return self.reject(m, "numerical", f"no prediction at the mean: {exc}")
        rec, x_new, P_new = self._measurement_update(m, meas)
        if rec.accepted:
            self._set(x_new, P_new)
        return rec

    def _copy(self) -> _OrbitFilter:
        new = copy.copy(self)
        new._kf = copy.copy(self._kf)  # shallow: predict and update rebind x, P, never write them
        new.innovations = []
        new._last_t_by_sensor = dict(self._last_t_by_sensor)
        return new

    def _mean(self) -> np.ndarray:
        return self._kf.x

    def _cov(self) -> np.ndarray:
        return self._kf.P

    def _set(self, x: np.ndarray, P: np.ndarray) -> None:
        self._kf.x, self._kf.P = x, P

    # --- what differs ---------------------------------------------------------------------

    def _init_kf(self, x0: np.ndarray, P0: np.ndarray) -> None:
        raise NotImplementedError

    def _predict(self, dt: float, acc_i: np.ndarray, srp_gm: float, Qd: np.ndarray) -> None:
        raise NotImplementedError

    def _measurement_update(self, m, meas: MeasurementModel):
        """``(Innovation, x_new, P_new)`` through the core's :meth:`kalman_update` (the last two
        None when rejected)."""
        raise NotImplementedError


class _EKF(ExtendedKalmanFilter):
    """filterpy's EKF with its documented hook for a nonlinear mean: ``predict(u)`` receives the
    propagated mean (our RK4) as ``u``; filterpy does ``P = F P F^T + Q``. Its update is not used
    (no gate, no rejection: the core's Joseph-form update is)."""

    def predict_x(self, u=0) -> None:
        self.x = u


class OrbitEKF(_OrbitFilter):
    """Extended Kalman filter on :class:`OrbitModel` (module docstring).

    ``iterations`` > 1 makes the update an iterated EKF (Gauss-Newton on the measurement:
    Bell & Cathey 1993, IEEE TAC 38(2); Simon 2006, *Optimal State Estimation*, ch. 13):
    ``x_{i+1} = x + K_i (z - h(x_i) - H_i (x - x_i))`` with ``H_i``, ``K_i`` at ``x_i``. The
    line of sight is markedly nonlinear in the range along it: with 1 km of prior relative
    uncertainty at 300 km its first update is biased by ~1 km x 1 km / 300 km = 3 m, half the
    camera's 6 m. With the approach's 10 km small-body prior the plain EKF is lost (ANEES ~8000
    for n = 12 over 20 runs, benchmarks/orbit_filters.py), three iterations are not (13.6; the
    UKF 15.1). The Innovation (NIS, gate) is the first iteration's: the prior innovation.

    Constructor: that of :class:`OrbitUKF` plus ``iterations`` (keyword, default 1).
    """

    kind = "ekf"

    def __init__(self, *args, iterations: int = 1, **kw) -> None:
        if not (isinstance(iterations, int) and iterations >= 1):
            raise EstimatorInputError(f"iterations: must be an int >= 1, got {iterations!r}")
        self.iterations = iterations
        super().__init__(*args, **kw)

    def _init_kf(self, x0: np.ndarray, P0: np.ndarray) -> None:
        self._kf = _EKF(N_STATE, 2)
        self._set(x0, P0)

    def _predict(self, dt: float, acc_i: np.ndarray, srp_gm: float, Qd: np.ndarray) -> None:
        x1, Phi = self.model.propagate_with_stm(self._kf.x, dt, acc_i, srp_gm)
        self._kf.F, self._kf.Q = Phi, Qd
        self._kf.predict(u=x1)
        self._kf.P = symmetrize(self._kf.P)

    def _measurement_update(self, m, meas: MeasurementModel):
        x, P = self._kf.x, self._kf.P
        xl, first = x, None
        for _ in range(self.iterations):
            H = meas.jacobian(xl)
            nu = meas.z - meas.h_rows(xl[None, :])[0] - H @ (x - xl)
            rec, dx, P_new = self.kalman_update(m, P, nu, H, meas.R)
            if not rec.accepted:
                return rec, None, None
            first = first or rec
            xl = x + dx
        return first, xl, P_new


def _no_fx(x, dt):  # the UKF gets its fx at each predict (module-level: the filter deep-copies)
    raise NotImplementedError


class _BatchedUKF(UnscentedKalmanFilter):
    """filterpy's UKF whose process model takes all sigma points at once ((2n+1, n) -> same),
    instead of one ``fx`` call per point; the rest of filterpy's predict (the unscented
    transform, Q) is unchanged."""

    def compute_process_sigmas(self, dt, fx=None, **fx_args) -> None:
        fx = self.fx if fx is None else fx
        self.sigmas_f = fx(self.points_fn.sigma_points(self.x, self.P), dt, **fx_args)


def _upper_cholesky(A: np.ndarray) -> np.ndarray:
    """An upper factor ``U`` with ``U^T U = A`` (filterpy takes the rows of one); numpy's
    Cholesky is ~4x faster than scipy's, filterpy's default, on 12x12."""
    return np.linalg.cholesky(A).T


class _MerwePoints(MerweScaledSigmaPoints):
    """filterpy's van der Merwe scaled sigma points (its weights, its order: ``x``, ``x + U_k``,
    ``x - U_k``), built in one array operation instead of filterpy's Python loop over the rows
    (~25 us of a ~100 us predict, and called three times per step)."""

    def sigma_points(self, x, P) -> np.ndarray:
        U = self.sqrt((self.alpha**2 * (self.n + self.kappa)) * P)  # (lambda + n) P
        return np.vstack((x, x + U, x - U))


class OrbitUKF(_OrbitFilter):
    """Unscented Kalman filter on :class:`OrbitModel` (module docstring): sigma points
    propagated together, the update through the statistical linearisation and the core's
    Joseph form. Constructor: see :class:`_OrbitFilter`."""

    kind = "ukf"
    #: van der Merwe scaled sigma points (module docstring: why alpha = 1).
    alpha, beta, kappa = 1.0, 2.0, 0.0

    def _init_kf(self, x0: np.ndarray, P0: np.ndarray) -> None:
        points = _MerwePoints(N_STATE, self.alpha, self.beta, self.kappa, _upper_cholesky)
        self._kf = _BatchedUKF(N_STATE, 2, 0.0, None, _no_fx, points)
        self._set(x0, P0)

    def _predict(self, dt: float, acc_i: np.ndarray, srp_gm: float, Qd: np.ndarray) -> None:
        """filterpy's UKF predict, the whole of it compiled (:func:`ukf_predict_kernel`: the
        same sigma points, weights and transform; tests pin it to filterpy's)."""
        kf, model = self._kf, self.model
        h, n = model._steps(dt)
        scale = self.alpha**2 * (N_STATE + self.kappa)
        code, x, P = ukf_predict_kernel(
            np.ascontiguousarray(kf.x, dtype=float),
            np.ascontiguousarray(kf.P, dtype=float),
            np.ascontiguousarray(Qd, dtype=float),
            scale,
            kf.Wm,
            kf.Wc,
            h,
            n,
            model.gm_sun,
            model.gm_sb,
            np.ascontiguousarray(acc_i, dtype=float),
            srp_gm,
            model.tau_inv,
        )
        if code == 2:
            raise FloatingPointError("orbit propagation produced a non-finite state")
        if code == 1:
            raise FloatingPointError("orbit covariance is not positive definite")
        kf.Q = Qd
        kf.x, kf.P = x, P
        kf.x_prior, kf.P_prior = x.copy(), P.copy()

    def _predict_filterpy(
        self, dt: float, acc_i: np.ndarray, Qd: np.ndarray, srp_gm: float = 0.0
    ) -> None:
        """The same predict through filterpy (sigma points propagated together), kept as the
        reference of :meth:`_predict`."""
        self._kf.Q = Qd
        self._kf.predict(dt, fx=self.model.propagate, acc_i=acc_i, srp_gm=srp_gm)
        self._kf.P = symmetrize(self._kf.P)

    def _measurement_update(self, m, meas: MeasurementModel):
        kf = self._kf
        x, P = kf.x, kf.P
        try:
            sig = kf.points_fn.sigma_points(x, P)
        except np.linalg.LinAlgError:
            return self.reject(m, "numerical", "covariance not positive definite"), None, None
        Z = meas.h_rows(sig)
        z_mean, Pzz = unscented_transform(Z, kf.Wm, kf.Wc)
        # Cross covariance in one product (filterpy's cross_variance loops over the points).
        Pxz = ((sig - x) * kf.Wc[:, None]).T @ (Z - z_mean)
        H = np.linalg.solve(P, Pxz).T  # statistical linearisation: Pxz^T P^-1
        R_eff = meas.R + symmetrize(Pzz - H @ Pxz)  # Pzz - H P H^T >= 0 (weights >= 0)
        rec, dx, P_new = self.kalman_update(m, P, meas.z - z_mean, H, R_eff)
        return rec, (None if dx is None else x + dx), P_new


# --- construction helpers -----------------------------------------------------------------


def prior_with_ephemeris(
    ephemeris: Ephemeris,
    t0_s: float,
    x_sc: np.ndarray,
    P_sc: np.ndarray,
    sigma_sb_r_m: float = 10e3,
    sigma_sb_v_m_s: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """``(x0, P0)`` of the 12-state: the spacecraft's ``x_sc`` (6,) and ``P_sc`` (6x6), the small
    body's design ephemeris at ``t0_s`` as prior mean with an approach covariance (10 km,
    1 cm/s per axis by default: assumed, of the order of a pre-approach ground ephemeris)."""
    r, v = ephemeris.small_body_state_i(t0_s)
    x0 = np.concatenate([_vector("x_sc", x_sc, 6), r, v])
    P0 = np.zeros((N_ORBIT, N_ORBIT))
    P0[0:6, 0:6] = _spd("P_sc", P_sc, 6)
    P0[6:12, 6:12] = np.diag([sigma_sb_r_m**2] * 3 + [sigma_sb_v_m_s**2] * 3)
    return x0, P0


def orbit_filter_from_design(
    kind: Literal["ekf", "ukf"],
    design,
    ephemeris: Ephemeris,
    gm_sb: float,
    t0_s: float,
    x0: np.ndarray,
    P0: np.ndarray,
    **kw,
) -> OrbitEKF | OrbitUKF:
    """An orbit filter for a sim.models.design.SpacecraftDesign: its camera mount, its
    cannonball (area, Cr = 1, wet mass) in the mean model's SRP, and unless ``process_noise`` is
    given the SRP error of :data:`DEFAULT_SRP_SIGMA_FRAC` about it (no white SRP); ``kw`` go to
    the constructor."""
    cls = {"ekf": OrbitEKF, "ukf": OrbitUKF}.get(kind)
    if cls is None:
        raise EstimatorInputError(f"kind: must be 'ekf' or 'ukf', got {kind!r}")
    kw.setdefault(
        "process_noise",
        OrbitProcessNoise(psd_srp_m2_s3=0.0, srp_sigma_frac=DEFAULT_SRP_SIGMA_FRAC),
    )
    kw.setdefault("q_b_cam", design.camera_q_b_cam)
    kw.setdefault("srp_area_m2", design.srp_area_m2)
    kw.setdefault("mass_kg", design.wet_mass_kg)
    return cls(t0_s, x0, P0, ephemeris, gm_sb, **kw)


def relative(estimate: Estimate) -> tuple[np.ndarray, np.ndarray]:
    """``([r_sc_sb_i, v_sc_sb_i], P)`` (6,), (6x6): the spacecraft from the small body."""
    T = np.hstack([np.eye(6), -np.eye(6)])
    x, P = estimate.x[:N_ORBIT], estimate.P[:N_ORBIT, :N_ORBIT]
    return T @ x, T @ P @ T.T
