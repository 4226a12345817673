"""Communications: antenna pattern, link budget, data rate, frame error rate and Go-Back-N ARQ.

Paper sec:communications. The chain a situational-awareness analysis pushes uncertainty through is
``off-axis angle -> pointing loss -> C/N0 (eq:carrier-to-noise) -> data rate (eq:data-rate)
-> FER -> ARQ throughput (eq:arq-data-rate)``; every link of it is a pure function here.

Planned rate, true frame errors
-------------------------------
The data rate of eq:data-rate is a *design* decision, not an observable: it is chosen before a
pass from the *predicted* C/N0 (the design link budget at the predicted range, boresight on the
Earth) less the margin M, and held for the pass (:func:`planned_rate_bps`). What the link then
delivers is set by the *true* C/N0: ``Eb/N0 = C/N0_true - 10 log10(R_b)``, whose frame error rate
is read off the code's curve and drives the Go-Back-N throughput of eq:arq-data-rate
(:func:`link_state_at_rate`). Recomputing the rate from the true C/N0 at every step would pin
the delivered Eb/N0 at ``Eb/N0_req + M`` whatever happens, so that a mispointed antenna, a weak
transmitter or a noisy receiver only lowered the rate and never produced a frame error: the ARQ
term of eq:arq-data-rate would never act. With the rate held, a loss of exactly M puts the link
at the target FER, and a larger loss goes down the code's waterfall.

The required Eb/N0 of eq:data-rate and the curve ``f`` of eq:arq-data-rate belong to one code
(paper, before eq:data-rate: "we can infer the necessary Eb/N0 from coding performance curves by
setting an error rate tolerance"): :class:`LinkParams` names the code and a target FER and reads
the required Eb/N0 off that code's curve (:func:`eb_n0_for_fer_db`).

Decibel conventions
-------------------
Power ratios only: ``db(x) = 10 log10(x)``. Names carry the unit: ``*_db`` (ratio or loss),
``*_dbi`` (gain over isotropic), ``*_dbw``, ``*_dbhz`` (dB-Hz), ``*_dbk`` (dB/K). Losses are
positive numbers and are subtracted (Wertz & Larson, *Space Mission Analysis and Design* (SMAD),
3rd ed. 1999, ch. 13 convention).

Scalars only: the functions take and return Python floats and use :mod:`math`, because they run
about 1e6 times per simulated day and numpy/scipy call overhead on scalars is 10-50x higher.

Paper figures and what they mean (see :class:`LinkParams`)
----------------------------------------------------------
The paper (sec:experiments) gives: 8450 MHz, "dipole antenna" with 28.1 dB gain and a "beam width
of 0.1 deg", 50 W, 1 dB line loss, 100 K noise temperature, 7.3 dB coding gain, "energy per bit"
4.2 dB, 1 MB/s limit. These are the MuSCAT DART/DARE mission-file values (nasa/muscat,
``Mission/Mission_DART.m``), where ``beamwidth = 0.1`` is annotated ``[MHz]`` (a *bandwidth*) and
the 100 K is the receiver noise temperature. Three inconsistencies are handled here:

* 28.1 dBi and 0.1 deg cannot both hold for any aperture antenna (see :class:`AntennaPattern`);
  a dipole has 2.15 dBi, not 28.1. The default pattern derives the beamwidth from the gain.
* "Required Eb/N0 4.2 dB" and "coding gain 7.3 dB" are listed without naming the code or the
  error rate they hold for. Neither fits the two CCSDS curves here: at 4.2 dB both have FER below
  1e-30 (4.2 dB is 3.2 dB above the turbo code's 1.0 dB at FER 1e-4, so 4.2 dB with
  a 3 dB margin is a 6.2 dB margin in disguise), and subtracting the coding gain as MuSCAT does
  (``True_SC_Communication.func_link_budget``: ``Eb/N0 = (Eb_req + margin) - coding_gain``,
  4.2 - 7.3 = -3.1 dB) falls below the Shannon limit (-1.59 dB) where every code has FER ~ 1.
  The required Eb/N0 is therefore read off the chosen code's curve at a target FER (see
  :class:`LinkParams`); :func:`coding_gain_db` gives the coding gain that goes with it.
* The paper gives no ground-station figures; the default is a DSN 34 m beam-waveguide antenna at
  X band (:data:`DSN_34M_BWG_X_G_OVER_T_DBK`).
"""

from __future__ import annotations

import itertools
import math
import types
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtr, ndtri

from sim.models.constants import BOLTZMANN_DBW_K_HZ, C_M_S

