"""Stochastic link model: C/N0 as a distribution, the Go-Back-N throughput with the round-trip
light time, the downlink rate to plan from them, and a packet-level Go-Back-N simulation.

Paper sec:comms-low-fidelity and sec:comms-high-fidelity: the link budget (eq:carrier-to-noise)
"neglects the statistical nature of specific link parameters, such as polarization and antenna
pointing losses", and "the 3 dB link margin lacks rigorous mathematical and statistical
justification". Here the uncertain inputs (the attitude estimate's covariance, the transmitter
power, the antenna gain, the ground G/T, the losses) are pushed through the chain of
sim.models.comms ``pointing error -> pointing loss -> C/N0 -> Eb/N0 at a rate -> FER -> ARQ
throughput`` by linearisation, the unscented transform and Monte Carlo, and the rate is chosen
for a probability of closing the link rather than for a fixed margin.

C/N0 model
----------
``C/N0 = C/N0_nom - L_p(theta) + dP + dG + dGT - dL`` [dB-Hz], with ``C/N0_nom`` the design link
on boresight at the range (:func:`sim.models.comms.nominal_cn0_dbhz`), ``L_p`` the pointing loss
(:func:`sim.models.comms.pointing_loss_db`, SMAD 3rd ed. eq. 13-21, capped at the sidelobe floor)
and ``dP, dG, dGT, dL`` zero-mean Gaussian deviations [dB] of transmitter power, antenna peak gain,
ground G/T and the other losses (:class:`LinkUncertainty`). The off-boresight angle ``theta`` is
that of the Earth from the *true* boresight. The attitude error is the body-axes rotation vector
``phi_b`` of the multiplicative filters, ``q_true = q_est (x) exp(phi_b)``
(:func:`sim.models.quaternion.error_rotvec`), ``phi_b ~ N(0, P_b)``; the true boresight seen in
the estimated body axes is ``R(phi_b) b``, so ``theta = angle(R(phi_b) b, t)`` with ``t`` the
Earth direction in the estimated body axes (``t = b`` when the estimate points on target). To
first order ``R(phi) b - b = phi x b`` lies in the plane perpendicular to ``b``: only the part of
``P_b`` projected on that plane (:func:`off_boresight_cov`) matters, the angle about the boresight
does nothing. On target, ``theta`` is then Rayleigh-like (Hoyt for unequal variances); with a
mean mispointing ``theta_0`` it is Rice-like about ``theta_0``.

The four dB deviations enter linearly and independently of the pointing, so all three methods
carry them exactly; the methods differ in how they push ``phi_b`` through the pointing loss,
quadratic in ``theta`` (SMAD eq. 13-21):

* ``"linear"``: first order about ``phi_b = 0`` with the analytic partial
  ``dL_p/dphi = (24 theta_0 / theta_3dB^2) dtheta/dphi``, ``dtheta/dphi = -(b x t) / sin theta_0``.
  On target the partial is zero: the linearised C/N0 has no pointing loss and no pointing spread.
* ``"unscented"``: the 2n+1 = 5 sigma points of the 2-D deflection in the perpendicular plane
  (:func:`off_boresight_cov`; Julier & Uhlmann 2004, Proc. IEEE 92(3), kappa = 3 - n = 1, via
  filterpy), each mapped back to the rotation ``phi = b x d`` that tilts the boresight by ``d``.
  Exact for the mean of a quadratic, so it gets the mean pointing loss ``c tr(P_perp)``
  (``c = 12 / theta_3dB^2``); on target its variance of the loss is
  ``2 c^2 (l1^2 + l2^2 - l1 l2)`` against the true ``2 c^2 (l1^2 + l2^2)`` (``l1, l2`` the
  eigenvalues of ``P_perp``): exact for a one-axis error, half the truth for an isotropic one.
* ``"monte_carlo"``: samples of ``phi_b`` and the dB deviations from the Generator passed in; the
  reference. Its samples are returned.

Go-Back-N with the round-trip light time
----------------------------------------
Time is slotted in frame times ``T_f = frame_bits / R_b``. A frame sent in slot ``k`` is
acknowledged (or not) a round trip later; the sender acts on it at the start of slot
``k + beta``, ``beta = 1 + ceil(RTT / T_f)`` (:func:`pipe_frames`), and goes back to the failed
frame (Bertsekas & Gallager 1992, *Data Networks* 2nd ed., sec. 2.4.2). A transmission of the
frame the sender waits for succeeds, as the sender sees it, with ``s = (1 - f)(1 - P_ack)``:
a lost acknowledgement costs a go-back like a lost frame, as in eq:arq-data-rate (cumulative
acknowledgements, where a later ACK forgives a lost one, are not modelled). With a window
of ``W`` frames, ``W' = min(W, beta)``, the run between two go-backs is a renewal cycle: ``M``
frames delivered (geometric, ``P(M = m) = s^m (1 - s)``), then the failed one, in
``L = beta (floor(M / W') + 1) + (M mod W')`` slots (bursts of ``W'`` frames every ``beta``
slots). The renewal-reward theorem (Ross 1996, *Stochastic Processes* 2nd ed., Thm 3.6.1) gives
the efficiency (delivered frames per slot) ``eta = E[M] / E[L]``:

    eta = s / (g (beta - W' s^W') + s),   g = (1 - s) / (1 - s^W')          (*)

(:func:`go_back_n_efficiency`; ``R_eff = eta R_b``).

* Window at least the pipe (``W >= beta``, ``W' = beta``): ``g (beta - beta s^beta) = beta (1 -
  s)`` and ``eta = 1 / (1 + beta (1 - s) / s)``: **eq:arq-data-rate with N = beta**. The paper's
  N is thus the go-back distance, the frames sent per round trip; its equation is exact when the
  window is matched to the round trip (``N = W = beta``), charges too much for ``N > beta``, and
  too little for a window shorter than the pipe, where it has no idle time.
* Window shorter than the pipe (``W < beta``; a deep-space link with a window of a few frames: a
  round trip of minutes to hours against frame times of milliseconds to seconds): the sender idles
  ``beta - W`` slots per burst, ``eta <= W / beta`` (the error-free limit), and the RTT, not the
  FER, sets the rate.

:func:`simulate_go_back_n` runs the protocol frame by frame (sender window, receiver, delayed
acknowledgements) without using (*); the tests check the two agree.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numba
import numpy as np
from filterpy.kalman import JulierSigmaPoints
from scipy import stats
from scipy.special import ndtr, ndtri

from awareness.onboard.estimation.core import DEFAULT_GATE_PROBABILITY, Estimator, Innovation
from sim.models import comms as C
from sim.models import portable
from sim.models.constants import C_M_S

__all__ = [
    "CN0_OFFSET_PSD_DB2_S",
    "METHODS",
    "PRIOR_VAR_DB2",
    "Cn0Distribution",
    "Cn0OffsetFilter",
    "GbnResult",
    "LinkUncertainty",
    "RatePlan",
    "ThroughputDistribution",
    "cn0_distribution",
    "gbn_throughput_distribution",
    "go_back_n_efficiency",
    "go_back_n_throughput_bps",
    "margin_probability",
    "off_boresight_cov",
    "pipe_frames",
    "plan_downlink_rate",
    "pointing_var_db2",
    "round_trip_light_time_s",
    "simulate_go_back_n",
    "with_learned_offset",
]

#: The ways of pushing the uncertainty through (see the module docstring).
METHODS: tuple[str, ...] = ("linear", "unscented", "monte_carlo")

#: Standard-normal grid of the expectations over a Gaussian C/N0 [sigma]: +/- 8 sigma in 2001
#: points (0.008 sigma apart: resolves the FER waterfall, ~0.12 dB wide for the turbo code, for
#: any C/N0 sigma up to ~10 dB). Trapezoid weights of the normal density, normalised.
_Z = np.linspace(-8.0, 8.0, 2001)
_WZ = np.array([math.exp(-0.5 * z * z) for z in _Z.tolist()])  # libm: sim.models.portable
_WZ /= _WZ.sum()

#: Rate grid of :func:`plan_downlink_rate` when no candidates are given: 0.1 dB steps.
_RATE_STEP_DB = 0.1


# --------------------------------------------------------------------------------------------
# Input checks (each names its argument)
# --------------------------------------------------------------------------------------------


def _real(name: str, x) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {x!r}")
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x}")
    return x


def _positive(name: str, x) -> float:
    x = _real(name, x)
    if x <= 0.0:
        raise ValueError(f"{name} must be > 0, got {x}")
    return x


def _nonnegative(name: str, x) -> float:
    x = _real(name, x)
    if x < 0.0:
        raise ValueError(f"{name} must be >= 0, got {x}")
    return x


def _probability(name: str, x, hi_open: bool = False) -> float:
    x = _real(name, x)
    if not (0.0 <= x < 1.0 if hi_open else 0.0 <= x <= 1.0):
        raise ValueError(f"{name} must be in [0, 1{')' if hi_open else ']'}, got {x}")
    return x


def _count(name: str, n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{name} must be an int >= 1, got {n!r}")
    return int(n)


def _unit3(name: str, v) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or not portable.norm(a) > 1e-12:
        raise ValueError(f"{name} must be a finite non-zero 3-vector, got {v!r}")
    return a / portable.norm(a)


def _attitude_cov(name: str, P) -> np.ndarray:
    """A 3x3 SPD covariance [rad^2], or a scalar 1-sigma [rad] per axis (``sigma^2 I``)."""
    try:
        a = np.asarray(P, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 3x3 covariance or a scalar sigma, got {P!r}") from None
    if a.ndim == 0:
        return _nonnegative(name, float(a)) ** 2 * np.eye(3)
    if a.shape != (3, 3) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3x3 covariance or a scalar sigma, got {P!r}")
    if not np.allclose(a, a.T, rtol=1e-9, atol=1e-15 * max(1.0, float(np.abs(a).max()))):
        raise ValueError(f"{name} must be symmetric positive definite (it is not symmetric)")
    try:
        np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        raise ValueError(f"{name} must be symmetric positive definite") from None
    return 0.5 * (a + a.T)


def _readonly(a) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


# --------------------------------------------------------------------------------------------
# Uncertain parameters and the C/N0 distribution
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LinkUncertainty:
    """1-sigma [dB] of the link parameters the design does not know exactly (zero-mean Gaussian
    deviations from the design link, independent).

    All four defaults are *assumed*, of the order of the tolerances of JPL link design control
    tables (Yuen (ed.) 1983, *Deep Space Telecommunications Systems Engineering*, ch. 1; DSN
    810-005), not read from a particular table:

    sigma_tx_power_db: transmitter RF output (temperature, ageing of the amplifier): 0.3 dB.
    sigma_antenna_gain_db: spacecraft antenna peak gain (pattern measurement, thermal
        distortion): 0.3 dB. The beamwidth is held at the design value.
    sigma_g_over_t_db: ground G/T (elevation, weather, station-to-station): 0.5 dB.
    sigma_losses_db: atmospheric, polarization and implementation losses together: 0.2 dB.
    """

    sigma_tx_power_db: float = 0.3
    sigma_antenna_gain_db: float = 0.3
    sigma_g_over_t_db: float = 0.5
    sigma_losses_db: float = 0.2

    def __post_init__(self) -> None:
        for name in (
            "sigma_tx_power_db",
            "sigma_antenna_gain_db",
            "sigma_g_over_t_db",
            "sigma_losses_db",
        ):
            _nonnegative(name, getattr(self, name))

    @property
    def sigmas_db(self) -> np.ndarray:
        """The four sigmas in order (power, gain, G/T, losses)."""
        return np.array(
            [
                self.sigma_tx_power_db,
                self.sigma_antenna_gain_db,
                self.sigma_g_over_t_db,
                self.sigma_losses_db,
            ]
        )

    @property
    def var_db2(self) -> float:
        """Variance [dB^2] of their sum in C/N0 (losses enter with a minus sign)."""
        return float(np.sum(self.sigmas_db**2))


@dataclass(frozen=True, eq=False)
class Cn0Distribution:
    """C/N0 [dB-Hz] as a distribution.

    ``method``: one of :data:`METHODS`, or ``"gaussian"`` for one built by :meth:`gaussian`.
    ``mean_dbhz``, ``std_dbhz``: its moments (sample mean and std, ddof=1, for Monte Carlo).
    ``samples_dbhz``: the Monte Carlo samples (read-only), None otherwise: the linearised,
    unscented and given distributions are Gaussian with that mean and std.
    ``nominal_cn0_dbhz``: the design link on boresight at the range (None when given);
    ``mean_off_axis_rad``: the angle of the Earth from the estimated boresight.
    """

    method: str
    mean_dbhz: float
    std_dbhz: float
    samples_dbhz: np.ndarray | None = None
    nominal_cn0_dbhz: float | None = None
    mean_off_axis_rad: float | None = None

    @classmethod
    def gaussian(cls, mean_dbhz: float, std_dbhz: float) -> Cn0Distribution:
        """A Gaussian C/N0 (e.g. a ground prediction with its sigma)."""
        return cls("gaussian", _real("mean_dbhz", mean_dbhz), _nonnegative("std_dbhz", std_dbhz))

    def quantile(self, p):
        """The ``p``-quantile [dB-Hz] (``p`` in (0, 1), scalar or array). Monte Carlo: the
        empirical quantile (``inverted_cdf``, so that a fraction >= 1 - p of the samples lies at or
        above it); otherwise the Gaussian's."""
        p = np.asarray(p, dtype=float)
        if not np.all((p > 0.0) & (p < 1.0)):
            raise ValueError(f"p must be in (0, 1), got {p!r}")
        if self.samples_dbhz is not None:
            q = np.quantile(self.samples_dbhz, p, method="inverted_cdf")
        else:
            q = self.mean_dbhz + self.std_dbhz * ndtri(p)
        return float(q) if q.ndim == 0 else q

    def sf(self, cn0_dbhz: float) -> float:
        """``P(C/N0 >= cn0_dbhz)``."""
        x = _real("cn0_dbhz", cn0_dbhz)
        if self.samples_dbhz is not None:
            return float(np.mean(self.samples_dbhz >= x))
        if self.std_dbhz == 0.0:
            return float(self.mean_dbhz >= x)
        return float(ndtr((self.mean_dbhz - x) / self.std_dbhz))

    def _nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """Values and weights over which an expectation E[g(C/N0)] is a weighted sum."""
        if self.samples_dbhz is not None:
            n = self.samples_dbhz.size
            return self.samples_dbhz, np.full(n, 1.0 / n)
        if self.std_dbhz == 0.0:
            return np.array([self.mean_dbhz]), np.ones(1)
        return self.mean_dbhz + self.std_dbhz * _Z, _WZ


