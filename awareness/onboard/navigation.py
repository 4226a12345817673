"""Trajectory correction manoeuvres (TCMs) by Lambert targeting (paper, sec:experiments).

"For Navigation, TCMs are computed using a Lambert orbital transfer maneuver (Lancaster 1969,
Izzo 2015)." Given the spacecraft's heliocentric state and the small body's ephemeris (both
from the onboard knowledge, never from truth), :func:`plan_tcm`:

1. chooses the burn epoch ``t_burn`` (the centre of the finite SEP burn) at least
   ``lead_time_s`` after ``t_s`` and late enough that the burn starts after that;
2. propagates the spacecraft to ``t_burn`` (two-body about the Sun,
   sim.models.environment.propagate_two_body: the model the Lambert solution uses);
3. aims at ``r_aim = r_sb(t_burn + tof) + standoff_i`` and solves Lambert's problem
   (sim.models.lambert.lambert, Izzo 2015, zero revolutions, prograde) from ``r_sc(t_burn)`` to
   ``r_aim`` in ``tof_s``;
4. ``dv = v1 - v_sc(t_burn)``; the SEP burn lasts ``m |dv| / F`` (constant thrust, mass loss
   neglected) or, if ``exhaust_speed_m_s`` is given, the rocket-equation duration
   ``m ve (1 - exp(-|dv|/ve)) / F`` (Tsiolkovsky), centred on ``t_burn`` (a finite burn
   centred on the impulse epoch leaves only second-order errors in the burn time; Robbins
   1966, "An analytical study of the impulsive approximation", AIAA J. 4(8));
5. schedules no TCM when ``|dv| < min_dv_m_s``.

Robustness: the Lambert solution is checked by propagating it (one two-body call); if the miss
exceeds 1 mm or the solver raises, the velocity is corrected by Newton shooting on the same
two-body model (3x3 Jacobian of the final position with respect to the initial velocity by
central differences). ``TcmPlan.solver`` says which. (Since sim.models.lambert evaluates the
time of flight without cancellation near lambda = 1, short approach transfers converge to the
rounding level; the check is kept as a safety net.)

Why heliocentric: on approach the relative motion is slow (0.5 m/s at 300 km) and the small body's
gravity negligible (Bennu, GM 4.9 m^3/s^2: 5e-11 m/s^2 at 300 km); the Sun's differential
gravity over 300 km is captured exactly by the heliocentric two-body arcs. The Lambert geometry
is near-degenerate (transfer angle of order 1e-6 rad) but Izzo's solver stays accurate to
millimetres there (tests/test_onboard_navigation.py pins it by propagation).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.models import portable
from sim.models.environment import propagate_two_body
from sim.models.lambert import lambert

#: Accepted miss of the targeting at the aim point [m]: 1 mm, ~30 times the rounding of a
#: heliocentric position (1.5e11 m * 2.2e-16 = 3e-5 m).
_MISS_TOL_M = 1e-3


def _v3(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3-vector, got {x!r}")
    return a


def _pos(name: str, x: float) -> float:
    v = float(x)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {x!r}")
    return v


@dataclass(frozen=True)
class TcmPlan:
    """A planned trajectory correction manoeuvre.

    ``scheduled``: False when ``|dv|`` is below the threshold (no burn; the other fields are
    still filled for monitoring). ``t_burn_s`` impulse epoch (burn centre); ``t_start_s`` /
    ``t_end_s`` the finite burn; ``burn_s`` its duration [s]; ``dv_i`` delta-v [m/s] inertial,
    ``dv_m_s`` its norm, ``direction_i`` unit thrust direction (zero vector if ``dv`` is
    exactly zero); ``t_arrive_s`` arrival epoch, ``r_aim_i`` aim point [m] (heliocentric);
    ``r_burn_i``, ``v_burn_i`` predicted pre-burn state, ``v_post_i`` post-burn velocity
    (Lambert ``v1``); ``throttle`` the SEP throttle assumed (1); ``solver``: "lambert",
    "lambert+shooting" (refined) or "shooting" (Lambert did not converge).
    """

    scheduled: bool
    t_burn_s: float
    t_start_s: float
    t_end_s: float
    burn_s: float
    dv_i: np.ndarray
    dv_m_s: float
    direction_i: np.ndarray
    t_arrive_s: float
    r_aim_i: np.ndarray
    r_burn_i: np.ndarray
    v_burn_i: np.ndarray
    v_post_i: np.ndarray
    throttle: float = 1.0
    solver: str = "lambert"


def burn_duration_s(
    dv_m_s: float, mass_kg: float, thrust_n: float, exhaust_speed_m_s: float | None = None
) -> float:
    """Burn time [s] for ``dv_m_s`` at constant thrust: ``m dv / F`` or the rocket equation."""
    dv = float(dv_m_s)
    if not math.isfinite(dv) or dv < 0.0:
        raise ValueError(f"dv_m_s must be finite and >= 0, got {dv_m_s!r}")
    m = _pos("mass_kg", mass_kg)
    f = _pos("thrust_n", thrust_n)
    if exhaust_speed_m_s is None:
        return m * dv / f
    ve = _pos("exhaust_speed_m_s", exhaust_speed_m_s)
    return m * ve * -math.expm1(-dv / ve) / f


def plan_tcm(
    t_s: float,
    r_sc_i: np.ndarray,
    v_sc_i: np.ndarray,
    r_sb_at: Callable[[float], np.ndarray],
    tof_s: float,
    gm_sun: float,
    standoff_i: np.ndarray | None = None,
    mass_kg: float = 178.0,
    max_thrust_n: float = 0.039,
    min_dv_m_s: float = 1e-3,
    lead_time_s: float = 0.0,
    exhaust_speed_m_s: float | None = None,
) -> TcmPlan:
    """Lambert TCM toward the small body (see the module docstring).

    ``t_s``: current time; ``r_sc_i``, ``v_sc_i``: spacecraft heliocentric state at ``t_s``
    [m, m/s]; ``r_sb_at(t)``: small-body heliocentric position at time ``t`` [m] (the onboard
    ephemeris); ``tof_s``: time of flight from the burn to arrival; ``gm_sun`` [m^3/s^2];
    ``standoff_i``: aim offset from the small body [m] (zero: its centre); ``mass_kg``: current
    mass; ``max_thrust_n``: SEP thrust (default 0.039 N, BHT-600 class); ``min_dv_m_s``:
    threshold below which no TCM is scheduled; ``lead_time_s``: earliest burn start after
    ``t_s``; ``exhaust_speed_m_s``: Isp g0 for the rocket-equation burn time (None: ``m dv/F``).
    """
    t = float(t_s)
    if not math.isfinite(t):
        raise ValueError(f"t_s must be finite, got {t_s!r}")
    r0 = _v3("r_sc_i", r_sc_i)
    v0 = _v3("v_sc_i", v_sc_i)
    tof = _pos("tof_s", tof_s)
    gm = _pos("gm_sun", gm_sun)
    off = np.zeros(3) if standoff_i is None else _v3("standoff_i", standoff_i)
    m = _pos("mass_kg", mass_kg)
    f = _pos("max_thrust_n", max_thrust_n)
    dv_min = float(min_dv_m_s)
    if not math.isfinite(dv_min) or dv_min < 0.0:
        raise ValueError(f"min_dv_m_s must be finite and >= 0, got {min_dv_m_s!r}")
    lead = float(lead_time_s)
    if not math.isfinite(lead) or lead < 0.0:
        raise ValueError(f"lead_time_s must be finite and >= 0, got {lead_time_s!r}")
    if not callable(r_sb_at):
        raise ValueError("r_sb_at must be a callable t_s -> small-body position [m]")

    # The burn centre must leave half the burn after the lead time; the burn length depends on
    # dv, which depends on the burn epoch: fixed-point passes (a contraction: dv changes
    # slowly with the burn epoch), to 1 ms.
    burn = 0.0
    for _ in range(20):
        t_burn = t + lead + 0.5 * burn
        r_b, v_b = propagate_two_body(r0, v0, t_burn - t, gm)
        t_arr = t_burn + tof
        r_aim = _v3("r_sb_at(t)", r_sb_at(t_arr)) + off
        v1, solver = _transfer_velocity(r_b, v_b, r_aim, tof, gm)
        dv = v1 - v_b
        dvn = portable.norm(dv)
        new_burn = burn_duration_s(dvn, m, f, exhaust_speed_m_s)
        converged = abs(new_burn - burn) <= 1e-3
        burn = new_burn
        if converged:
            break
    t_start = max(t + lead, t_burn - 0.5 * burn)
    direction = dv / dvn if dvn > 0.0 else np.zeros(3)
    return TcmPlan(
        scheduled=dvn >= dv_min and dvn > 0.0,
        t_burn_s=t_burn,
        t_start_s=t_start,
        t_end_s=t_start + burn,
        burn_s=burn,
        dv_i=dv,
        dv_m_s=dvn,
        direction_i=direction,
        t_arrive_s=t_arr,
        r_aim_i=r_aim,
        r_burn_i=r_b,
        v_burn_i=v_b,
        v_post_i=v1,
        solver=solver,
    )


def _transfer_velocity(
    r_b: np.ndarray, v_b: np.ndarray, r_aim: np.ndarray, tof: float, gm: float
) -> tuple[np.ndarray, str]:
    """Velocity at ``r_b`` reaching ``r_aim`` after ``tof`` on a two-body arc (Lambert, checked
    by propagation and refined by shooting if needed; module docstring)."""
    tol_m = _MISS_TOL_M
    try:
        v1, _ = lambert(r_b, r_aim, tof, gm)
        solver = "lambert"
    except RuntimeError:
        # Straight-line correction of the coast as a first guess.
        r_f, _ = propagate_two_body(r_b, v_b, tof, gm)
        v1, solver = v_b + (r_aim - r_f) / tof, "shooting"
    r_f, _ = propagate_two_body(r_b, v1, tof, gm)
    miss = r_f - r_aim
    if portable.norm(miss) <= tol_m:
        return v1, solver
    solver = "lambert+shooting" if solver == "lambert" else solver
    h = 1e-2  # [m/s]: displaces the end point by ~tof * h, far above its rounding (~1e-4 m)
    for _ in range(10):
        jac = np.empty((3, 3))
        for j in range(3):
            dv = np.zeros(3)
            dv[j] = h
            rp, _ = propagate_two_body(r_b, v1 + dv, tof, gm)
            rm, _ = propagate_two_body(r_b, v1 - dv, tof, gm)
            jac[:, j] = (rp - rm) / (2.0 * h)
        v1 = v1 - portable.solve3(jac, miss)
        r_f, _ = propagate_two_body(r_b, v1, tof, gm)
        miss = r_f - r_aim
        if portable.norm(miss) <= tol_m:
            return v1, solver
    raise RuntimeError(
        f"TCM targeting did not converge: miss {portable.norm(miss):.3g} m after "
        "Lambert and 10 shooting iterations"
    )


__all__ = ["TcmPlan", "burn_duration_s", "plan_tcm"]