__all__ = [
    "CCSDS_FRAME_BITS",
    "CONCATENATED_RS_CONV_R12",
    "DSN_34M_BWG_X_G_OVER_T_DBK",
    "GO_BACK_N_WINDOW",
    "NAMED_CODES",
    "PAPER_PRINTED_BEAMWIDTH_RAD",
    "PARABOLIC_GAIN_BEAMWIDTH_DEG2",
    "REQUIRED_EB_N0_TOLERANCE_DB",
    "SIDELOBE_FLOOR_DBI",
    "TURBO_R12_K8920",
    "AntennaPattern",
    "FrameErrorCurve",
    "LinkParams",
    "LinkState",
    "beamwidth_from_gain_rad",
    "carrier_to_noise_dbhz",
    "code_by_name",
    "coding_gain_db",
    "data_rate_bps",
    "db",
    "eb_n0_db",
    "eb_n0_for_fer_db",
    "eirp_dbw",
    "fer_curve",
    "free_space_loss_db",
    "g_over_t_dbk",
    "gain_db",
    "gain_from_beamwidth_dbi",
    "go_back_n_rate_bps",
    "link_state",
    "link_state_at_rate",
    "nominal_cn0_dbhz",
    "planned_rate_bps",
    "pointing_loss_db",
    "received_cn0_dbhz",
    "uncoded_bpsk_eb_n0_for_fer_db",
    "uncoded_bpsk_fer",
    "undb",
]

# --------------------------------------------------------------------------------------------
# Module constants (each with unit and source)
# --------------------------------------------------------------------------------------------

#: Gain-beamwidth product of a parabolic dish [deg^2]: G ~ 27 000 / theta_3dB_deg^2, i.e.
#: G_dBi = 44.3 - 20 log10(theta_3dB_deg), for aperture efficiency 0.55. SMAD 3rd ed. eq. 13-20.
PARABOLIC_GAIN_BEAMWIDTH_DEG2: float = 27_000.0

#: The half-power beamwidth as printed in the paper (sec:experiments), 0.1 deg, in rad.
#: Kept as an alternative to pass as ``AntennaPattern.half_power_beamwidth_rad``; see the
#: AntennaPattern docstring for why it is not the default.
PAPER_PRINTED_BEAMWIDTH_RAD: float = math.radians(0.1)

#: Far-sidelobe / back-lobe gain floor [dBi]: -10 dBi, the far-sidelobe envelope of the ITU-R
#: S.465 / S.580 reference antenna patterns (beyond about 48 deg off axis).
SIDELOBE_FLOOR_DBI: float = -10.0

#: Ground G/T [dB/K] of a DSN 34 m beam-waveguide (BWG) antenna receiving X band (8.4-8.5 GHz),
#: at zenith, clear sky: gain about 68.2 dBi and operating system noise temperature about 25 K
#: (DSN Telecommunications Link Design Handbook 810-005, module 104 "34-m BWG Stations
#: Telecommunications Interfaces"): 68.2 - 10 log10(25) = 54.2 dB/K. Values as recalled from
#: that module; low elevation and weather lower it by up to about 1-2 dB.
DSN_34M_BWG_X_G_OVER_T_DBK: float = 54.2

#: How far [dB] an explicitly given required Eb/N0 may sit above the Eb/N0 at which the chosen
#: code's curve reaches the target FER: 0.1 dB, the read-off accuracy of the CCSDS 130.1-G-3
#: curve points below (see :class:`LinkParams`).
REQUIRED_EB_N0_TOLERANCE_DB: float = 0.1

#: Information bits per frame of both named codes: 8920 (CCSDS 131.0-B turbo block k = 8920;
#: RS(255,223) at interleaving depth 5 carries 5 * 223 * 8 = 8920 bits).
CCSDS_FRAME_BITS: int = 8920

#: Frames outstanding before an ACK, N of eq:arq-data-rate (Go-Back-N; the CCSDS COP-1 FOP
#: window is of this order). Assumed; the truth's link and the onboard planner share it.
GO_BACK_N_WINDOW: int = 7

_SQRT2: float = math.sqrt(2.0)


# --------------------------------------------------------------------------------------------
# Decibel helpers
# --------------------------------------------------------------------------------------------


def _check_finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def _check_positive(name: str, value: float) -> float:
    value = _check_finite(name, value)
    if value <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value}")
    return value


def _check_nonnegative(name: str, value: float) -> float:
    value = _check_finite(name, value)
    if value < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value}")
    return value


def db(x: float) -> float:
    """Power ratio to decibels, ``10 log10(x)``; ``x`` must be > 0."""
    return 10.0 * math.log10(_check_positive("x", x))


def undb(x_db: float) -> float:
    """Decibels to power ratio, ``10**(x_db/10)``."""
    return 10.0 ** (_check_finite("x_db", x_db) / 10.0)


def g_over_t_dbk(gain_dbi: float, system_noise_temp_k: float) -> float:
    """Receiver figure of merit ``G/T = G - 10 log10(T_sys)`` [dB/K] (SMAD 3rd ed. §13.3)."""
    return _check_finite("gain_dbi", gain_dbi) - db(
        _check_positive("system_noise_temp_k", system_noise_temp_k)
    )


# --------------------------------------------------------------------------------------------
# Propagation
# --------------------------------------------------------------------------------------------


def free_space_loss_db(range_m: float, frequency_hz: float) -> float:
    """Free-space path loss ``L_s = 20 log10(4 pi d f / c)`` [dB] (SMAD 3rd ed. eq. 13-13)."""
    d = _check_positive("range_m", range_m)
    f = _check_positive("frequency_hz", frequency_hz)
    return 20.0 * math.log10(4.0 * math.pi * d * f / C_M_S)


# --------------------------------------------------------------------------------------------
# Antenna
# --------------------------------------------------------------------------------------------