def off_boresight_cov(attitude_cov_b, boresight_b) -> np.ndarray:
    """2x2 covariance [rad^2] of the boresight's deflection ``phi x b`` in the plane perpendicular
    to the boresight ``b`` (body axes), from the 3x3 body-axes attitude-error covariance ``P_b``:
    ``G P_b G^T`` with ``G = E^T [b x]^T`` and ``E`` an orthonormal basis of the plane (small-angle
    rotation ``R(phi) b = b + phi x b``, Markley & Crassidis 2014, ch. 2). Its trace is the
    mean square off-boresight angle on target, ``E[theta^2]``."""
    P = _attitude_cov("attitude_cov_b", attitude_cov_b)
    return _perp(P, _unit3("boresight_b", boresight_b))[1]


def _perp(P: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(E, P_perp)``: a 3x2 orthonormal basis of the plane perpendicular to ``b`` and the
    covariance of the deflection ``E^T (phi x b)`` in it."""
    # E: e1 perpendicular to b and to the body axis b is least along, e2 = b x e1.
    helper = np.zeros(3)
    helper[int(np.argmin(np.abs(b)))] = 1.0
    e1 = np.cross(b, helper)
    e1 /= portable.norm(e1)
    E = np.column_stack((e1, np.cross(b, e1)))
    G = portable.matmul(E.T, np.cross(np.eye(3), b).T)  # phi x b = cross(I, b)^T phi
    Pp = portable.matmul(portable.matmul(G, P), G.T)
    return E, 0.5 * (Pp + Pp.T)


def _off_axis_rad(phi_b: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Angle [rad] of ``t`` from the boresight ``R(phi) b`` for rows ``phi`` (k x 3).

    The rotation of a rotation vector as scipy's Rotation.from_rotvec makes it (scalar-last
    Hamilton, same R as sim.models.quaternion), batched over the rows, by Rodrigues' formula ``b cos a + (k x b) sin a + k (k . b)(1 - cos a)`` (``a = |phi|``,
    ``k = phi / a``) in sim.models.portable's arithmetic."""
    phi = np.asarray(phi_b, dtype=float)
    a = np.sqrt(portable.rowdot(phi, phi))
    k = np.divide(phi, a[:, None], out=np.zeros_like(phi), where=a[:, None] > 0.0)
    c, s = portable.cos(a)[:, None], portable.sin(a)[:, None]
    kb = portable.matmul(k, b[:, None])
    bb = b * c + np.cross(k, b) * s + k * (kb * (1.0 - c))
    cr = np.cross(bb, t)
    return portable.arctan2(np.sqrt(portable.rowdot(cr, cr)), portable.matmul(bb, t[:, None])[:, 0])


def _pointing_loss_db(theta_rad: np.ndarray, pattern: C.AntennaPattern) -> np.ndarray:
    """sim.models.comms.pointing_loss_db on an array (it is scalar by design; ~0.5 us a call)."""
    return np.array([C.pointing_loss_db(a, pattern) for a in theta_rad.tolist()])


def _psd_sqrt(P: np.ndarray) -> np.ndarray:
    """``U`` with ``U^T U = P`` for a positive semi-definite 2x2 ``P`` (its eigen-decomposition in
    closed form, sim.models.portable.sqrt_psd2; filterpy's default Cholesky refuses a singular
    P, e.g. a zero sigma)."""
    return portable.sqrt_psd2(P)


def cn0_distribution(
    link: C.LinkParams,
    range_m: float,
    attitude_cov_b,
    boresight_b,
    target_b=None,
    uncertainty: LinkUncertainty | None = None,
    method: str = "linear",
    n_samples: int = 10_000,
    rng: np.random.Generator | None = None,
) -> Cn0Distribution:
    """The received C/N0 [dB-Hz] as a distribution (module docstring, "C/N0 model").

    ``link``: the design link (``design.link``); ``range_m``: spacecraft-Earth range;
    ``attitude_cov_b``: the attitude estimate's 3x3 error covariance [rad^2] in body axes (SPD),
    or a scalar 1-sigma [rad] per axis; ``boresight_b``: the antenna boresight in body axes
    (``design.antenna.boresight_b``); ``target_b``: the Earth direction in the estimated body axes
    (None: on target, ``= boresight_b``); ``uncertainty``: the dB parameters (default
    :class:`LinkUncertainty`); ``method``: one of :data:`METHODS`; ``n_samples`` and ``rng`` (a
    numpy Generator, required) for Monte Carlo. ValueError names a bad argument.
    """
    if not isinstance(link, C.LinkParams):
        raise ValueError(f"link must be a sim.models.comms.LinkParams, got {type(link).__name__}")
    range_m = _positive("range_m", range_m)
    P = _attitude_cov("attitude_cov_b", attitude_cov_b)
    b = _unit3("boresight_b", boresight_b)
    t = b if target_b is None else _unit3("target_b", target_b)
    unc = LinkUncertainty() if uncertainty is None else uncertainty
    if not isinstance(unc, LinkUncertainty):
        raise ValueError(f"uncertainty must be a LinkUncertainty, got {type(unc).__name__}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    pattern = link.tx_antenna
    cn0_nom = C.nominal_cn0_dbhz(link, range_m)
    theta0 = float(_off_axis_rad(np.zeros((1, 3)), b, t)[0])

    def cn0(phi: np.ndarray) -> np.ndarray:  # C/N0 without the dB deviations, rows of phi_b
        return cn0_nom - _pointing_loss_db(_off_axis_rad(phi, b, t), pattern)

    if method == "monte_carlo":
        n = _count("n_samples", n_samples)
        if n < 2:
            raise ValueError(f"n_samples must be >= 2, got {n}")
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        phi = rng.multivariate_normal(np.zeros(3), P, size=n, method="eigh")
        d = rng.standard_normal((n, 4)) * unc.sigmas_db
        x = cn0(phi) + d[:, 0] + d[:, 1] + d[:, 2] - d[:, 3]
        return Cn0Distribution(
            method, float(x.mean()), float(x.std(ddof=1)), _readonly(x), cn0_nom, theta0
        )
    if method == "unscented":
        E, P_perp = _perp(P, b)
        points = JulierSigmaPoints(2, kappa=1.0, sqrt_method=_psd_sqrt)
        d = portable.matmul(points.sigma_points(np.zeros(2), P_perp), E.T)  # of the boresight
        y = cn0(np.cross(b, d))  # the unscented transform of a scalar (filterpy's, in order)
        mean = portable.dot(points.Wm, y)
        var = portable.dot(points.Wc, (y - mean) ** 2)  # weights all > 0: var >= 0
    else:  # linear: C/N0 at phi = 0 and the analytic partial of the pointing loss
        mean, J = float(cn0(np.zeros((1, 3)))[0]), np.zeros(3)
        max_loss_db = pattern.peak_gain_dbi - pattern.floor_gain_dbi
        on_floor = C.pointing_loss_db(theta0, pattern) >= max_loss_db
        if math.sin(theta0) > 1e-12 and not on_floor:
            # C/N0 = ... - L_p(theta), dL_p/dtheta = 24 theta / theta_3dB^2 (SMAD eq. 13-21),
            # dtheta/dphi = -(b x t) / sin(theta_0) (cos theta = t . (b + phi x b)).
            dl_dtheta = 24.0 * theta0 / pattern.half_power_beamwidth_rad**2
            J = dl_dtheta * np.cross(b, t) / math.sin(theta0)
        var = portable.dot(J, portable.matvec(P, J))
    var += unc.var_db2
    return Cn0Distribution(method, mean, math.sqrt(var), None, cn0_nom, theta0)


def margin_probability(
    cn0_dist: Cn0Distribution, rate_bps: float, required_eb_n0_db: float
) -> float:
    """``P(Eb/N0 >= required_eb_n0_db)`` at ``rate_bps``, ``Eb/N0 = C/N0 - 10 log10(R_b)``
    (eq:data-rate read backwards): the probability that the link closes at that rate. Pass
    ``link.required_eb_n0_db`` (+ a margin, if one is still wanted)."""
    if not isinstance(cn0_dist, Cn0Distribution):
        raise ValueError(f"cn0_dist must be a Cn0Distribution, got {type(cn0_dist).__name__}")
    rate = _positive("rate_bps", rate_bps)
    return cn0_dist.sf(_real("required_eb_n0_db", required_eb_n0_db) + 10.0 * math.log10(rate))


# --------------------------------------------------------------------------------------------
# Go-Back-N with the round-trip light time
# --------------------------------------------------------------------------------------------


def round_trip_light_time_s(range_m: float) -> float:
    """``2 range / c`` [s]: the round trip of a frame and its acknowledgement (processing and the
    motion of the Earth over the trip neglected)."""
    return 2.0 * _positive("range_m", range_m) / C_M_S


def pipe_frames(rate_bps: float, frame_bits: int, rtt_s: float) -> int:
    """``beta = 1 + ceil(RTT / T_f)``, ``T_f = frame_bits / rate_bps``: the slots from the start of a
    frame until the sender can act on its acknowledgement (module docstring)."""
    x = (
        _nonnegative("rtt_s", rtt_s)
        * _positive("rate_bps", rate_bps)
        / _count("frame_bits", frame_bits)
    )
    return 1 + math.ceil(round(x, 9))  # round: an RTT of exactly k frame times is k, not k + 1


def go_back_n_efficiency(fer, window: int, pipe, p_ack: float = 0.0):
    """Delivered frames per frame time of Go-Back-N, eq. (*) of the module docstring (renewal
    reward; reduces to eq:arq-data-rate with N = ``pipe`` when ``window >= pipe``).

    ``fer`` in [0, 1] and ``pipe`` (>= 1, :func:`pipe_frames`) broadcast (arrays allowed);
    ``window`` >= 1 frames; ``p_ack`` in [0, 1) the acknowledgement-channel FER."""
    f = np.asarray(fer, dtype=float)
    if not np.all((f >= 0.0) & (f <= 1.0)):  # also refuses NaN
        raise ValueError(f"fer must be in [0, 1], got {fer!r}")
    beta = np.asarray(pipe)
    if not np.issubdtype(beta.dtype, np.integer) or np.any(beta < 1):
        raise ValueError(f"pipe must be an int >= 1 (or ints), got {pipe!r}")
    w = np.minimum(_count("window", window), beta)
    s = (1.0 - f) * (1.0 - _probability("p_ack", p_ack, hi_open=True))
    with np.errstate(divide="ignore", invalid="ignore"):
        log_s = portable.log(s)  # -inf at s = 0 (libm: sim.models.portable)
        s_w = portable.exp(w * log_s)
        g = np.where(s < 1.0, (1.0 - s) / -portable.expm1(w * log_s), 1.0 / w)  # 1/W' at s = 1
    eta = s / (g * (beta - w * s_w) + s)
    return float(eta) if eta.ndim == 0 else eta


def go_back_n_throughput_bps(
    rate_bps: float, fer, frame_bits: int, rtt_s: float, window: int, p_ack: float = 0.0
):
    """Go-Back-N delivered rate [bps] ``eta R_b`` at raw rate ``rate_bps``, frame error rate
    ``fer`` (scalar or array), ``frame_bits`` per frame, round trip ``rtt_s`` [s] and ``window``."""
    rate = _positive("rate_bps", rate_bps)
    return rate * go_back_n_efficiency(fer, window, pipe_frames(rate, frame_bits, rtt_s), p_ack)


def _fer(eb_n0_db: np.ndarray, code: C.FrameErrorCurve) -> np.ndarray:
    """``code.fer`` on an array (sim.models.comms.FrameErrorCurve.fer_rows: the planner
    evaluates ~1e6 points)."""
    return code.fer_rows(eb_n0_db)


@dataclass(frozen=True, eq=False)
class ThroughputDistribution:
    """The Go-Back-N delivered rate [bps] as a distribution over the C/N0 ``cn0``.

    ``mean_bps``, ``std_bps``: its moments (over the samples for Monte Carlo, by quadrature over
    the Gaussian otherwise); ``samples_bps``: per C/N0 sample (Monte Carlo only); ``pipe`` the
    go-back distance beta; :meth:`quantile` maps the C/N0 quantile (the rate is non-decreasing in
    C/N0, so the map is exact).
    """

    cn0: Cn0Distribution
    rate_bps: float
    code: C.FrameErrorCurve
    frame_bits: int
    rtt_s: float
    window: int
    p_ack: float
    pipe: int
    mean_bps: float
    std_bps: float
    samples_bps: np.ndarray | None = field(default=None)

    def quantile(self, p):
        """The ``p``-quantile [bps] of the delivered rate."""
        q = np.asarray(self.cn0.quantile(p))
        return _throughput(q, self.rate_bps, self.code, self.pipe, self.window, self.p_ack)


def _throughput(cn0_dbhz, rate_bps, code, pipe, window, p_ack):
    fer = _fer(cn0_dbhz - 10.0 * math.log10(rate_bps), code)
    return rate_bps * go_back_n_efficiency(fer, window, pipe, p_ack)


def gbn_throughput_distribution(
    cn0_dist: Cn0Distribution,
    rate_bps: float,
    code: C.FrameErrorCurve,
    frame_bits: int,
    rtt_s: float,
    window: int,
    p_ack: float = 0.0,
) -> ThroughputDistribution:
    """The Go-Back-N delivered rate (eq. (*) of the module docstring, eq:arq-data-rate when the
    window covers the round trip) as a distribution: ``R_b eta(f(C/N0 - 10 log10 R_b))`` over
    ``cn0_dist``, with ``code``'s FER curve ``f`` (sim.models.comms), frames of ``frame_bits``,
    round-trip light time ``rtt_s`` [s] (:func:`round_trip_light_time_s`), ``window`` frames and
    acknowledgement-channel FER ``p_ack``."""
    if not isinstance(cn0_dist, Cn0Distribution):
        raise ValueError(f"cn0_dist must be a Cn0Distribution, got {type(cn0_dist).__name__}")
    if not isinstance(code, C.FrameErrorCurve):
        raise ValueError(f"code must be a FrameErrorCurve, got {type(code).__name__}")
    rate = _positive("rate_bps", rate_bps)
    pipe = pipe_frames(rate, frame_bits, rtt_s)
    window, p_ack = _count("window", window), _probability("p_ack", p_ack, hi_open=True)
    x, w = cn0_dist._nodes()
    y = _throughput(x, rate, code, pipe, window, p_ack)
    mean = portable.dot(w, y)
    if cn0_dist.samples_dbhz is not None:
        std = float(np.std(y, ddof=1))
    else:
        std = math.sqrt(max(portable.dot(w, (y - mean) ** 2), 0.0))
    samples = _readonly(y) if cn0_dist.samples_dbhz is not None else None
    return ThroughputDistribution(
        cn0_dist, rate, code, int(frame_bits), float(rtt_s), window, p_ack, pipe, mean, std, samples
    )


# --------------------------------------------------------------------------------------------
# The downlink rate to plan
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RatePlan:
    """A planned downlink rate. ``rate_bps``: 0.0 when the link is closed (no rate qualifies or the
    rate would be below ``link.min_rate_bps``); ``p_margin``: ``P(Eb/N0 >= required)`` at the rate
    (at the lowest rate considered when closed: the best it could have been);
    ``expected_throughput_bps``: the mean Go-Back-N delivered rate at it (0 when closed)."""

    rate_bps: float
    objective: str
    p_margin: float
    expected_throughput_bps: float


def plan_downlink_rate(
    cn0_dist: Cn0Distribution,
    link: C.LinkParams,
    *,
    frame_bits: int,
    rtt_s: float,
    window: int,
    p_ack: float = 0.0,
    p_required: float = 0.99,
    objective: str = "margin",
    candidates_bps=None,
) -> RatePlan:
    """The downlink rate to fly for a pass, from the C/N0 distribution.

    ``objective="margin"``: the highest rate whose link closes with probability >= ``p_required``,
    ``P(C/N0 - 10 log10 R >= link.required_eb_n0_db) >= p``: in closed form
    ``10 log10 R = q_{1-p}(C/N0) - Eb/N0_req`` (the statistical replacement of eq:data-rate's
    margin M), or the highest such among ``candidates_bps``. ``objective="throughput"``: the rate
    maximising the expected Go-Back-N delivered rate (:func:`gbn_throughput_distribution`), among
    ``candidates_bps`` or on a 0.1 dB grid from ``link.min_rate_bps`` to ``link.max_rate_bps``.
    Rates are capped at ``link.max_rate_bps``; below ``link.min_rate_bps`` the link is closed.
    """
    if not isinstance(link, C.LinkParams):
        raise ValueError(f"link must be a sim.models.comms.LinkParams, got {type(link).__name__}")
    p = _probability("p_required", p_required)
    if not 0.0 < p < 1.0:
        raise ValueError(f"p_required must be in (0, 1), got {p}")
    if objective not in ("margin", "throughput"):
        raise ValueError(f"objective must be 'margin' or 'throughput', got {objective!r}")
    lo, hi = link.min_rate_bps, link.max_rate_bps
    if candidates_bps is None:
        n = 1 + math.ceil(10.0 * math.log10(hi / lo) / _RATE_STEP_DB)
        cand = np.geomspace(lo, hi, n) if objective == "throughput" else None
    else:
        cand = np.unique(np.asarray(candidates_bps, dtype=float))
        if cand.size == 0 or not np.all(np.isfinite(cand) & (cand > 0.0)):
            raise ValueError(f"candidates_bps must be finite rates > 0, got {candidates_bps!r}")
        cand = cand[(cand >= lo) & (cand <= hi)]
        if cand.size == 0:
            raise ValueError(f"candidates_bps: none in [{lo}, {hi}] bps (link.min/max_rate_bps)")
    req = link.required_eb_n0_db

    def p_margin(r: float) -> float:
        return margin_probability(cn0_dist, r, req)

    def throughput(r: float) -> float:
        return gbn_throughput_distribution(
            cn0_dist, r, link.code, frame_bits, rtt_s, window, p_ack
        ).mean_bps

    if objective == "margin" and cand is None:
        # 1e-9 dB below the quantile: the sample on it still closes after the dB round trip
        rate = min(10.0 ** ((cn0_dist.quantile(1.0 - p) - req - 1e-9) / 10.0), hi)
        rate = rate if rate >= lo else 0.0
    elif objective == "margin":
        ok = [r for r in cand if p_margin(r) >= p]
        rate = float(max(ok)) if ok else 0.0
    else:  # a loop: measured 0.19 s against 1.6 s for one (candidates x nodes) array
        mean = [throughput(r) for r in cand]
        rate = float(cand[int(np.argmax(mean))]) if max(mean) > 0.0 else 0.0
    if rate == 0.0:
        return RatePlan(0.0, objective, p_margin(lo if cand is None else cand[0]), 0.0)
    return RatePlan(rate, objective, p_margin(rate), throughput(rate))


# --------------------------------------------------------------------------------------------
# Packet-level Go-Back-N simulation
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _gbn_kernel(lost, ack_lost, window, pipe):  # pragma: no cover - compiled
    """Slot-by-slot Go-Back-N. Returns (delivered per slot, transmissions, go-backs).

    Sender: ``base`` (oldest frame not yet acknowledged), ``nxt`` (next to send), ``epoch``
    (bumped at each go-back: feedback of a transmission from an older epoch is stale and ignored).
    At the start of slot t it reads the feedback of the transmission of slot t - pipe: an ACK
    slides the window, a missing one (frame lost, discarded, or ACK lost) sends it back to
    ``base``; then it sends ``nxt`` if the window allows. Receiver: accepts the frame it expects
    (delivered), acknowledges it and any duplicate of an older one, discards the rest.
    """
    n = lost.size
    tx_seq = np.full(pipe, -1, np.int64)  # ring buffer over the last `pipe` slots
    tx_epoch = np.zeros(pipe, np.int64)
    tx_acked = np.zeros(pipe, np.bool_)
    delivered = np.zeros(n, np.bool_)
    base = nxt = epoch = rcv_next = sent = go_backs = 0
    for t in range(n):
        j = t % pipe
        if tx_seq[j] >= 0 and tx_epoch[j] == epoch:  # feedback of the frame sent at t - pipe
            if tx_acked[j]:
                base += 1
            else:
                nxt = base
                epoch += 1
                go_backs += 1
        tx_seq[j] = -1
        if nxt < base + window:
            seq = nxt
            nxt += 1
            sent += 1
            acked = False
            if not lost[t] and seq <= rcv_next:
                if seq == rcv_next:
                    rcv_next += 1
                    delivered[t] = True
                acked = not ack_lost[t]
            tx_seq[j] = seq
            tx_epoch[j] = epoch
            tx_acked[j] = acked
    return delivered, sent, go_backs


@dataclass(frozen=True)
class GbnResult:
    """Outcome of :func:`simulate_go_back_n`.

    ``n_slots`` frame times simulated (``duration_s``); ``transmissions``, ``delivered_frames``
    (new frames accepted in order by the receiver), ``go_backs``; ``efficiency`` delivered frames
    per slot and ``delivered_bps = efficiency rate_bps``; ``efficiency_stderr``: its standard error
    by batch means over ``n_batches`` equal batches (Law & Kelton 2000, *Simulation Modeling and
    Analysis* 3rd ed., sec. 9.5.3). The batches must hold many renewal cycles
    (``n_slots / n_batches / pipe`` pipes a batch): measured over 40 seeds at FER 0.5, W = 7,
    pipe 1001, the z-scores had std 1.5 with 100 pipes a batch (stderr too small), 0.95 with 1000.
    """

    rate_bps: float
    frame_bits: int
    window: int
    pipe: int
    n_slots: int
    duration_s: float
    transmissions: int
    delivered_frames: int
    go_backs: int
    efficiency: float
    efficiency_stderr: float
    n_batches: int

    @property
    def delivered_bps(self) -> float:
        return self.efficiency * self.rate_bps

    def interval_bps(self, confidence: float = 0.99) -> tuple[float, float]:
        """Confidence interval [bps] of the long-run delivered rate: the batch-means Student-t
        interval, widened by ``2 W' / n_slots``, ``W' = min(window, pipe)`` the most frames one
        pipe carries: the burst cut off at the end of the run, a deterministic bound of the
        truncation that also covers a run with no error at all."""
        c = _real("confidence", confidence)
        if not 0.0 < c < 1.0:
            raise ValueError(f"confidence must be in (0, 1), got {c}")
        h = stats.t.ppf(0.5 + 0.5 * c, self.n_batches - 1) * self.efficiency_stderr
        h += 2.0 * min(self.window, self.pipe) / self.n_slots
        return (self.efficiency - h) * self.rate_bps, (self.efficiency + h) * self.rate_bps


def simulate_go_back_n(
    rng: np.random.Generator,
    fer: float,
    rate_bps: float,
    frame_bits: int,
    rtt_s: float,
    window: int,
    n_frames: int | None = None,
    duration_s: float | None = None,
    p_ack: float = 0.0,
    n_batches: int = 20,
) -> GbnResult:
    """Packet-level Go-Back-N over ``n_frames`` frame times (or ``duration_s``; exactly one).

    Frames are lost independently with probability ``fer`` and acknowledgements with ``p_ack``
    (drawn in two blocks from ``rng``); the feedback on a frame reaches the sender ``pipe_frames``
    slots after it was sent (the round trip ``rtt_s`` rounded up to frame times); window
    ``window`` frames. The protocol runs slot by slot in a compiled loop (the state of one slot
    depends on the last; measured: pure Python 0.34 us a slot, numba 2 ns, so the test sweep of
    2e7 slots takes 0.05 s instead of 7 s).
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
    fer = _probability("fer", fer)
    p_ack = _probability("p_ack", p_ack, hi_open=True)
    rate = _positive("rate_bps", rate_bps)
    frame_bits, window = _count("frame_bits", frame_bits), _count("window", window)
    pipe = pipe_frames(rate, frame_bits, rtt_s)
    t_frame = frame_bits / rate
    if (n_frames is None) == (duration_s is None):
        raise ValueError("give exactly one of n_frames and duration_s")
    n = (
        _count("n_frames", n_frames)
        if duration_s is None
        else round(_positive("duration_s", duration_s) / t_frame)
    )
    n_batches = _count("n_batches", n_batches)
    if n_batches < 2 or n < n_batches:
        raise ValueError(
            f"n_batches must be >= 2 and <= the frames simulated ({n}), got {n_batches}"
        )
    lost = rng.random(n) < fer
    ack_lost = rng.random(n) < p_ack if p_ack > 0.0 else np.zeros(n, np.bool_)
    delivered, sent, go_backs = _gbn_kernel(lost, ack_lost, window, pipe)
    m = n // n_batches
    batches = delivered[: m * n_batches].reshape(n_batches, m).mean(axis=1)
    return GbnResult(
        rate_bps=rate,
        frame_bits=frame_bits,
        window=window,
        pipe=pipe,
        n_slots=n,
        duration_s=n * t_frame,
        transmissions=int(sent),
        delivered_frames=int(delivered.sum()),
        go_backs=int(go_backs),
        efficiency=float(delivered.mean()),
        efficiency_stderr=float(batches.std(ddof=1) / math.sqrt(n_batches)),
        n_batches=n_batches,
    )


# --------------------------------------------------------------------------------------------
# The link learns: the C/N0 offset from the downlink's measured C/N0
# --------------------------------------------------------------------------------------------

#: Drift of the link's C/N0 offset: a random walk of PSD (0.1 dB)^2 per hour (assumed: the
#: amplifier's ageing and temperature and the station's G/T move by tenths of a dB over hours).
CN0_OFFSET_PSD_DB2_S = 0.1**2 / 3600.0


#: The variance [dB^2] of the default link figures together (:class:`LinkUncertainty`): the
#: part of a :func:`cn0_distribution` that the C/N0 offset learns.
PRIOR_VAR_DB2 = LinkUncertainty().var_db2


def pointing_var_db2(dist: Cn0Distribution) -> float:
    """The variance [dB^2] of a :func:`cn0_distribution` made with the default figures, less
    theirs: what the attitude uncertainty alone contributes through the pointing loss."""
    return max(dist.std_dbhz**2 - PRIOR_VAR_DB2, 0.0)


class Cn0OffsetFilter(Estimator):
    """The link's C/N0 offset ``b`` [dB]: the measured C/N0 (sensor ``downlink_cn0``, its first
    component) less the model's prediction (eq:carrier-to-noise on the design link at the
    estimated range, with the pointing loss at the estimated off-boresight angle:
    :func:`cn0_distribution`, "linear"). A scalar Kalman filter on ``b``: a random walk
    (:data:`CN0_OFFSET_PSD_DB2_S`), prior ``N(0, sigma0_db^2)`` with ``sigma0_db`` the link's
    uncertain figures together (:class:`LinkUncertainty`: what ``b`` stands for); each update's
    noise is the sensor's plus the prediction's own (the attitude covariance through the
    pointing loss). A transmitter power drop, a mispointed antenna or a noisier receiver shows as
    ``b`` leaving 0 by more than its sigma: a fault parameter the detectors can test, and the
    downlink planner flies on the learned ``b`` instead of the prior figures.

    The knowledge source sets the prediction (:meth:`set_prediction`) before each update."""

    labels = ("cn0_offset_db",)

    def __init__(
        self,
        t0_s: float,
        sigma0_db: float | None = None,
        psd_db2_s: float = CN0_OFFSET_PSD_DB2_S,
        gate_probability: float | None = DEFAULT_GATE_PROBABILITY,
        name: str = "link_cn0_offset",
    ) -> None:
        super().__init__(name, t0_s, gate_probability)
        s0 = math.sqrt(PRIOR_VAR_DB2) if sigma0_db is None else sigma0_db
        self._b = 0.0
        self._P = _positive("sigma0_db", s0) ** 2
        self._q = _nonnegative("psd_db2_s", psd_db2_s)
        self._pred: tuple[float, float] | None = None

    @property
    def offset_db(self) -> float:
        return self._b

    @property
    def sigma_db(self) -> float:
        return math.sqrt(self._P)

    def set_prediction(self, cn0_dbhz: float, var_db2: float) -> None:
        """The model's C/N0 [dB-Hz] for the next ``downlink_cn0`` sample, and its variance
        [dB^2] from the attitude uncertainty (not the link figures: ``b`` holds those)."""
        self._pred = (_real("cn0_dbhz", cn0_dbhz), _nonnegative("var_db2", var_db2))

    def uses(self, sensor_id: str) -> bool:
        return sensor_id == "downlink_cn0"

    def _propagate(self, t_s: float, u=None) -> None:
        self._P += self._q * (t_s - self.t_s)

    def _update(self, m) -> Innovation:
        value = np.asarray(m.value, dtype=float)
        if value.shape != (2,):
            return self.reject(m, "shape", f"value of shape {value.shape}, expected (2,)")
        if self._pred is None:
            return self.reject(m, "unused", "no C/N0 prediction was set")
        cn0, var = self._pred
        R = float(np.asarray(m.cov, dtype=float)[0, 0]) + var
        nu = float(value[0]) - (cn0 + self._b)
        rec, dx, P_new = self.kalman_update(
            m, np.array([[self._P]]), np.array([nu]), np.array([[1.0]]), np.array([[R]])
        )
        if dx is not None:
            self._b += float(dx[0])
            self._P = float(P_new[0, 0])
        return rec

    def _mean(self) -> np.ndarray:
        return np.array([self._b])

    def _cov(self) -> np.ndarray:
        return np.array([[self._P]])

    def _copy(self) -> Cn0OffsetFilter:
        c = copy.copy(self)
        c.innovations = []
        c._last_t_by_sensor = dict(self._last_t_by_sensor)
        return c


def with_learned_offset(
    dist: Cn0Distribution, offset_db: float, sigma_db: float
) -> Cn0Distribution:
    """``dist`` (made with the prior :class:`LinkUncertainty`) with its mean moved by a learned
    offset and the prior figures' variance replaced by the offset's (Gaussian)."""
    var = pointing_var_db2(dist) + sigma_db**2
    return Cn0Distribution.gaussian(dist.mean_dbhz + offset_db, math.sqrt(var))
