"""The paper's three uncertainty chains, built from the toolkit's own models (issue 20, item 2).

Each builder returns a :class:`ChainCase`: a :class:`~awareness.uncertainty.propagate.Chain` of
stages that call the models of ``sim.models`` and ``awareness.onboard`` (no physics is written
here again), the input Gaussian, where every default came from, and the tail probability worth
asking. The defaults are the spacecraft's own: the default scenario (``sim/scenarios/default.toml``
through ``sim.scenario.default_scenario``), its design (``sim.scenario.design_of``) and its
initial truth state (``sim.world.World``) at the scenario's epoch.

(a) :func:`link_case`, paper Example ex:navigation-uncertainty and sec:comms-high-fidelity:
    attitude error ``phi_b`` (3, rad, body axes) -> off-boresight angle of the Earth (rad)
    -> pointing loss (dB, SMAD eq. 13-21, ``sim.models.comms.pointing_loss_db``) -> C/N0 (dB-Hz,
    eq:carrier-to-noise) -> raw rate and delivered Eb/N0 (eq:data-rate) -> Go-Back-N throughput
    (bit/s, eq:arq-data-rate, ``sim.models.comms.go_back_n_rate_bps``).
(b) :func:`tcm_case`, sec:navigation: orbit knowledge error at a TCM (6: position m, velocity
    m/s) -> state at the planned arrival relative to the aim point -> closest approach to the aim
    point in the B-plane (2, m) -> miss distance (m).
(c) :func:`recharge_case`, sec:power: array health (5 efficiency factors) and attitude error
    (3, rad) -> generation (W, eq:power-solar-lf) -> net power (W, eq:power-net-lf) -> time to
    recharge the battery between the executive's two SoC thresholds (s, eq:power-charge-lf).

The models of ``sim.models.comms`` and the two-body propagator are scalar by design (they run
about 1e6 times a simulated day, where numpy's call overhead on scalars costs 10-50x:
sim/models/comms.py); the stages loop over the rows where they must, and say so.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from functools import partial

import numpy as np
from scipy.spatial.transform import Rotation

from awareness.onboard.navigation import plan_tcm
from awareness.onboard.pointing import best_sun_direction_b, best_wing_angle_rad
from awareness.uncertainty.catalog import CHAIN_KEYS, RATE_MODES
from awareness.uncertainty.propagate import Chain, Model
from sim.models import comms as C
from sim.models import power as P
from sim.models.constants import AU_M, GM_SUN_M3_S2
from sim.models.environment import propagate_two_body
from sim.models.frames import unit

__all__ = [
    "CASES",
    "RATE_MODES",
    "ChainCase",
    "SpacecraftContext",
    "TailQuestion",
    "b_plane_rows",
    "build_case",
    "go_back_n_rows",
    "link_case",
    "miss_distance_rows",
    "off_axis_rad_rows",
    "pointing_loss_db_rows",
    "recharge_case",
    "spacecraft_context",
    "tcm_case",
]


# --------------------------------------------------------------------------------------------
# The spacecraft's own defaults
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SpacecraftContext:
    """The scenario, its design and its initial truth state at the epoch ``t0_s`` (TDB s since
    J2000): heliocentric J2000 positions [m] and velocities [m/s]."""

    scenario: object
    design: object
    t0_s: float
    r_sc_sun_i: np.ndarray
    v_sc_sun_i: np.ndarray
    r_sb_sun_i: np.ndarray
    v_sb_sun_i: np.ndarray
    r_earth_sun_i: np.ndarray


def spacecraft_context(scenario=None) -> SpacecraftContext:
    """:class:`SpacecraftContext` of ``scenario`` (None: the default scenario, built once)."""
    return _default_context() if scenario is None else _context(scenario)


@functools.cache
def _default_context() -> SpacecraftContext:
    from sim.scenario import default_scenario

    return _context(default_scenario())


def _context(scenario) -> SpacecraftContext:
    from sim.scenario import design_of
    from sim.world import World

    design = design_of(scenario)
    world = World(scenario, design=design)  # its initial state: what a run starts from
    st = world.state
    return SpacecraftContext(
        scenario,
        design,
        float(world.t0_s),
        st.r_sc_sun_i.copy(),
        st.v_sc_sun_i.copy(),
        st.r_sb_sun_i.copy(),
        st.v_sb_sun_i.copy(),
        st.r_earth_sun_i.copy(),
    )


@dataclass(frozen=True)
class TailQuestion:
    """The tail probability a chain is asked for: ``P(stage component > threshold)`` (or ``<``
    when ``above`` is False), ``text`` saying what it means."""

    stage: str
    component: int
    threshold: float
    above: bool
    text: str


@dataclass(frozen=True, eq=False)
class ChainCase:
    """A chain with its input Gaussian: ``key`` (CLI name), ``title``, ``chain``, ``mean`` and
    ``cov`` of the input (SI), ``sources`` (one line per default: its value and where it came
    from), ``tail`` (:class:`TailQuestion`), ``detail_stage``: the intermediate stage a figure
    shows beside the last (where the methods part ways), or None; ``summary``: the inputs in one
    line and ``note``: what to read in the figure (figure titles)."""

    key: str
    title: str
    chain: Chain
    mean: np.ndarray
    cov: np.ndarray
    sources: tuple[str, ...]
    tail: TailQuestion
    detail_stage: str | None = None
    summary: str = ""
    note: str = ""


def _attitude_sigma_rad(ctx: SpacecraftContext, given: float | None) -> tuple[float, str]:
    if given is not None:
        s = _positive("attitude_sigma_rad", given)
        return s, f"attitude error 1-sigma {math.degrees(s):.4g} deg per body axis (given)"
    s = math.radians(ctx.scenario.estimation.initial_attitude_sigma_deg)
    return s, (
        f"attitude error 1-sigma {math.degrees(s):.4g} deg per body axis: the scenario's "
        "[estimation] initial_attitude_sigma_deg (the ground's uplinked knowledge)"
    )


def _constant_jacobian(x: np.ndarray, value: float) -> np.ndarray:
    """The 1x1 Jacobian of a stage ``y = value * x + const``."""
    return np.array([[value]])


def _positive(name: str, x) -> float:
    v = float(x)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {x!r}")
    return v


# --------------------------------------------------------------------------------------------
# (a) attitude -> pointing loss -> C/N0 -> data rate -> Go-Back-N throughput
# --------------------------------------------------------------------------------------------


def off_axis_rad_rows(phi_b: np.ndarray, boresight_b: np.ndarray, target_b: np.ndarray):
    """Angle [rad] of the Earth direction ``target_b`` (estimated body axes) from the true
    boresight, for attitude errors ``phi_b`` (n, 3): ``q_true = q_est (x) exp(phi_b)``
    (sim.models.quaternion.error_rotvec), so the true boresight in the estimated axes is
    ``R(phi_b) boresight_b``. ``R`` is scipy's rotation of a rotation vector, the exponential map
    sim.models.quaternion.from_rotvec is pinned to (tests/test_quaternion.py), batched."""
    bb = Rotation.from_rotvec(phi_b).apply(boresight_b)
    cross = np.linalg.norm(np.cross(bb, target_b), axis=1)
    return np.arctan2(cross, bb @ target_b)[:, None]


def pointing_loss_db_rows(theta_rad: np.ndarray, pattern: C.AntennaPattern) -> np.ndarray:
    """sim.models.comms.pointing_loss_db of each row; a loop because the model is scalar by
    design (module docstring)."""
    return np.array([[C.pointing_loss_db(a, pattern)] for a in theta_rad[:, 0].tolist()])


def _pointing_loss_jacobian(theta_rad: np.ndarray, pattern: C.AntennaPattern) -> np.ndarray:
    """d(loss)/d(theta) of SMAD eq. 13-21, ``L = 12 (theta / theta_3dB)^2``: ``24 theta /
    theta_3dB^2`` below the sidelobe floor, 0 on it (where the model caps the loss)."""
    a = float(theta_rad[0])
    capped = C.pointing_loss_db(a, pattern) >= pattern.peak_gain_dbi - pattern.floor_gain_dbi
    return np.array([[0.0 if capped else 24.0 * a / pattern.half_power_beamwidth_rad**2]])


def _cn0_rows(loss_db: np.ndarray, boresight_cn0_dbhz: float) -> np.ndarray:
    """eq:carrier-to-noise with the pointing loss as one of its losses: every loss enters by
    subtraction, and ``boresight_cn0_dbhz`` (sim.models.comms.nominal_cn0_dbhz) is the budget
    with all the others."""
    return boresight_cn0_dbhz - loss_db


def _rate_rows(
    cn0_dbhz: np.ndarray, link: C.LinkParams, planned_rate_bps: float | None
) -> np.ndarray:
    """Raw rate [bit/s] and delivered Eb/N0 [dB] for each C/N0: the held ``planned_rate_bps``,
    or eq:data-rate at the realised C/N0 (sim.models.comms.data_rate_bps) when None; the
    delivered Eb/N0 = C/N0 - 10 log10(R_b) (sim.models.comms.eb_n0_db; at ``min_rate_bps`` for
    a closed link, as sim.models.comms.link_state_at_rate takes it). Scalar models: a loop."""
    out = np.empty((cn0_dbhz.shape[0], 2))
    for j, c in enumerate(cn0_dbhz[:, 0].tolist()):
        rb = C.data_rate_bps(link, c) if planned_rate_bps is None else planned_rate_bps
        out[j] = rb, C.eb_n0_db(c, rb if rb > 0.0 else link.min_rate_bps)
    return out


def _rate_jacobian(cn0_dbhz: np.ndarray, link: C.LinkParams, planned_rate_bps: float | None):
    """Jacobian of :func:`_rate_rows` in C/N0: a held rate does not move and the Eb/N0 moves
    one for one; eq:data-rate's rate moves as ``R_b ln(10) / 10`` per dB while it is neither
    capped nor closed (then the Eb/N0 stays), and not at all otherwise."""
    rb = float(_rate_rows(cn0_dbhz[None, :], link, planned_rate_bps)[0, 0])
    if planned_rate_bps is None and link.min_rate_bps <= rb < link.max_rate_bps:
        return np.array([[rb * math.log(10.0) / 10.0], [0.0]])
    return np.array([[0.0], [1.0]])


def go_back_n_rows(
    rate_eb_n0: np.ndarray, window_n: int, p_ack: float, code: C.FrameErrorCurve
) -> np.ndarray:
    """Go-Back-N throughput [bit/s], eq:arq-data-rate (sim.models.comms.go_back_n_rate_bps), for
    rows ``(R_b [bit/s], delivered Eb/N0 [dB])``. The model takes C/N0 and R_b and forms ``f(C/N0
    - R_b)``; ``C/N0 = Eb/N0 + 10 log10(R_b)`` hands it back the same argument. Scalar: a loop."""
    out = np.empty((rate_eb_n0.shape[0], 1))
    for j, (rb, eb) in enumerate(rate_eb_n0.tolist()):
        cn0 = eb + 10.0 * math.log10(rb) if rb > 0.0 else eb  # closed link: R_eff = 0 anyway
        out[j, 0] = C.go_back_n_rate_bps(rb, cn0, window_n, p_ack, code)
    return out


def _earth_direction_b(boresight_b: np.ndarray, offset_rad: float) -> np.ndarray:
    """The Earth direction in the estimated body axes, ``offset_rad`` from the boresight (turned
    about the body axis least along it, made perpendicular)."""
    helper = np.zeros(3)
    helper[int(np.argmin(np.abs(boresight_b)))] = 1.0
    axis = unit(np.cross(boresight_b, helper))
    return Rotation.from_rotvec(offset_rad * axis).apply(boresight_b)


def link_case(
    scenario=None,
    attitude_sigma_rad: float | None = None,
    offset_rad: float = 0.0,
    rate: str = "planned",
    window_n: int = C.GO_BACK_N_WINDOW,
    p_ack: float | None = None,
) -> ChainCase:
    """Chain (a): attitude error -> off-boresight angle -> pointing loss -> C/N0 -> rate and
    Eb/N0 -> Go-Back-N throughput, for the scenario's downlink at its epoch.

    ``attitude_sigma_rad``: 1-sigma per body axis (default the scenario's [estimation]
    initial_attitude_sigma_deg); ``offset_rad``: the Earth's angle from the *estimated*
    boresight (0: the downlink attitude, on target); ``rate``: one of :data:`RATE_MODES`;
    ``window_n`` frames and ``p_ack`` (default the truth link's, sim.telecom.ACK_CHANNEL_FER) of
    eq:arq-data-rate.
    """
    from sim.telecom import ACK_CHANNEL_FER

    if rate not in RATE_MODES:
        raise ValueError(f"rate must be one of {RATE_MODES}, got {rate!r}")
    offset = float(offset_rad)
    if not (math.isfinite(offset) and 0.0 <= offset < math.pi):
        raise ValueError(f"offset_rad must be in [0, pi), got {offset_rad!r}")
    ctx = spacecraft_context(scenario)
    d = ctx.design
    link, pattern = d.link, d.link.tx_antenna
    b = np.array(d.antenna.boresight_b, dtype=float)  # a writable copy (scipy needs one)
    t = _earth_direction_b(b, offset)
    range_m = float(np.linalg.norm(ctx.r_earth_sun_i - ctx.r_sc_sun_i))
    cn0_boresight = C.nominal_cn0_dbhz(link, range_m)
    planned = C.planned_rate_bps(link, cn0_boresight) if rate == "planned" else None
    p_ack = ACK_CHANNEL_FER if p_ack is None else float(p_ack)
    sigma, sigma_source = _attitude_sigma_rad(ctx, attitude_sigma_rad)
    nominal_r_eff = C.link_state(link, range_m, 0.0, window_n, p_ack).effective_rate_bps
    phi = ("phi_x", "phi_y", "phi_z")
    stages = [
        Model(
            "off_axis",
            partial(off_axis_rad_rows, boresight_b=b, target_b=t),
            phi,
            ("rad",) * 3,
            ("off_boresight_angle",),
            ("rad",),
            description="angle of the Earth from the true antenna boresight",
        ),
        Model(
            "pointing_loss",
            partial(pointing_loss_db_rows, pattern=pattern),
            ("off_boresight_angle",),
            ("rad",),
            ("pointing_loss",),
            ("dB",),
            jacobian=partial(_pointing_loss_jacobian, pattern=pattern),
            description="antenna pointing loss, 12 (theta/theta_3dB)^2 (SMAD eq. 13-21)",
        ),
        Model(
            "cn0",
            partial(_cn0_rows, boresight_cn0_dbhz=cn0_boresight),
            ("pointing_loss",),
            ("dB",),
            ("cn0",),
            ("dB-Hz",),
            jacobian=partial(_constant_jacobian, value=-1.0),
            description="received C/N0 (eq:carrier-to-noise)",
        ),
        Model(
            "data_rate",
            partial(_rate_rows, link=link, planned_rate_bps=planned),
            ("cn0",),
            ("dB-Hz",),
            ("rate", "eb_n0"),
            ("bit/s", "dB"),
            jacobian=partial(_rate_jacobian, link=link, planned_rate_bps=planned),
            description=(
                "raw rate held as planned on boresight, and delivered Eb/N0 (eq:data-rate)"
                if planned is not None
                else "raw rate of eq:data-rate at the realised C/N0, and delivered Eb/N0"
            ),
        ),
        Model(
            "throughput",
            partial(go_back_n_rows, window_n=window_n, p_ack=p_ack, code=link.code),
            ("rate", "eb_n0"),
            ("bit/s", "dB"),
            ("throughput",),
            ("bit/s",),
            description="Go-Back-N effective data rate (eq:arq-data-rate)",
        ),
    ]
    sources = (
        sigma_source,
        f"Earth {math.degrees(offset):.4g} deg from the estimated boresight "
        f"{b.tolist()} (body axes; [comms] antenna_boresight_b)",
        f"Earth range {range_m:.6g} m at the scenario epoch (initial truth state)",
        f"link as designed ([comms]): {pattern.peak_gain_dbi} dBi, 3 dB beamwidth "
        f"{math.degrees(pattern.half_power_beamwidth_rad):.4g} deg, C/N0 on boresight "
        f"{cn0_boresight:.4f} dB-Hz, required Eb/N0 {link.required_eb_n0_db:.3f} dB "
        f"({link.code.name} at FER {link.target_fer:g}), margin {link.margin_db} dB",
        (
            f"rate planned from the boresight C/N0 and held: {planned:.6g} bit/s"
            if planned is not None
            else "rate of eq:data-rate at each realised C/N0 (adaptive)"
        ),
        f"Go-Back-N window N = {window_n} frames (sim.models.comms.GO_BACK_N_WINDOW), ACK "
        f"channel FER {p_ack:g} (sim.telecom.ACK_CHANNEL_FER)",
    )
    return ChainCase(
        key="link",
        title="Attitude knowledge to downlink throughput",
        chain=Chain(stages, name="link"),
        mean=np.zeros(3),
        cov=sigma**2 * np.eye(3),
        sources=sources,
        tail=TailQuestion(
            "throughput",
            0,
            0.9 * nominal_r_eff,
            False,
            f"throughput below 90 % of its on-boresight value ({nominal_r_eff:.6g} bit/s)",
        ),
        detail_stage="pointing_loss",
        summary=(
            f"attitude error {math.degrees(sigma):.3g} deg (1-sigma per axis), Earth "
            f"{math.degrees(offset):.3g} deg from the estimated boresight at "
            f"{range_m / AU_M:.3f} au, rate "
            + (f"held at the planned {planned:.4g} bit/s" if planned else "of eq:data-rate")
        ),
        note=(
            f"Held at the planned rate, the link keeps its throughput while the pointing loss "
            f"stays below the {link.margin_db:g} dB margin (it only lowers the delivered Eb/N0) "
            "and loses nearly all of it beyond, down the code's frame-error waterfall."
            if planned
            else "The rate follows the realised C/N0 (eq:data-rate): the throughput falls with "
            "the pointing loss, never rises above its on-boresight value."
        ),
    )


# --------------------------------------------------------------------------------------------
# (b) orbit knowledge at a TCM -> miss at the aim point
# --------------------------------------------------------------------------------------------


def _arrival_rows(
    error: np.ndarray,
    r_burn_i: np.ndarray,
    v_post_i: np.ndarray,
    tof_s: float,
    r_aim_i: np.ndarray,
    v_sb_arrival_i: np.ndarray,
) -> np.ndarray:
    """State at the planned arrival relative to the aim point (position [m], velocity [m/s]) for
    knowledge errors ``error`` (n, 6) = estimate - truth at the burn: the burn was planned on the
    estimate, so the truth leaves the burn from ``(r_burn - e_r, v_post - e_v)``. Propagated
    two-body about the Sun (sim.models.environment.propagate_two_body, the model the onboard
    Lambert targeting uses, awareness.onboard.navigation); scalar: a loop."""
    out = np.empty((error.shape[0], 6))
    for j, e in enumerate(error):
        r, v = propagate_two_body(r_burn_i - e[:3], v_post_i - e[3:], tof_s, GM_SUN_M3_S2)
        out[j, :3], out[j, 3:] = r - r_aim_i, v - v_sb_arrival_i
    return out


def _b_plane_axes(v_rel_i: np.ndarray) -> np.ndarray:
    """Rows ``(T, R)`` of the B-plane of an approach along ``v_rel_i``: ``S = v / |v|``, ``T =
    S x z / |S x z|`` with ``z`` the inertial (J2000 equatorial) pole, ``R = S x T``."""
    s = unit(v_rel_i)
    t = unit(np.cross(s, np.array([0.0, 0.0, 1.0])))
    return np.vstack([t, np.cross(s, t)])


def b_plane_rows(rel_state: np.ndarray, axes_tr: np.ndarray) -> np.ndarray:
    """Closest approach to the aim point, ``(B.T, B.R)`` [m] (columns ``B_plane_T``,
    ``B_plane_R``), of the relative states (n, 6):
    the relative motion taken as straight over the encounter, ``B = r - (r.s) s`` with ``s`` the
    unit relative velocity of each row; ``axes_tr`` (2, 3) from the nominal approach."""
    r, v = rel_state[:, :3], rel_state[:, 3:]
    s = v / np.linalg.norm(v, axis=1)[:, None]
    b = r - np.sum(r * s, axis=1)[:, None] * s
    return b @ axes_tr.T


def miss_distance_rows(b_tr: np.ndarray) -> np.ndarray:
    """``|B|`` [m] of B-plane rows (n, 2)."""
    return np.linalg.norm(b_tr, axis=1)[:, None]


def tcm_case(
    scenario=None,
    position_sigma_m: float | None = None,
    velocity_sigma_m_s: float | None = None,
    tcm_index: int = 0,
) -> ChainCase:
    """Chain (b): orbit knowledge error at a TCM -> relative state at the planned arrival ->
    B-plane closest approach to the aim point -> miss distance.

    The TCM is the scenario's ``[onboard] tcm_times_h[tcm_index]``, planned as the flight
    software plans it (awareness.onboard.flight_software, ``FlightSoftware._plan``: Lambert
    targeting by awareness.onboard.navigation.plan_tcm to the aim point ``tcm_standoff_m`` from
    the small body along the current line of sight, arrival at ``tcm_arrival_h``, at least 6 h
    of flight) from the initial truth state coasted two-body to the TCM. The knowledge error at
    the burn is Gaussian with ``position_sigma_m`` and ``velocity_sigma_m_s`` per axis (default
    the scenario's [estimation] initial_position_sigma_m and initial_velocity_sigma_m_s);
    execution errors of the burn are not included.

    Miss: closest approach to the aim point along the straight relative motion through the
    state at the planned arrival epoch. Straight is exact to millimetres here: the small body's
    gravity (GM 4.9 m^3/s^2) is 5e-9 m/s^2 at 30 km and the Sun's differential gravity over a few
    km is 2e-10 m/s^2, over the hour or so the closest approach is early or late.
    """
    ctx = spacecraft_context(scenario)
    s, d = ctx.scenario, ctx.design
    ob, est = s.onboard, s.estimation
    if not 0 <= int(tcm_index) < len(ob.tcm_times_h):
        raise ValueError(f"tcm_index must be in [0, {len(ob.tcm_times_h)}), got {tcm_index!r}")
    sr = _positive(
        "position_sigma_m",
        est.initial_position_sigma_m if position_sigma_m is None else position_sigma_m,
    )
    sv = _positive(
        "velocity_sigma_m_s",
        est.initial_velocity_sigma_m_s if velocity_sigma_m_s is None else velocity_sigma_m_s,
    )
    t_tcm = ctx.t0_s + 3600.0 * float(ob.tcm_times_h[int(tcm_index)])
    r_sc, v_sc = propagate_two_body(ctx.r_sc_sun_i, ctx.v_sc_sun_i, t_tcm - ctx.t0_s, GM_SUN_M3_S2)

    def r_sb_at(t: float) -> np.ndarray:  # the onboard two-body ephemeris, as flight_software
        return propagate_two_body(ctx.r_sb_sun_i, ctx.v_sb_sun_i, t - ctx.t0_s, GM_SUN_M3_S2)[0]

    t_arrive = ctx.t0_s + 3600.0 * float(ob.tcm_arrival_h)
    plan = plan_tcm(
        t_tcm,
        r_sc,
        v_sc,
        r_sb_at,
        max(t_arrive - t_tcm, 6 * 3600.0),
        GM_SUN_M3_S2,
        standoff_i=ob.tcm_standoff_m * unit(r_sc - r_sb_at(t_tcm)),
        mass_kg=d.wet_mass_kg,
        max_thrust_n=d.sep.max_thrust_n,
        min_dv_m_s=0.0,
        exhaust_speed_m_s=d.sep.exhaust_speed_m_s,
    )
    tof = plan.t_arrive_s - plan.t_burn_s
    v_sb_arr = propagate_two_body(
        ctx.r_sb_sun_i, ctx.v_sb_sun_i, plan.t_arrive_s - ctx.t0_s, GM_SUN_M3_S2
    )[1]
    arrival = partial(
        _arrival_rows,
        r_burn_i=plan.r_burn_i,
        v_post_i=plan.v_post_i,
        tof_s=tof,
        r_aim_i=plan.r_aim_i,
        v_sb_arrival_i=v_sb_arr,
    )
    nominal_rel = arrival(np.zeros((1, 6)))[0]
    axes = _b_plane_axes(nominal_rel[3:])
    err = ("dr_x", "dr_y", "dr_z", "dv_x", "dv_y", "dv_z")
    rel = ("r_rel_x", "r_rel_y", "r_rel_z", "v_rel_x", "v_rel_y", "v_rel_z")
    units6 = ("m", "m", "m", "m/s", "m/s", "m/s")
    stages = [
        Model(
            "arrival",
            arrival,
            err,
            units6,
            rel,
            units6,
            description="state at the planned arrival relative to the aim point (two-body)",
        ),
        Model(
            "b_plane",
            partial(b_plane_rows, axes_tr=axes),
            rel,
            units6,
            ("B_plane_T", "B_plane_R"),
            ("m", "m"),
            description="closest approach to the aim point in the B-plane",
        ),
        Model(
            "miss",
            miss_distance_rows,
            ("B_plane_T", "B_plane_R"),
            ("m", "m"),
            ("miss_distance",),
            ("m",),
            description="miss distance at the aim point",
        ),
    ]
    hours = (plan.t_burn_s - ctx.t0_s) / 3600.0
    sources = (
        f"position error 1-sigma {sr:.6g} m per axis ([estimation] initial_position_sigma_m"
        f"{'' if position_sigma_m is None else ', overridden'})",
        f"velocity error 1-sigma {sv:.6g} m/s per axis ([estimation] "
        f"initial_velocity_sigma_m_s{'' if velocity_sigma_m_s is None else ', overridden'})",
        f"TCM {int(tcm_index) + 1} of [onboard] tcm_times_h, burn at {hours:.4g} h, |dv| "
        f"{plan.dv_m_s:.6g} m/s ({plan.solver}), arrival at {ob.tcm_arrival_h:g} h after a "
        f"{tof / 3600.0:.5g} h coast",
        f"aim point {ob.tcm_standoff_m:g} m from the small body ([onboard] tcm_standoff_m); "
        f"approach at {np.linalg.norm(nominal_rel[3:]):.4g} m/s relative",
        "heliocentric two-body (the onboard targeting's model); burn execution errors excluded",
    )
    return ChainCase(
        key="tcm",
        title=f"Orbit knowledge at TCM {int(tcm_index) + 1} to the miss at the aim point",
        chain=Chain(stages, name="tcm"),
        mean=np.zeros(6),
        cov=np.diag([sr**2] * 3 + [sv**2] * 3),
        sources=sources,
        tail=TailQuestion(
            "miss",
            0,
            float(ob.tcm_standoff_m),
            True,
            f"miss larger than the standoff distance itself ({ob.tcm_standoff_m:g} m)",
        ),
        detail_stage="b_plane",
        summary=(
            f"knowledge error at the burn {sr:.4g} m and {sv:.3g} m/s (1-sigma per axis), "
            f"{tof / 3600.0:.4g} h coast to the aim point {ob.tcm_standoff_m / 1e3:g} km from "
            f"{s.small_body.name}"
        ),
        note=(
            "The B-plane miss is linear in the knowledge error: all three agree (left). Its "
            "length is not: linearised about the nominal (zero miss) it has no gradient."
        ),
    )


# --------------------------------------------------------------------------------------------
# (c) array health and attitude -> generation -> time to recharge
# --------------------------------------------------------------------------------------------


def _generation_rows(
    x: np.ndarray,
    arrays: P.SolarArrays,
    u_sun_est_b: np.ndarray,
    normals_b: np.ndarray,
    irradiance_w_m2: float,
) -> np.ndarray:
    """Total LF array power [W] (eq:power-solar-lf, sim.models.power.array_power_lf_w) for rows
    ``(health_1..J, phi_x, phi_y, phi_z)``: each array's efficiency times its health, the Sun
    where the attitude error puts it in the true body axes, ``R(phi)^T u_sun_est_b`` (the inverse
    of :func:`off_axis_rad_rows`' map), the wings where they were commanded from the estimate
    (``normals_b``). The model takes one Sun direction at a time: a loop."""
    n_arr = len(arrays)
    u_true = Rotation.from_rotvec(x[:, n_arr:]).inv().apply(u_sun_est_b)
    out = np.empty((x.shape[0], 1))
    for j in range(x.shape[0]):
        eff = arrays.efficiency * x[j, :n_arr]
        out[j, 0] = P.array_power_lf_w(arrays, u_true[j], irradiance_w_m2, normals_b, eff).sum()
    return out


def _net_power_rows(p_solar_w: np.ndarray, loads_on: np.ndarray, ratings_w: np.ndarray):
    """eq:power-net-lf (sim.models.power.net_power_lf_w) of each row; scalar: a loop."""
    return np.array([[P.net_power_lf_w(p, loads_on, ratings_w)] for p in p_solar_w[:, 0]])


def _recharge_time_rows(
    p_net_w: np.ndarray,
    battery: P.BatteryParams,
    count: int,
    soc_from: float,
    soc_to: float,
) -> np.ndarray:
    """Time [s] to charge each of ``count`` equal packs from ``soc_from`` to ``soc_to`` with the
    net power shared equally: eq:power-charge-lf (sim.models.power.soc_step_lf) is linear in the
    energy, so its SoC gain over one second from empty is the rate for the whole way. A net
    power <= 0 never recharges (inf, refused by the chain as a non-finite output)."""
    out = np.empty((p_net_w.shape[0], 1))
    for j, p in enumerate(p_net_w[:, 0].tolist()):
        per_s = P.soc_step_lf(0.0, P.energy_wh(p / count, 1.0), battery)
        out[j, 0] = (soc_to - soc_from) / per_s if per_s > 0.0 else math.inf
    return out


def _recharge_time_jacobian(p_net_w: np.ndarray, **kw) -> np.ndarray:
    """``t = k / P`` for P > 0: ``dt/dP = -t / P``."""
    t = float(_recharge_time_rows(p_net_w[None, :], **kw)[0, 0])
    return np.array([[-t / float(p_net_w[0])]])


def _health_sigma_default() -> float:
    # The fusion graph's prior on each array's health (what the spacecraft knows before the
    # graph has learnt it). Imported here: the graph module imports gtsam (about 1 s).
    from awareness.onboard.fusion.graph import FusionConfig

    return float(FusionConfig().health_prior_sigma)


def recharge_case(
    scenario=None,
    attitude_sigma_rad: float | None = None,
    health_sigma: float | None = None,
    soc_from: float | None = None,
    soc_to: float | None = None,
) -> ChainCase:
    """Chain (c): array health and attitude error -> generation -> net power -> time to recharge.

    The spacecraft charges in its best-power attitude (awareness.onboard.pointing
    .best_sun_direction_b: the Sun direction in body axes maximising eq:power-solar-lf with the
    wings at their best angle, best_wing_angle_rad, commanded from the estimate), at the
    scenario's Sun distance at its epoch, with the instruments off ([onboard] instrument_loads;
    the other loads, the wheels' draw and no transmitter on), from [onboard] recharge_soc to
    recharge_done_soc (``soc_from``, ``soc_to`` override). Health: one efficiency factor per
    array, mean 1, 1-sigma ``health_sigma`` (default the fusion graph's prior,
    FusionConfig.health_prior_sigma); attitude: ``attitude_sigma_rad`` per axis (default the
    scenario's [estimation] initial_attitude_sigma_deg).
    """
    ctx = spacecraft_context(scenario)
    s, d = ctx.scenario, ctx.design
    arrays = d.arrays
    sun_m = float(np.linalg.norm(ctx.r_sc_sun_i))
    h_w_m2 = P.solar_irradiance_w_m2_at(sun_m)
    u_star, p_best = best_sun_direction_b(arrays, h_w_m2)
    u_star = np.array(u_star, dtype=float)  # writable (scipy needs one)
    wing = best_wing_angle_rad(arrays, u_star)
    normals = arrays.normals_at(wing)
    loads = s.spacecraft.loads
    off = set(s.onboard.instrument_loads)
    ratings = np.array([ld.power_w for ld in loads] + [d.wheels.count * d.wheels.power_w])
    on = np.array([ld.on and ld.name not in off for ld in loads] + [True])
    q0 = float(s.onboard.recharge_soc if soc_from is None else soc_from)
    q1 = float(s.onboard.recharge_done_soc if soc_to is None else soc_to)
    if not 0.0 <= q0 < q1 <= 1.0:
        raise ValueError(f"need 0 <= soc_from < soc_to <= 1, got {q0}, {q1}")
    sigma_att, att_source = _attitude_sigma_rad(ctx, attitude_sigma_rad)
    sh = _positive("health_sigma", health_sigma) if health_sigma is not None else None
    sh = sh if sh is not None else _health_sigma_default()
    n_arr = len(arrays)
    battery_kw = dict(battery=d.battery, count=d.battery_count, soc_from=q0, soc_to=q1)
    health = tuple(f"health_{name}" for name in arrays.names)
    stages = [
        Model(
            "generation",
            partial(
                _generation_rows,
                arrays=arrays,
                u_sun_est_b=u_star,
                normals_b=normals,
                irradiance_w_m2=h_w_m2,
            ),
            (*health, "phi_x", "phi_y", "phi_z"),
            ("1",) * n_arr + ("rad",) * 3,
            ("solar_power",),
            ("W",),
            description="solar array generation (eq:power-solar-lf)",
        ),
        Model(
            "net_power",
            partial(_net_power_rows, loads_on=on, ratings_w=ratings),
            ("solar_power",),
            ("W",),
            ("net_power",),
            ("W",),
            jacobian=partial(_constant_jacobian, value=1.0),
            description="net power to the batteries (eq:power-net-lf)",
        ),
        Model(
            "recharge_time",
            partial(_recharge_time_rows, **battery_kw),
            ("net_power",),
            ("W",),
            ("recharge_time",),
            ("s",),
            jacobian=partial(_recharge_time_jacobian, **battery_kw),
            description=f"time to recharge from SoC {q0:.0%} to {q1:.0%} (eq:power-charge-lf)",
        ),
    ]
    mean = np.concatenate([np.ones(n_arr), np.zeros(3)])
    cov = np.diag([sh**2] * n_arr + [sigma_att**2] * 3)
    nominal_t = float(Chain(stages)(mean[None, :])[0, 0])
    sources = (
        f"array health 1-sigma {sh:.4g} per array ("
        + ("given" if health_sigma is not None else "the fusion graph's prior, FusionConfig")
        + f"), mean 1; arrays {', '.join(arrays.names)}",
        att_source,
        f"best-power attitude: Sun at {np.round(u_star, 4).tolist()} in body axes, wings at "
        f"{math.degrees(wing):.4g} deg, {p_best:.5g} W at {sun_m:.6g} m from the Sun "
        f"({h_w_m2:.5g} W/m^2)",
        f"loads on while charging {float(ratings @ on):.4g} W (instruments off, wheels "
        f"{d.wheels.count} x {d.wheels.power_w:g} W)",
        f"{d.battery_count} x {d.battery.capacity_wh:g} Wh packs, charge efficiency "
        f"{d.battery.eta_charge}, SoC {q0:.0%} -> {q1:.0%} ([onboard] recharge_soc, "
        "recharge_done_soc)",
    )
    return ChainCase(
        key="recharge",
        title="Array health and attitude knowledge to the battery's recharge time",
        chain=Chain(stages, name="recharge"),
        mean=mean,
        cov=cov,
        sources=sources,
        tail=TailQuestion(
            "recharge_time",
            0,
            1.1 * nominal_t,
            True,
            f"recharge over 10 % longer than predicted at the mean ({nominal_t:.5g} s)",
        ),
        detail_stage="generation",
        summary=(
            f"array health {sh:.3g} (1-sigma per array), attitude error "
            f"{math.degrees(sigma_att):.3g} deg (1-sigma per axis), best-power attitude, SoC "
            f"{q0:.0%} to {q1:.0%}"
        ),
        note=(
            "The generation is linear in the health (left); the recharge time goes as 1 / net "
            "power: skewed to long times, which neither Gaussian has, the linearised one the "
            "shortest."
        ),
    )


#: The chains by their CLI name (the keys are :data:`awareness.uncertainty.catalog.CHAIN_KEYS`).
CASES = {"link": link_case, "tcm": tcm_case, "recharge": recharge_case}
if tuple(CASES) != CHAIN_KEYS:  # the catalog is what the command line offers
    raise ImportError(f"awareness.uncertainty.catalog.CHAIN_KEYS {CHAIN_KEYS} != {tuple(CASES)}")


def build_case(key: str, scenario=None, **settings) -> ChainCase:
    """The chain ``key`` of :data:`CASES` with its builder's keyword ``settings``."""
    if key not in CASES:
        raise ValueError(f"chain must be one of {sorted(CASES)}, got {key!r}")
    return CASES[key](scenario, **settings)