def beamwidth_from_gain_rad(gain_dbi: float) -> float:
    """Half-power beamwidth [rad] of a parabolic dish of peak gain ``gain_dbi``.

    ``theta_3dB_deg = sqrt(27000 / G)`` (SMAD 3rd ed. eq. 13-20, efficiency 0.55). 28.1 dBi gives
    6.47 deg. Raises ValueError when the result exceeds 180 deg (gain below about -0.8 dBi), where
    the dish relation means nothing.
    """
    g = _check_finite("gain_dbi", gain_dbi)
    theta_deg = math.sqrt(PARABOLIC_GAIN_BEAMWIDTH_DEG2 / 10.0 ** (g / 10.0))
    if theta_deg > 180.0:
        raise ValueError(
            f"gain_dbi={g} implies a beamwidth of {theta_deg:.1f} deg > 180 deg; the parabolic "
            "dish relation (SMAD eq. 13-20) does not apply"
        )
    return math.radians(theta_deg)


def gain_from_beamwidth_dbi(half_power_beamwidth_rad: float) -> float:
    """Peak gain [dBi] of a parabolic dish of half-power beamwidth (inverse of SMAD eq. 13-20)."""
    theta = _check_positive("half_power_beamwidth_rad", half_power_beamwidth_rad)
    return db(PARABOLIC_GAIN_BEAMWIDTH_DEG2 / math.degrees(theta) ** 2)


@dataclass(frozen=True)
class AntennaPattern:
    """Main-lobe antenna pattern: parabolic (Gaussian-beam) roll-off down to a sidelobe floor.

    Fields
    ------
    peak_gain_dbi: on-axis gain [dBi].
    half_power_beamwidth_rad: full -3 dB beamwidth [rad]. ``None`` (default) derives it from the
        peak gain by :func:`beamwidth_from_gain_rad`.
    floor_gain_dbi: the gain never falls below this (far sidelobes / back lobe), so that the
        pointing loss is bounded and never -inf. Default :data:`SIDELOBE_FLOOR_DBI` (-10 dBi).

    The paper's printed figures are inconsistent. It prints 28.1 dB gain and a 0.1 deg beam width.
    For a parabolic dish ``G ~ 27000 / theta_deg^2`` (SMAD eq. 13-20), so a 0.1 deg beam implies
    ``10 log10(27000 / 0.1^2) = 64.3 dBi`` (a 22 m dish at 8.45 GHz), while 28.1 dBi implies
    ``theta = sqrt(27000 / 10^2.81) = 6.47 deg`` (a ~0.4 m dish). The paper also calls it a dipole
    (2.15 dBi). In the MuSCAT mission file behind the paper the 0.1 is annotated ``[MHz]``: it is a
    bandwidth, not a beam width. The default therefore keeps the gain, which sets the link budget,
    and derives the beamwidth from it; ``AntennaPattern(28.1, PAPER_PRINTED_BEAMWIDTH_RAD)`` gives
    the printed 0.1 deg beam (with it, 0.1 deg of mispointing already costs 12 dB).
    """

    peak_gain_dbi: float
    half_power_beamwidth_rad: float | None = None
    floor_gain_dbi: float = SIDELOBE_FLOOR_DBI
    # Precomputed for the per-step functions.
    _loss_per_rad2_db: float = field(init=False, repr=False, compare=False)
    _max_loss_db: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        g = _check_finite("peak_gain_dbi", self.peak_gain_dbi)
        floor = _check_finite("floor_gain_dbi", self.floor_gain_dbi)
        if floor >= g:
            raise ValueError(f"floor_gain_dbi must be < peak_gain_dbi ({g}), got {floor}")
        if self.half_power_beamwidth_rad is None:
            theta = beamwidth_from_gain_rad(g)
        else:
            theta = _check_positive("half_power_beamwidth_rad", self.half_power_beamwidth_rad)
            if theta > math.pi:
                raise ValueError(f"half_power_beamwidth_rad must be <= pi, got {theta}")
        object.__setattr__(self, "peak_gain_dbi", g)
        object.__setattr__(self, "floor_gain_dbi", floor)
        object.__setattr__(self, "half_power_beamwidth_rad", theta)
        object.__setattr__(self, "_loss_per_rad2_db", 12.0 / theta**2)
        object.__setattr__(self, "_max_loss_db", g - floor)


def _check_off_axis(off_axis_rad: float) -> float:
    a = _check_nonnegative("off_axis_rad", off_axis_rad)
    if a > math.pi:
        raise ValueError(f"off_axis_rad must be in [0, pi], got {a}")
    return a


def pointing_loss_db(off_axis_rad: float, pattern: AntennaPattern) -> float:
    """Pointing loss ``L_theta = 12 (theta / theta_3dB)^2`` [dB] (SMAD 3rd ed. eq. 13-21).

    Capped at ``peak_gain_dbi - floor_gain_dbi`` (the gain then sits on the sidelobe floor), so it
    is finite for every angle in [0, pi]. 3 dB at half the beamwidth, by construction.
    """
    a = _check_off_axis(off_axis_rad)
    return min(pattern._loss_per_rad2_db * a * a, pattern._max_loss_db)


def gain_db(off_axis_rad: float, pattern: AntennaPattern) -> float:
    """Antenna gain [dBi] at ``off_axis_rad`` from boresight: peak minus :func:`pointing_loss_db`."""
    a = _check_off_axis(off_axis_rad)
    # Clamp on the gain itself so the floor holds exactly (peak - (peak - floor) can round below).
    return max(pattern.peak_gain_dbi - pattern._loss_per_rad2_db * a * a, pattern.floor_gain_dbi)


# --------------------------------------------------------------------------------------------
# Frame error rate curves
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FrameErrorCurve:
    """Frame-error-rate curve ``FER(Eb/N0)`` of a named code: a probit (erfc) fit through points.

    ``FER(x) = 1/2 erfc((x - mu_db) / (sqrt(2) sigma_db))`` with ``x = Eb/N0`` in dB, i.e. the
    waterfall is a normal CDF in dB. ``mu_db`` (FER = 1/2) and ``sigma_db`` (steepness) are the
    least-squares fit of ``x_i = mu + sigma * z_i``, ``z_i = Q^-1(FER_i)``, through ``points``;
    exact for two points. Monotone decreasing, in [0, 1]; it has no error floor, so use it only
    down to about the lowest FER of its points.

    Fields: ``name``; ``points``: ``((eb_n0_db, fer), ...)`` with at least two points, FER in
    (0, 1) and strictly decreasing as Eb/N0 increases; ``source``: where the points come from.
    """

    name: str
    points: tuple[tuple[float, float], ...]
    source: str = ""
    mu_db: float = field(init=False)
    sigma_db: float = field(init=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError("name must be a non-empty string")
        try:
            pts = tuple((float(x), float(p)) for x, p in self.points)
        except (TypeError, ValueError) as exc:
            raise ValueError("points must be a sequence of (eb_n0_db, fer) pairs") from exc
        if len(pts) < 2:
            raise ValueError(f"points must hold at least 2 (eb_n0_db, fer) pairs, got {len(pts)}")
        pts = tuple(sorted(pts))
        for x, p in pts:
            if not math.isfinite(x):
                raise ValueError(f"points: eb_n0_db must be finite, got {x}")
            if not 0.0 < p < 1.0:
                raise ValueError(f"points: fer must be in (0, 1), got {p}")
        for (x0, p0), (x1, p1) in itertools.pairwise(pts):
            if x1 <= x0 or p1 >= p0:
                raise ValueError(
                    "points: eb_n0_db must be distinct and fer strictly decreasing with it, "
                    f"got ({x0}, {p0}) then ({x1}, {p1})"
                )
        x = np.array([q[0] for q in pts])
        z = -ndtri(np.array([q[1] for q in pts]))  # Q^-1(fer)
        # The least-squares line x = mu + sigma z in closed form, each sum exactly rounded
        # (math.fsum): np.polyfit's LAPACK solve rounds by the CPU's kernels (sim.models.portable).
        zl, xl = z.tolist(), x.tolist()
        z_mean, x_mean = math.fsum(zl) / len(zl), math.fsum(xl) / len(xl)
        sigma = math.fsum((a - z_mean) * (b - x_mean) for a, b in zip(zl, xl, strict=True))
        sigma /= math.fsum((a - z_mean) ** 2 for a in zl)
        mu = x_mean - sigma * z_mean
        if not sigma > 0.0:  # cannot happen with decreasing points; guards the fit
            raise ValueError(f"points give a non-decreasing fit (sigma_db={sigma})")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "mu_db", float(mu))
        object.__setattr__(self, "sigma_db", float(sigma))

    def fer(self, eb_n0_db: float) -> float:
        """Frame error rate at ``eb_n0_db`` (probability, in [0, 1])."""
        x = _check_finite("eb_n0_db", eb_n0_db)
        return 0.5 * math.erfc((x - self.mu_db) / (_SQRT2 * self.sigma_db))

    def fer_rows(self, eb_n0_db: np.ndarray) -> np.ndarray:
        """:meth:`fer` of an array, unchecked (the same probit, for distributions of many
        points): ``Phi((mu - x) / sigma)`` = ``erfc((x - mu) / (sqrt(2) sigma)) / 2``."""
        return ndtr((self.mu_db - np.asarray(eb_n0_db, dtype=float)) / self.sigma_db)


#: CCSDS turbo code, rate 1/2, information block 8920 bits (CCSDS 131.0-B), on BPSK/AWGN.
#: Points read off the turbo-code FER figures of CCSDS 130.1-G-3 "TM Synchronization and Channel
#: Coding - Summary of Concept and Rationale" (Green Book), to about +/- 0.1 dB: FER 1e-1 near
#: 0.7 dB and FER 1e-4 near 1.0 dB. (Capacity limit of a rate-1/2 binary code: 0.19 dB.)
TURBO_R12_K8920: FrameErrorCurve = FrameErrorCurve(
    name="CCSDS turbo r=1/2 k=8920",
    points=((0.7, 1e-1), (1.0, 1e-4)),
    source="CCSDS 130.1-G-3, turbo code FER figure (read off, +/-0.1 dB)",
)

#: CCSDS concatenated code: Reed-Solomon (255,223) outer, interleaving depth 5 (8920-bit frame),
#: with the (7,1/2) convolutional inner code, soft Viterbi decoding, ideal interleaving, BPSK/AWGN.
#: Points read off CCSDS 130.1-G-3 concatenated-code performance figures, to about +/- 0.1 dB:
#: FER 1e-1 near 2.0 dB and FER 1e-4 near 2.5 dB (BER 1e-5 near 2.3-2.5 dB).
CONCATENATED_RS_CONV_R12: FrameErrorCurve = FrameErrorCurve(
    name="CCSDS RS(255,223) I=5 + conv(7,1/2)",
    points=((2.0, 1e-1), (2.5, 1e-4)),
    source="CCSDS 130.1-G-3, concatenated code performance figure (read off, +/-0.1 dB)",
)


#: The named codes a scenario may choose (``comms.code``), by key. Every key names a code of
#: CCSDS 131.0-B (TM Synchronization and Channel Coding, Blue Book) with its curve from CCSDS
#: 130.1-G-3 (Green Book): the required Eb/N0 of eq:data-rate and the ``f`` of eq:arq-data-rate
#: are both taken from the one chosen here.
NAMED_CODES: Mapping[str, FrameErrorCurve] = types.MappingProxyType(
    {
        "turbo_r12_k8920": TURBO_R12_K8920,
        "rs255_conv_r12": CONCATENATED_RS_CONV_R12,
    }
)


def code_by_name(name: str) -> FrameErrorCurve:
    """The :class:`FrameErrorCurve` of a key of :data:`NAMED_CODES`; ValueError naming ``code``."""
    if not isinstance(name, str) or name not in NAMED_CODES:
        raise ValueError(f"code must be one of {sorted(NAMED_CODES)}, got {name!r}")
    return NAMED_CODES[name]


def fer_curve(eb_n0_db: float, code: FrameErrorCurve) -> float:
    """Frame error rate ``f(Eb/N0)`` of ``code`` (the ``f`` of eq:arq-data-rate)."""
    return code.fer(eb_n0_db)


def eb_n0_for_fer_db(fer: float, code: FrameErrorCurve) -> float:
    """Inverse of :func:`fer_curve`: the Eb/N0 [dB] at which ``code`` reaches ``fer`` in (0, 1)."""
    p = _check_finite("fer", fer)
    if not 0.0 < p < 1.0:
        raise ValueError(f"fer must be in (0, 1), got {p}")
    return code.mu_db - code.sigma_db * float(ndtri(p))


def uncoded_bpsk_fer(eb_n0_db: float, frame_bits: int) -> float:
    """Exact FER of uncoded BPSK on AWGN: ``1 - (1 - Q(sqrt(2 Eb/N0)))^n``.

    ``Q(sqrt(2 g)) = 1/2 erfc(sqrt(g))`` (Proakis, *Digital Communications*, 5th ed., eq. 4.3-13).
    A reference for cross-checking the :class:`FrameErrorCurve` fit, not a code for the link.
    """
    g = undb(eb_n0_db)
    if isinstance(frame_bits, bool) or not isinstance(frame_bits, (int, np.integer)):
        raise ValueError(f"frame_bits must be an int >= 1, got {frame_bits!r}")
    if frame_bits < 1:
        raise ValueError(f"frame_bits must be an int >= 1, got {frame_bits}")
    ber = 0.5 * math.erfc(math.sqrt(g))
    return -math.expm1(frame_bits * math.log1p(-ber))


def uncoded_bpsk_eb_n0_for_fer_db(fer: float, frame_bits: int) -> float:
    """Inverse of :func:`uncoded_bpsk_fer`: Eb/N0 [dB] at which uncoded BPSK frames of
    ``frame_bits`` bits reach ``fer`` in (0, 1).

    ``BER = 1 - (1 - FER)^(1/n)``, ``Eb/N0 = Q^-1(BER)^2 / 2`` (Proakis 5th ed. eq. 4.3-13).
    """
    p = _check_finite("fer", fer)
    if not 0.0 < p < 1.0:
        raise ValueError(f"fer must be in (0, 1), got {p}")
    if isinstance(frame_bits, bool) or not isinstance(frame_bits, (int, np.integer)):
        raise ValueError(f"frame_bits must be an int >= 1, got {frame_bits!r}")
    if frame_bits < 1:
        raise ValueError(f"frame_bits must be an int >= 1, got {frame_bits}")
    ber = -math.expm1(math.log1p(-p) / int(frame_bits))
    if ber >= 0.5:
        raise ValueError(f"fer={p} needs a bit error rate >= 1/2 ({ber}); no Eb/N0 gives it")
    q_inv = -float(ndtri(ber))
    return db(0.5 * q_inv * q_inv)


def coding_gain_db(code: FrameErrorCurve, fer: float, frame_bits: int = CCSDS_FRAME_BITS) -> float:
    """Coding gain [dB] of ``code`` at frame error rate ``fer``: the Eb/N0 uncoded BPSK needs for
    frames of ``frame_bits`` bits at that FER, less the Eb/N0 the code needs (SMAD 3rd ed. §13.3).

    A derived figure, not a link parameter: the gain depends on the error rate it is quoted at.
    For the turbo code at FER 1e-4 (8920-bit frames): 11.94 - 1.0 = 10.94 dB. The paper's 7.3 dB
    matches the concatenated code's usual figure at BER 1e-5 (9.6 - 2.3 dB), not a FER.
    """
    return uncoded_bpsk_eb_n0_for_fer_db(fer, frame_bits) - eb_n0_for_fer_db(fer, code)


# --------------------------------------------------------------------------------------------
# Link budget
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LinkParams:
    """Downlink (spacecraft to Earth) parameters. Defaults: the paper's (sec:experiments).

    frequency_hz: carrier, 8450 MHz (X band).
    tx_power_w: RF transmit power, 50 W.
    tx_antenna: spacecraft antenna, 28.1 dBi, beamwidth derived (see :class:`AntennaPattern`).
    line_loss_db: transmitter line loss, 1 dB.
    rx_g_over_t_dbk: ground receiver G/T, :data:`DSN_34M_BWG_X_G_OVER_T_DBK` = 54.2 dB/K (the paper
        gives none).
    system_noise_temp_k: the paper's 100 K noise temperature. In MuSCAT it is the ground
        receiver's, paired with a 90 dB ground gain. It is *not* used by the downlink C/N0 here,
        which takes the DSN G/T; it is kept so that ``g_over_t_dbk(G, system_noise_temp_k)`` can
        rebuild a paper/MuSCAT-style G/T (e.g. ``rx_g_over_t_dbk = g_over_t_dbk(68.2, 100)`` =
        48.2 dB/K), or serve an uplink budget.
    atmospheric_loss_db: 0.3 dB, clear-sky X-band attenuation at moderate elevation; polarization
        loss 0.2 dB. Typical values, SMAD 3rd ed. §13.3 (Wertz & Larson 1999).
    code: the link's code, as its frame error rate curve (default CCSDS turbo r=1/2, k=8920;
        :data:`NAMED_CODES`). It is both the ``f`` of eq:arq-data-rate and the source of the
        required Eb/N0 of eq:data-rate.
    target_fer: the frame error rate the link is designed for, in (0, 1/2): 1e-4 by default, the
        lowest FER of the curve points (CCSDS 130.1-G-3) and a usual telemetry frame-loss
        requirement. The curves have no error floor, so do not ask for much less.
    required_eb_n0_db: Eb/N0 [dB] of eq:data-rate. ``None`` (default): read off ``code`` at
        ``target_fer``, ``eb_n0_for_fer_db(target_fer, code)`` (1.0 dB for the turbo code,
        2.5 dB for the concatenated code). A given value must agree with the curve: it may lie
        between that Eb/N0 and :data:`REQUIRED_EB_N0_TOLERANCE_DB` (0.1 dB) above it, so that the
        FER at the threshold is never above the target and the margin is not silently larger than
        ``margin_db``. (The paper's 4.2 dB fits neither curve: see the module docstring.) After
        construction the field holds the value in use.
    margin_db: link margin M, 3 dB (paper, after eq:data-rate). A loss of exactly M at a held
        planned rate puts the delivered Eb/N0 on the required one, i.e. the FER at ``target_fer``.
    max_rate_bps: 8e6 (the paper's "1 MB/s" = 8 Mbit/s; the MuSCAT DART file uses 1000 kbps).
    min_rate_bps: below this the link is declared closed and the rate is 0 (a modelling choice:
        10 bps; carrier and symbol-lock thresholds are not modelled).

    The paper's 7.3 dB coding gain is not a parameter: it follows from the code and the error rate
    (:func:`coding_gain_db`).
    """

    frequency_hz: float = 8.45e9
    tx_power_w: float = 50.0
    tx_antenna: AntennaPattern = field(default_factory=lambda: AntennaPattern(28.1))
    line_loss_db: float = 1.0
    rx_g_over_t_dbk: float = DSN_34M_BWG_X_G_OVER_T_DBK
    system_noise_temp_k: float = 100.0
    atmospheric_loss_db: float = 0.3
    polarization_loss_db: float = 0.2
    code: FrameErrorCurve = TURBO_R12_K8920
    target_fer: float = 1e-4
    required_eb_n0_db: float | None = None
    margin_db: float = 3.0
    max_rate_bps: float = 8e6
    min_rate_bps: float = 10.0

    def __post_init__(self) -> None:
        _check_positive("frequency_hz", self.frequency_hz)
        _check_positive("tx_power_w", self.tx_power_w)
        if not isinstance(self.tx_antenna, AntennaPattern):
            raise ValueError(
                f"tx_antenna must be an AntennaPattern, got {type(self.tx_antenna).__name__}"
            )
        _check_nonnegative("line_loss_db", self.line_loss_db)
        _check_finite("rx_g_over_t_dbk", self.rx_g_over_t_dbk)
        _check_positive("system_noise_temp_k", self.system_noise_temp_k)
        _check_nonnegative("atmospheric_loss_db", self.atmospheric_loss_db)
        _check_nonnegative("polarization_loss_db", self.polarization_loss_db)
        if not isinstance(self.code, FrameErrorCurve):
            raise ValueError(f"code must be a FrameErrorCurve, got {type(self.code).__name__}")
        target = _check_finite("target_fer", self.target_fer)
        if not 0.0 < target < 0.5:
            raise ValueError(f"target_fer must be in (0, 0.5), got {target}")
        curve_db = eb_n0_for_fer_db(target, self.code)
        if self.required_eb_n0_db is None:
            required = curve_db
        else:
            required = _check_finite("required_eb_n0_db", self.required_eb_n0_db)
            if not curve_db <= required <= curve_db + REQUIRED_EB_N0_TOLERANCE_DB:
                raise ValueError(
                    f"required_eb_n0_db must agree with the curve of code {self.code.name!r}: "
                    f"it reaches target_fer={target:g} at {curve_db:.3f} dB, so "
                    f"required_eb_n0_db must be in [{curve_db:.3f}, "
                    f"{curve_db + REQUIRED_EB_N0_TOLERANCE_DB:.3f}] dB, got {required}"
                )
        object.__setattr__(self, "target_fer", target)
        object.__setattr__(self, "required_eb_n0_db", required)
        _check_nonnegative("margin_db", self.margin_db)
        _check_positive("min_rate_bps", self.min_rate_bps)
        _check_positive("max_rate_bps", self.max_rate_bps)
        if self.max_rate_bps < self.min_rate_bps:
            raise ValueError(
                f"max_rate_bps must be >= min_rate_bps ({self.min_rate_bps}), "
                f"got {self.max_rate_bps}"
            )


def eirp_dbw(params: LinkParams) -> float:
    """On-axis EIRP [dBW] = 10 log10(P_tx) + G_tx,peak - L_line (SMAD §13.3; eq:carrier-to-noise).

    Pointing loss is not in the EIRP here; it is one of the losses L of eq:carrier-to-noise.
    """
    return (
        10.0 * math.log10(params.tx_power_w)
        + params.tx_antenna.peak_gain_dbi
        - (params.line_loss_db)
    )


def carrier_to_noise_dbhz(
    params: LinkParams, range_m: float, off_axis_rad: float, extra_loss_db: float = 0.0
) -> float:
    """Received C/N0 [dB-Hz], eq:carrier-to-noise: ``C/N0 = EIRP + G/T - L - k``.

    ``L`` = free-space loss (SMAD eq. 13-13) + transmit pointing loss at ``off_axis_rad``
    (SMAD eq. 13-21) + atmospheric + polarization + ``extra_loss_db`` (fading, implementation,
    faults; >= 0). ``k = BOLTZMANN_DBW_K_HZ`` (-228.599 dBW/(K Hz); the paper rounds to -228.6).
    """
    extra = _check_nonnegative("extra_loss_db", extra_loss_db)
    loss_db = (
        free_space_loss_db(range_m, params.frequency_hz)
        + pointing_loss_db(off_axis_rad, params.tx_antenna)
        + params.atmospheric_loss_db
        + params.polarization_loss_db
        + extra
    )
    return eirp_dbw(params) + params.rx_g_over_t_dbk - loss_db - BOLTZMANN_DBW_K_HZ


#: The received C/N0 as a measurable quantity (what a ground receiver reports) is the same
#: function; the truth world adds measurement noise in the sensor layer, not here.
received_cn0_dbhz = carrier_to_noise_dbhz


def data_rate_bps(params: LinkParams, cn0_dbhz: float) -> float:
    """Raw data rate [bps], eq:data-rate: ``R_b(dB-Hz) = C/N0 - Eb/N0_req - M``.

    ``Eb/N0_req`` is ``params.required_eb_n0_db`` (from the code's curve, see :class:`LinkParams`),
    ``M`` is ``params.margin_db``. Capped at ``max_rate_bps``; returns 0.0 (link closed) when the
    rate would be below ``min_rate_bps``. Give it the *predicted* C/N0 to plan a rate
    (:func:`planned_rate_bps`); the rate it returns for the true C/N0 is the rate the link could
    have carried, not the rate it carries.
    """
    cn0 = _check_finite("cn0_dbhz", cn0_dbhz)
    rb_dbhz = cn0 - params.required_eb_n0_db - params.margin_db
    rb_bps = 10.0 ** (rb_dbhz / 10.0) if rb_dbhz < 300.0 else math.inf  # no overflow error
    if rb_bps < params.min_rate_bps:
        return 0.0
    return min(rb_bps, params.max_rate_bps)


def nominal_cn0_dbhz(params: LinkParams, range_m: float) -> float:
    """Predicted C/N0 [dB-Hz] of the design link: eq:carrier-to-noise with ``params`` as designed,
    the boresight exactly on the Earth (no pointing loss) and no extra loss, at ``range_m``."""
    return carrier_to_noise_dbhz(params, range_m, 0.0)


def planned_rate_bps(params: LinkParams, predicted_cn0_dbhz: float) -> float:
    """Rate [bps] planned for a pass from the predicted C/N0, eq:data-rate: ``C/N0_pred - Eb/N0_req
    - M`` in dB-Hz (capped, 0.0 when closed: :func:`data_rate_bps`).

    By construction the delivered Eb/N0 at this rate, when the true C/N0 equals the prediction,
    is ``Eb/N0_req + M`` (more when the rate is capped), where the FER is at or below
    ``params.target_fer``. The rate is then held (:func:`link_state_at_rate`).
    """
    return data_rate_bps(params, _check_finite("predicted_cn0_dbhz", predicted_cn0_dbhz))


def eb_n0_db(cn0_dbhz: float, rb_bps: float) -> float:
    """Delivered Eb/N0 [dB] = C/N0 - 10 log10(R_b): the argument of f in eq:arq-data-rate."""
    return _check_finite("cn0_dbhz", cn0_dbhz) - 10.0 * math.log10(
        _check_positive("rb_bps", rb_bps)
    )


def go_back_n_rate_bps(
    rb_bps: float,
    cn0_dbhz: float,
    window_n: int,
    p_ack: float,
    fer_curve: FrameErrorCurve,
) -> float:
    """Go-Back-N effective data rate [bps], eq:arq-data-rate, as printed:

    ``R_eff = R_b / (1 + N (1 - [1 - f(C/N0 - R_b)] (1 - P_ack)) / ((1 - f(C/N0 - R_b)) (1 - P_ack)))``

    with ``C/N0 - R_b`` in dB (``R_b`` in dB-Hz = 10 log10(rb_bps)), i.e. the delivered Eb/N0.
    ``N`` = ``window_n`` (>= 1), ``P_ack`` in [0, 1) the acknowledgement-channel FER, ``f`` the FER
    curve. ``rb_bps = 0`` (link closed) gives 0.0. When the frame success probability
    ``(1 - f)(1 - P_ack)`` is 0 (f = 1 to double precision) the limit of the formula, 0.0, is
    returned rather than a division by zero.
    """
    rb = _check_nonnegative("rb_bps", rb_bps)
    cn0 = _check_finite("cn0_dbhz", cn0_dbhz)
    if isinstance(window_n, bool) or not isinstance(window_n, (int, np.integer)):
        raise ValueError(f"window_n must be an int >= 1, got {window_n!r}")
    if window_n < 1:
        raise ValueError(f"window_n must be an int >= 1, got {window_n}")
    pa = _check_finite("p_ack", p_ack)
    if not 0.0 <= pa < 1.0:
        raise ValueError(f"p_ack must be in [0, 1), got {pa}")
    if not isinstance(fer_curve, FrameErrorCurve):
        raise ValueError(f"fer_curve must be a FrameErrorCurve, got {type(fer_curve).__name__}")
    if rb == 0.0:
        return 0.0
    f = fer_curve.fer(cn0 - 10.0 * math.log10(rb))
    success = (1.0 - f) * (1.0 - pa)
    if success <= 0.0:
        return 0.0
    return rb / (1.0 + window_n * (1.0 - success) / success)


# --------------------------------------------------------------------------------------------
# Truth-world summary
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LinkState:
    """One evaluation of the link chain at a rate.

    cn0_dbhz: true received C/N0. rate_bps: the raw rate the link runs at (planned and held;
    0 when closed). eb_n0_db: delivered Eb/N0 = ``cn0_dbhz - 10 log10(rate_bps)`` (at
    ``min_rate_bps`` when the link is closed, i.e. the best it could have been). fer: frame error
    rate at ``eb_n0_db`` on the code's curve. effective_rate_bps: Go-Back-N throughput,
    eq:arq-data-rate.
    """

    cn0_dbhz: float
    eb_n0_db: float
    rate_bps: float
    fer: float
    effective_rate_bps: float


def link_state_at_rate(
    params: LinkParams,
    rate_bps: float,
    true_cn0_dbhz: float,
    window_n: int = 1,
    p_ack: float = 0.0,
) -> LinkState:
    """The link running at a held ``rate_bps`` under the true C/N0: ``Eb/N0 = C/N0 - R_b`` (dB),
    ``f = params.code`` FER at it, ``R_eff`` by Go-Back-N (eq:arq-data-rate) with window
    ``window_n`` and ACK-channel FER ``p_ack``. ``rate_bps = 0`` is a closed link (R_eff = 0)."""
    rb = _check_nonnegative("rate_bps", rate_bps)
    cn0 = _check_finite("true_cn0_dbhz", true_cn0_dbhz)
    ebn0 = eb_n0_db(cn0, rb if rb > 0.0 else params.min_rate_bps)
    fer = params.code.fer(ebn0)
    r_eff = go_back_n_rate_bps(rb, cn0, window_n, p_ack, params.code)
    return LinkState(cn0_dbhz=cn0, eb_n0_db=ebn0, rate_bps=rb, fer=fer, effective_rate_bps=r_eff)


def link_state(
    params: LinkParams,
    range_m: float,
    off_axis_rad: float,
    window_n: int = 1,
    p_ack: float = 0.0,
    extra_loss_db: float = 0.0,
) -> LinkState:
    """The link planned as designed and flown as it is, at one range.

    Rate: :func:`planned_rate_bps` of the nominal link at ``range_m`` (:func:`nominal_cn0_dbhz`:
    boresight on the Earth, no extra loss). Truth: C/N0 at ``off_axis_rad`` with
    ``extra_loss_db``; then :func:`link_state_at_rate`. On boresight with no extra loss the
    delivered Eb/N0 is ``required_eb_n0_db + margin_db``; a pointing or extra loss lowers it
    one for one at the same rate. For a different plan (a held rate, another design) compose
    :func:`planned_rate_bps` and :func:`link_state_at_rate` directly.
    """
    rb = planned_rate_bps(params, nominal_cn0_dbhz(params, range_m))
    cn0 = carrier_to_noise_dbhz(params, range_m, off_axis_rad, extra_loss_db)
    return link_state_at_rate(params, rb, cn0, window_n, p_ack)
