"""The flight software: executive, guidance, control, momentum management and navigation,
turning one ``Knowledge`` (and, later, measurements) into actuator commands.

Each control step (``FswConfig.control_s``):

1. read the knowledge source (the only view of the world it has);
2. every ``executive_s``: the executive picks the mode (awareness.onboard.executive), and the
   mode sets the attitude target:

   * SCIENCE: camera boresight on the small body, the Sun kept on the body +y side (away from
     the star tracker on -y);
   * RECHARGE: the paper's charging attitude, balancing array power against the camera's
     pointing error (awareness.onboard.pointing.charging_attitude); instruments off;
   * TCM: plan by Lambert (awareness.onboard.navigation.plan_tcm), slew the SEP axis along the
     delta-v (rolled for array power), re-plan once aligned, burn for the planned time;
   * DOWNLINK: antenna boresight on Earth (rolled for array power); the transmitter is on
     while Earth is inside the antenna's half-power beam.

3. guidance: a rest-to-rest eigen-axis slew whenever the target moves by more than
   ``retarget_deg``, then hold;
4. control: the nonlinear tracking law (awareness.onboard.control);
5. allocation to the wheels, with thruster desaturation when a wheel passes 70 % of its
   maximum speed (awareness.onboard.allocation); wing gimbal at its best angle to the Sun.

Steps 3 to 5 (and the wing angle, the antenna's angle to Earth and the telemetry's error angles)
run in one compiled call per step, :func:`control_step_kernel`; ``FlightSoftware(...,
compiled=False)`` runs them through the models' public functions instead (same commands, to
rounding; the tests compare the two).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from awareness.onboard import guidance as G
from awareness.onboard.allocation import (
    Desaturation,
    ThrusterAllocator,
    WheelAllocator,
    allocate_actuators,
    wheel_torques_kernel,
)
from awareness.onboard.control import TrackingController
from awareness.onboard.estimation import link as L
from awareness.onboard.executive import Executive, ExecutiveConfig, Mode
from awareness.onboard.guidance import (
    SLEW_STATE_SIZE,
    EigenAxisSlew,
    align_attitude,
    slew_limits,
)
from awareness.onboard.knowledge import Knowledge
from awareness.onboard.navigation import TcmPlan, plan_tcm
from awareness.onboard.pointing import (
    best_wing_angle_rad,
    charging_attitude,
    target_pointing_attitude,
    wing_kernel_args,
)
from sim.models import attitude as A
from sim.models import comms as C
from sim.models import environment as E
from sim.models import quaternion as Q
from sim.models.constants import GM_SUN_M3_S2
from sim.models.design import SpacecraftDesign
from sim.models.frames import unit as _unit
from sim.models.interfaces import Command, Measurement


@dataclass(frozen=True, eq=False)
class FswConfig:
    """The spacecraft as designed (sim.models.design: mass properties, arrays, actuators,
    mountings) and the operators' parameters. No truth."""

    design: SpacecraftDesign
    instrument_loads: tuple[str, ...]
    executive: ExecutiveConfig
    t0_s: float
    control_s: float = 1.0
    executive_s: float = 10.0
    tcm_arrival_s: float = 4 * 86400.0
    tcm_standoff_m: float = 30e3
    tcm_min_dv_m_s: float = 1e-3
    charging_weight_w_per_rad: float = 100.0
    retarget_deg: float = 1.0
    aligned_deg: float = 1.0
    #: Hold the burn attitude this long before igniting, so that the wings (gimbal slew 1 deg/s)
    #: have turned to the Sun and the SEP draws from the arrays, not only from the batteries.
    burn_settle_s: float = 180.0
    #: A downlink's rate is the highest whose link margin holds with this probability, given the
    #: attitude estimate's covariance and the link's uncertain figures
    #: (awareness.onboard.estimation.link.plan_downlink_rate).
    downlink_margin_probability: float = 0.99


class FlightSoftware:
    """Onboard software of one run. ``step(t_s, measurements) -> list[Command]``.

    ``compiled``: the control step's arithmetic in one compiled call (control_step_kernel, the
    default); False runs it through the models' public functions (the unfused path the tests
    compare it with). Both give the same commands, to rounding.
    """

    def __init__(self, config: FswConfig, knowledge_source, *, compiled: bool = True) -> None:
        self.config = c = config
        d = c.design
        self.knowledge = knowledge_source
        self.period_s = c.control_s
        self.executive = Executive(c.executive, c.t0_s)
        self.controller = TrackingController(d.body.J_locked)
        w_inertia = float(d.wheels.inertia_kg_m2[0])
        self.wheels = WheelAllocator(
            d.wheels.axes_b, d.wheels.max_torque_nm, d.wheels.max_speed_rad_s, w_inertia
        )
        self.thrusters = ThrusterAllocator(
            d.thrusters.positions_b_m, d.thrusters.directions_b, d.thrusters.max_thrust_n
        )
        self.desat = Desaturation()
        self.max_rate, self.max_accel = slew_limits(
            d.body.inertia_b,
            d.wheels.axes_b,
            d.wheels.max_torque_nm,
            w_inertia * d.wheels.max_speed_rad_s,
        )
        self.half_beam_rad = 0.5 * C.beamwidth_from_gain_rad(d.antenna.gain_dbi)
        # Attitude aims: the camera, the antenna, the SEP axis and the star tracker as mounted.
        self._camera_b = d.camera_boresight_b
        self._antenna_b = d.antenna.boresight_b
        self._sep_axis_b = d.sep.axis_b
        self._star_tracker_b = d.star_tracker_boresight_b
        self._arrays = d.arrays
        self._k_exec = max(1, round(c.executive_s / c.control_s))
        self._n = 0
        self.mode = Mode.SCIENCE
        self.q_target = None
        self.slew: EigenAxisSlew | None = None
        self.desat_active = False
        self.tcm_plan: TcmPlan | None = None
        self.burn_end_s: float | None = None
        self.tcms: list[dict] = []
        self.dv_commanded_m_s = 0.0
        self.transmit = False
        self.instruments_on = True
        self._last = {"pointing_error_deg": 0.0, "tracking_error_deg": 0.0, "u_b": np.zeros(3)}
        self.measurements_seen = 0
        self._aligned_since: float | None = None
        self._last_commands: list[Command] = []
        self.last_knowledge: Knowledge | None = None
        self.link_plans: list[dict] = []  # each downlink's planned rate and margin probability
        self.compiled = bool(compiled)
        self._step_arrays = _ControlStepArrays(
            self.controller, self.wheels, self.desat, d.body, d.arrays, self._antenna_b
        )
        self._q_target_k = np.zeros(4)  # q_target as the kernel reads it (set with q_target)

    # --- the step ---------------------------------------------------------------------------

    def step(self, t_s: float, measurements: list[Measurement]) -> list[Command]:
        """One control step: knowledge from the source (fed the measurements that arrived and
        the last step's commands), then executive, mode actions, attitude control."""
        self.measurements_seen += len(measurements)
        k = self.knowledge.update(t_s, measurements, self._last_commands)
        self.last_knowledge = k
        cmds: list[Command] = []
        if self._n % self._k_exec == 0:
            cmds += self._executive_step(k)
        self._n += 1
        if self.compiled:
            self._control_step(k, cmds)
        else:
            cmds += self._mode_actions(k)
            cmds += self._attitude_control(k)
        self._last_commands = cmds
        return cmds

    def _executive_step(self, k: Knowledge) -> list[Command]:
        new = self.executive.update(k)
        cmds: list[Command] = []
        if new != self.mode:
            if self.mode == Mode.TCM:
                self._stop_burn(k.t_s, cmds)
            if new == Mode.TCM:
                self.tcm_plan = None  # (re)plan from the current state on entering TCM
            self.mode = new
        instruments = new != Mode.RECHARGE
        if instruments != self.instruments_on:
            self.instruments_on = instruments
            cmds.append(Command(k.t_s, "instruments", instruments))
            cmds += [Command(k.t_s, f"load:{n}", instruments) for n in self.config.instrument_loads]
        self._set_target(self._target(k), k)
        return cmds

    def _target(self, k: Knowledge) -> np.ndarray:
        c = self.config
        u_sun_i = _unit(-k.r_sc_sun_i)
        u_sb_i = _unit(k.r_sb_sun_i - k.r_sc_sun_i)
        if self.mode == Mode.SCIENCE:
            # Sun on +y, away from the star tracker on -y (secondary axis of the triad).
            return align_attitude(self._camera_b, u_sb_i, -self._star_tracker_b, u_sun_i)
        if self.mode == Mode.RECHARGE:
            irr = E.solar_irradiance_w_m2(float(np.linalg.norm(k.r_sc_sun_i)))
            return charging_attitude(
                self._arrays,
                self._camera_b,
                u_sb_i,
                u_sun_i,
                irr,
                weight_w_per_rad=c.charging_weight_w_per_rad,
            ).q_i_b
        if self.mode == Mode.DOWNLINK:
            u_e = _unit(k.r_earth_sun_i - k.r_sc_sun_i)
            return target_pointing_attitude(self._arrays, self._antenna_b, u_e, u_sun_i, 72)
        # TCM
        if self.tcm_plan is None:
            self.tcm_plan = self._plan(k)
        if not self.tcm_plan.scheduled:
            return self.q_target if self.q_target is not None else k.q_i_b
        return target_pointing_attitude(
            self._arrays, self._sep_axis_b, self.tcm_plan.direction_i, u_sun_i, 72
        )

    def _plan(self, k: Knowledge) -> TcmPlan:
        c = self.config
        r_sb0, v_sb0, t_k = k.r_sb_sun_i, k.v_sb_sun_i, k.t_s

        def r_sb_at(t: float) -> np.ndarray:  # onboard two-body ephemeris from the knowledge
            return (
                E.propagate_two_body(r_sb0, v_sb0, t - t_k, GM_SUN_M3_S2)[0] if t != t_k else r_sb0
            )

        t_arrive = c.t0_s + c.tcm_arrival_s
        tof = max(t_arrive - k.t_s, 6 * 3600.0)
        standoff = c.tcm_standoff_m * _unit(k.r_sc_sb_i)
        return plan_tcm(
            k.t_s,
            k.r_sc_sun_i,
            k.v_sc_sun_i,
            r_sb_at,
            tof,
            GM_SUN_M3_S2,
            standoff_i=standoff,
            mass_kg=k.mass_kg,
            max_thrust_n=c.design.sep.max_thrust_n,
            min_dv_m_s=c.tcm_min_dv_m_s,
            exhaust_speed_m_s=c.design.sep.exhaust_speed_m_s,
        )

    def _mode_actions(self, k: Knowledge) -> list[Command]:
        """The mode's actions of this step (the unfused path): TCM sequencing, the transmitter,
        the wings at their best angle to the Sun."""
        t = k.t_s
        cmds: list[Command] = []
        self._tcm_actions(k, cmds)
        transmit = False
        if self.mode == Mode.DOWNLINK:
            bore_i = Q.rotate(k.q_i_b, self._antenna_b)
            u_e = _unit(k.r_earth_sun_i - k.r_sc_sun_i)
            transmit = math.acos(min(1.0, float(bore_i @ u_e))) < self.half_beam_rad
        self._transmitter(k, transmit, cmds)
        u_sun_b = Q.rotate_inverse(k.q_i_b, _unit(-k.r_sc_sun_i))
        cmds.append(Command(t, "wings", best_wing_angle_rad(self._arrays, u_sun_b)))
        return cmds

    def _tcm_actions(self, k: Knowledge, cmds: list[Command]) -> None:
        """In TCM: drop a plan below the threshold, re-plan and ignite once aligned for
        ``burn_settle_s``, count the delta-v and stop at the burn's end."""
        if self.mode != Mode.TCM or self.tcm_plan is None:
            return
        c = self.config
        t = k.t_s
        if not self.tcm_plan.scheduled:
            self.tcms.append(_tcm_record(self.tcm_plan, t, flown=False))
            self.executive.complete(Mode.TCM, t, "delta-v below threshold")
            self.tcm_plan = None
        elif self.burn_end_s is None and self._aligned_for(k, c.burn_settle_s):
            # Re-plan at the actual burn start, from the aligned attitude.
            self.tcm_plan = self._plan(k)
            if self.tcm_plan.scheduled:
                self.burn_end_s = t + self.tcm_plan.burn_s
                self.tcms.append(_tcm_record(self.tcm_plan, t, flown=True))
                self._set_target(
                    target_pointing_attitude(
                        self._arrays,
                        self._sep_axis_b,
                        self.tcm_plan.direction_i,
                        _unit(-k.r_sc_sun_i),
                        72,
                    ),
                    k,
                )
                cmds.append(Command(t, "sep", {"throttle": 1.0, "gimbal_rad": (0.0, 0.0)}))
        elif self.burn_end_s is not None:
            self.dv_commanded_m_s += c.design.sep.max_thrust_n / k.mass_kg * c.control_s
            if t >= self.burn_end_s:
                self._stop_burn(t, cmds)
                self.executive.complete(Mode.TCM, t, "burn flown")
                self.tcm_plan = None

    def _transmitter(self, k: Knowledge, transmit: bool, cmds: list[Command]) -> None:
        """Switch the transmitter when ``transmit`` changes (a pass's rate planned first)."""
        if transmit != self.transmit:
            self.transmit = transmit
            if transmit:  # the pass's rate, planned from the link model (None: the link's own)
                cmds.append(Command(k.t_s, "link_rate", self._plan_link_rate(k)))
            cmds.append(Command(k.t_s, "transmitter", transmit))

    def _plan_link_rate(self, k: Knowledge) -> float | None:
        """The downlink rate [bit/s] for the pass starting now: the stochastic link model's
        C/N0 given the attitude covariance (unscented transform through the pointing loss) and
        the link's uncertain figures, and the highest rate whose margin holds with
        ``downlink_margin_probability`` (None when no rate closes: the link's own plan)."""
        d = self.config.design
        to_earth = k.r_earth_sun_i - k.r_sc_sun_i
        range_m = float(np.linalg.norm(to_earth))
        cov = k.P_attitude[:3, :3] if k.P_attitude is not None else 1e-12  # perfect: ~0 rad
        dist = L.cn0_distribution(
            d.link,
            range_m,
            cov,
            d.antenna.boresight_b,
            Q.rotate_inverse(k.q_i_b, to_earth / range_m),
            method="unscented",
        )
        plan = L.plan_downlink_rate(
            dist,
            d.link,
            frame_bits=C.CCSDS_FRAME_BITS,
            rtt_s=L.round_trip_light_time_s(range_m),
            window=C.GO_BACK_N_WINDOW,
            p_required=self.config.downlink_margin_probability,
        )
        self.link_plans.append({"t_s": k.t_s, "rate_bps": plan.rate_bps, "p_margin": plan.p_margin})
        return plan.rate_bps if plan.rate_bps > 0.0 else None

    def _stop_burn(self, t: float, cmds: list[Command]) -> None:
        if self.burn_end_s is not None:
            cmds.append(Command(t, "sep", {"throttle": 0.0}))
            self.burn_end_s = None

    def _aligned(self, k: Knowledge) -> bool:
        return (
            self.q_target is not None
            and (self.slew is None or self.slew.done(k.t_s))
            and Q.angle_between(k.q_i_b, self.q_target) < math.radians(self.config.aligned_deg)
        )

    def _aligned_for(self, k: Knowledge, hold_s: float) -> bool:
        """Aligned with the target continuously for ``hold_s`` seconds."""
        if not self._aligned(k):
            self._aligned_since = None
            return False
        if self._aligned_since is None:
            self._aligned_since = k.t_s
        return k.t_s - self._aligned_since >= hold_s

    # --- guidance and control ---------------------------------------------------------------

    def _set_target(self, q_target: np.ndarray, k: Knowledge) -> None:
        if (
            self.q_target is not None
            and self.slew is not None
            and (
                Q.angle_between(q_target, self.slew_target) < math.radians(self.config.retarget_deg)
            )
        ):
            self.q_target = q_target  # small drift of a held target: track it directly
            self._q_target_k = np.array(q_target, dtype=float)
            return
        q_from = self.slew.reference(k.t_s)[0] if self.slew is not None else k.q_i_b
        self.slew = EigenAxisSlew(q_from, q_target, k.t_s, self.max_rate, self.max_accel)
        self.slew_target = q_target
        self.q_target = q_target
        self._q_target_k = np.array(q_target, dtype=float)

    def _control_step(self, k: Knowledge, cmds: list[Command]) -> None:
        """The compiled path of one step after the executive: the mode's actions, guidance,
        control and allocation, appending the same commands as :meth:`_mode_actions` then
        :meth:`_attitude_control` (control_step_kernel does their arithmetic)."""
        t = k.t_s
        self._tcm_actions(k, cmds)
        if self.q_target is None:
            self._set_target(k.q_i_b, k)
        ka, slew = self._step_arrays, self.slew
        out = ka.out
        active, wing, perr, terr, cos_beam = control_step_kernel(
            t,
            k.q_i_b,
            k.omega_b,
            k.wheel_speeds_rad_s,
            k.r_sc_sun_i,
            k.r_earth_sun_i,
            ka.no_slew if slew is None else slew._state,
            slew is not None,
            self._q_target_k,
            self.desat_active,
            ka.cfg,
            ka.geom,
            ka.n_rotors,
            ka.n_wings,
            out,
        )
        if math.isnan(wing):  # the Sun's direction undefined: the public functions say why
            best_wing_angle_rad(self._arrays, Q.rotate_inverse(k.q_i_b, _unit(-k.r_sc_sun_i)))
        if self.mode == Mode.DOWNLINK:
            if math.isnan(cos_beam):
                _unit(k.r_earth_sun_i - k.r_sc_sun_i)  # raises, as the unfused path does
            self._transmitter(k, math.acos(min(1.0, cos_beam)) < self.half_beam_rad, cmds)
        else:
            self._transmitter(k, False, cmds)
        cmds.append(Command(t, "wings", wing))
        u = out[:3].copy()
        if active:  # thrusters dump momentum; the wheels take the rest of u (allocate_actuators)
            ta = self.thrusters.allocate(out[3:6].copy())
            forces = ta.forces_n
            tau = np.empty(self.wheels.n)
            wheels = self.wheels
            wheel_torques_kernel(wheels._pinv_k, wheels.max_torque_nm, u - ta.torque_b, tau)
        else:
            forces = np.zeros(self.thrusters.n)
            tau = out[6:].copy()
        self.desat_active = active
        self._last = {
            "pointing_error_deg": math.degrees(perr),
            "tracking_error_deg": math.degrees(terr),
            "u_b": u,
        }
        cmds.append(Command(t, "wheels", tau))
        cmds.append(Command(t, "thrusters", forces))

    def _attitude_control(self, k: Knowledge) -> list[Command]:
        t = k.t_s
        if self.q_target is None:
            self._set_target(k.q_i_b, k)
        if self.slew is not None and not self.slew.done(t):
            q_ref, w_ref, wdot_ref = self.slew.reference(t)
        else:
            q_ref, w_ref, wdot_ref = self.q_target, np.zeros(3), np.zeros(3)
        h_b = A.wheel_momentum_b(self.config.design.body, k.wheel_speeds_rad_s, omega_b=k.omega_b)
        u = self.controller.torque(k.q_i_b, k.omega_b, h_b, q_ref, w_ref, wdot_ref)
        act = allocate_actuators(
            u, k.wheel_speeds_rad_s, self.desat_active, self.wheels, self.thrusters, self.desat
        )
        self.desat_active = act.desat_active
        self._last = {
            "pointing_error_deg": math.degrees(Q.angle_between(k.q_i_b, self.q_target)),
            "tracking_error_deg": math.degrees(Q.angle_between(k.q_i_b, q_ref)),
            "u_b": u,
        }
        return [
            Command(t, "wheels", act.wheel_torques_nm),
            Command(t, "thrusters", act.thruster_forces_n),
        ]

    # --- what the harness records -----------------------------------------------------------

    def telemetry(self) -> dict:
        return {
            "mode": float(self.mode),
            "desat_active": float(self.desat_active),
            "burning": float(self.burn_end_s is not None),
            "transmit_cmd": float(self.transmit),
            "tcm_count": float(sum(1 for r in self.tcms if r["flown"])),
            "dv_commanded_m_s": self.dv_commanded_m_s,
            **self._last,
        }

    def mode_records(self) -> list[dict]:
        return [
            {
                "t_s": m.t_s,
                "elapsed_s": m.t_s - self.config.t0_s,
                "from": m.old.name,
                "to": m.new.name,
                "reason": m.reason,
            }
            for m in self.executive.mode_log
        ]

    def summary(self) -> dict:
        return {
            "knowledge_source": getattr(self.knowledge, "label", "unknown"),
            "mode_changes": len(self.executive.mode_log),
            "recharges": self.executive.recharges,
            "downlinks_completed": self.executive.downlinks,
            "tcms": self.tcms,
            "downlink_plans": self.link_plans,
            "dv_commanded_m_s": self.dv_commanded_m_s,
            "measurements_seen": self.measurements_seen,
        }


def _tcm_record(plan: TcmPlan, t_s: float, flown: bool) -> dict:
    return {
        "t_s": t_s,
        "flown": flown,
        "dv_m_s": plan.dv_m_s,
        "burn_s": plan.burn_s,
        "solver": plan.solver,
        "direction_i": [float(x) for x in plan.direction_i],
    }


# --- the compiled control step ------------------------------------------------------------
# At 1 Hz for simulated days the control step is the flight software's inner loop: through the
# models' public functions (each validating its inputs, numpy on 3-vectors at about 1 us a call)
# it cost some 150-250 us a step. control_step_kernel does the whole per-step arithmetic in one
# compiled call, on arrays prepared once at construction (_ControlStepArrays): guidance
# reference (EigenAxisSlew.reference, or the held target), rotor momentum
# (sim.models.attitude.wheel_momentum_b with omega_b), the tracking law
# (TrackingController.torque), the desaturation hysteresis and dumping torque and the wheel
# allocation (awareness.onboard.allocation), the wing angle (best_wing_angle_rad of the Sun in
# body axes), the antenna's angle to Earth, and the two error angles of the telemetry.
#
# The helpers below are copies of those models' kernels (awareness.onboard.guidance, .control,
# .allocation, .pointing; sim.models.quaternion in scalar form), not calls to them: numba caches
# a kernel by its own source file only, so a kernel calling another module's kernels would run
# stale code from its cache after that module changed. tests/test_fsw_kernels.py pins each copy
# and the whole step to the models' public functions (FlightSoftware(compiled=False) is the
# unfused path through them).

# Layout of _ControlStepArrays.cfg (float64): gains, limits, then per-rotor and per-wing data.
_C_LAMBDA, _C_J, _C_K, _C_TAU_MAX, _C_SPEED_MAX, _C_WHEEL_INERTIA = 0, 1, 10, 19, 20, 21
_C_DESAT, _C_WING_TOL, _C_ANTENNA, _C_ROTOR_INERTIA = 22, 29, 30, 33  # desat: Desaturation._params
# Layout of the EigenAxisSlew state (awareness.onboard.guidance.SLEW_*; copied, see above).
_S_T0, _S_ANGLE, _S_ACCEL, _S_T_ACC, _S_T_COAST, _S_PEAK = 0, 1, 2, 3, 4, 5
_S_DURATION, _S_END_TOL, _S_Q0, _S_AXIS, _S_Q_TARGET = 6, 7, 8, 12, 15


@numba.njit(cache=True)
def _qnormalize(x, y, z, w):
    """Q.normalize (copy of guidance._qnormalize): unit, w >= 0, tie-break at w == 0."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if w < 0.0:
        n = -n
    elif w == 0.0:
        first = x if x != 0.0 else (y if y != 0.0 else z)
        if first < 0.0:
            n = -n
    return x / n, y / n, z / n, w / n


@numba.njit(cache=True)
def _angle_between(px, py, pz, pw, qx, qy, qz, qw):
    """Q.angle_between [rad] (the properising sign of Q.normalize cannot change it)."""
    n = math.sqrt(px * px + py * py + pz * pz + pw * pw)
    px, py, pz, pw = -px / n, -py / n, -pz / n, pw / n  # conj(normalize(p))
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    dx = pw * qx + qw * px + py * qz - pz * qy
    dy = pw * qy + qw * py + pz * qx - px * qz
    dz = pw * qz + qw * pz + px * qy - py * qx
    dw = pw * qw - px * qx - py * qy - pz * qz
    return 2.0 * math.atan2(math.sqrt(dx * dx + dy * dy + dz * dz), abs(dw))


@numba.njit(cache=True)
def _slew_reference(s, t_s):
    """EigenAxisSlew.reference (copy of guidance.slew_profile_kernel and slew_reference_kernel):
    q_ref (4), omega_ref (3), omega_dot_ref (3) as one tuple."""
    t = t_s - s[_S_T0]
    a, ta, tc, wp, angle = s[_S_ACCEL], s[_S_T_ACC], s[_S_T_COAST], s[_S_PEAK], s[_S_ANGLE]
    if t <= 0.0 or angle == 0.0:
        theta, rate, accel = 0.0, 0.0, 0.0
    elif t < ta:
        theta, rate, accel = 0.5 * a * t * t, a * t, a
    elif t < ta + tc:
        theta, rate, accel = 0.5 * a * ta * ta + wp * (t - ta), wp, 0.0
    else:
        r = s[_S_DURATION] - t
        if r > s[_S_END_TOL]:
            theta, rate, accel = angle - 0.5 * a * r * r, a * r, -a
        else:
            theta, rate, accel = angle, 0.0, 0.0
    ex, ey, ez = s[_S_AXIS], s[_S_AXIS + 1], s[_S_AXIS + 2]
    if theta >= angle:
        qx, qy = s[_S_Q_TARGET], s[_S_Q_TARGET + 1]
        qz, qw = s[_S_Q_TARGET + 2], s[_S_Q_TARGET + 3]
    else:
        x, y, z = theta * ex, theta * ey, theta * ez
        ang = math.sqrt(x * x + y * y + z * z)
        if ang < 1e-8:
            bx, by, bz, bw = _qnormalize(0.5 * x, 0.5 * y, 0.5 * z, 1.0 - ang * ang / 8.0)
        else:
            sa = math.sin(0.5 * ang) / ang
            bx, by, bz, bw = sa * x, sa * y, sa * z, math.cos(0.5 * ang)
        px, py, pz, pw = s[_S_Q0], s[_S_Q0 + 1], s[_S_Q0 + 2], s[_S_Q0 + 3]
        qx, qy, qz, qw = _qnormalize(
            pw * bx + bw * px + py * bz - pz * by,
            pw * by + bw * py + pz * bx - px * bz,
            pw * bz + bw * pz + px * by - py * bx,
            pw * bw - px * bx - py * by - pz * bz,
        )
    return (
        qx, qy, qz, qw,
        rate * ex, rate * ey, rate * ez,
        accel * ex, accel * ey, accel * ez,
    )  # fmt: skip


@numba.njit(cache=True)
def _tracking_torque(q, w1, w2, w3, h1, h2, h3, a, b, c, d, r1, r2, r3, d1, d2, d3, cfg):
    """TrackingController.torque (copy of control.tracking_errors_kernel and
    tracking_torque_kernel) for the attitude ``q`` (4,), rate ``w``, rotor momentum ``h`` and the
    reference ``q_ref = (a, b, c, d)``, ``omega_ref = r``, ``omega_dot_ref = d``; J, K, lambda
    from ``cfg``. Returns u (3)."""
    x, y, z, w0 = q[0], q[1], q[2], q[3]
    pa, pb, pc, pd = -a, -b, -c, d
    ex = pd * x + w0 * pa + pb * z - pc * y
    ey = pd * y + w0 * pb + pc * x - pa * z
    ez = pd * z + w0 * pc + pa * y - pb * x
    es = pd * w0 - pa * x - pb * y - pc * z
    n = math.sqrt(ex * ex + ey * ey + ez * ez + es * es)
    if not n > 1e-12 or not math.isfinite(n):
        raise ValueError("q_i_b and q_ref_i_b must be unit quaternions")
    if es < 0.0:
        n = -n
    ex, ey, ez, es = ex / n, ey / n, ez / n, es / n
    sh = math.sqrt(ex * ex + ey * ey + ez * ez)
    k = 2.0 if sh < 1e-12 else 2.0 * math.atan2(sh, es) / sh
    e1, e2, e3 = k * ex, k * ey, k * ez
    ang = sh * k
    t1 = ey * r3 - ez * r2
    t2 = ez * r1 - ex * r3
    t3 = ex * r2 - ey * r1
    wd1 = r1 + 2.0 * ((ey * t3 - ez * t2) - es * t1)
    wd2 = r2 + 2.0 * ((ez * t1 - ex * t3) - es * t2)
    wd3 = r3 + 2.0 * ((ex * t2 - ey * t1) - es * t3)
    t1 = ey * d3 - ez * d2
    t2 = ez * d1 - ex * d3
    t3 = ex * d2 - ey * d1
    a1 = d1 + 2.0 * ((ey * t3 - ez * t2) - es * t1)
    a2 = d2 + 2.0 * ((ez * t1 - ex * t3) - es * t2)
    a3 = d3 + 2.0 * ((ex * t2 - ey * t1) - es * t3)
    we1, we2, we3 = w1 - wd1, w2 - wd2, w3 - wd3
    lam = cfg[_C_LAMBDA]
    if ang < 1e-4:
        cg = 1.0 / 12.0 + ang * ang / 720.0
    else:
        cg = 1.0 / (ang * ang) - (1.0 + math.cos(ang)) / (2.0 * ang * math.sin(ang))
    c1 = e2 * we3 - e3 * we2
    c2 = e3 * we1 - e1 * we3
    c3 = e1 * we2 - e2 * we1
    g1 = we1 + 0.5 * c1 + cg * (e2 * c3 - e3 * c2)
    g2 = we2 + 0.5 * c2 + cg * (e3 * c1 - e1 * c3)
    g3 = we3 + 0.5 * c3 + cg * (e1 * c2 - e2 * c1)
    s1, s2, s3 = we1 + lam * e1, we2 + lam * e2, we3 + lam * e3
    o1, o2, o3 = wd1 - lam * e1, wd2 - lam * e2, wd3 - lam * e3
    p1 = a1 + (wd2 * w3 - wd3 * w2) - lam * g1
    p2 = a2 + (wd3 * w1 - wd1 * w3) - lam * g2
    p3 = a3 + (wd1 * w2 - wd2 * w1) - lam * g3
    J = cfg[_C_J : _C_J + 9]
    K = cfg[_C_K : _C_K + 9]
    H1 = J[0] * w1 + J[1] * w2 + J[2] * w3 + h1
    H2 = J[3] * w1 + J[4] * w2 + J[5] * w3 + h2
    H3 = J[6] * w1 + J[7] * w2 + J[8] * w3 + h3
    return (
        J[0] * p1 + J[1] * p2 + J[2] * p3 - (H2 * o3 - H3 * o2)
        - (K[0] * s1 + K[1] * s2 + K[2] * s3),
        J[3] * p1 + J[4] * p2 + J[5] * p3 - (H3 * o1 - H1 * o3)
        - (K[3] * s1 + K[4] * s2 + K[5] * s3),
        J[6] * p1 + J[7] * p2 + J[8] * p3 - (H1 * o2 - H2 * o1)
        - (K[6] * s1 + K[7] * s2 + K[8] * s3),
    )  # fmt: skip


# One explicit signature, compiled (or loaded from the cache) at import: read-only, any-layout
# arrays for every input, so that whatever arrays a knowledge source hands over (the estimators'
# are partly read-only) convert to it instead of compiling another specialisation of the largest
# kernel; ``out`` is written.
_RO1 = numba.types.Array(numba.types.float64, 1, "A", readonly=True)
_RO2 = numba.types.Array(numba.types.float64, 2, "A", readonly=True)
_B, _F8, _I8 = numba.types.boolean, numba.types.float64, numba.types.int64
_CONTROL_STEP_SIG = numba.types.Tuple((_B, _F8, _F8, _F8, _F8))(
    _F8, _RO1, _RO1, _RO1, _RO1, _RO1, _RO1, _B, _RO1, _B, _RO1, _RO2, _I8, _I8,
    numba.types.Array(numba.types.float64, 1, "C"),
)  # fmt: skip


@numba.njit(_CONTROL_STEP_SIG, cache=True)
def control_step_kernel(
    t_s,
    q,
    w,
    speeds,
    r_sc_sun_i,
    r_earth_sun_i,
    slew,
    has_slew,
    q_target,
    desat_active,
    cfg,
    geom,
    n_rotors,
    n_wings,
    out,
):
    """One control step's arithmetic (see the section comment); unchecked.

    Knowledge: ``t_s`` [s], ``q`` (4,) ``q_i_b`` scalar last, ``w`` (3,) body rate [rad/s],
    ``speeds`` (n,) wheel speeds relative to the body [rad/s], ``r_sc_sun_i`` and
    ``r_earth_sun_i`` (3,) [m] (inertial). Guidance: ``slew`` the EigenAxisSlew state (used
    while ``has_slew`` and the slew has not ended), else the held ``q_target`` (4,).
    ``desat_active``: the hysteresis state. ``cfg``, ``geom``, ``n_rotors``, ``n_wings``: the
    _ControlStepArrays.

    Writes ``out`` (6 + n): the control torque ``u_b`` [N m, body], the desaturation torque
    request [N m, body] (when the desaturation is active) and the wheel motor torques [N m]
    (when it is not: with the thrusters firing the wheels take ``u_b`` minus what the
    thrusters achieve, allocated by the caller). Returns ``(desat_active, wing_angle_rad,
    pointing_error_rad, tracking_error_rad, cos_antenna_earth)``; the wing angle and the
    cosine are NaN when the Sun or Earth direction is undefined (zero vector).
    """
    n = speeds.shape[0]
    # 1. Guidance: the slew's reference while it lasts, else the held target at rest.
    if has_slew and not slew[_S_DURATION] - (t_s - slew[_S_T0]) <= slew[_S_END_TOL]:
        ref = _slew_reference(slew, t_s)
    else:
        ref = (
            q_target[0], q_target[1], q_target[2], q_target[3],
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        )  # fmt: skip
    # 2. Rotor momentum with inertial axial rates (wheel_momentum_b with omega_b): the body's
    # rotors (wheels, then locked wings at zero relative speed), h = sum I_r a_r (a_r . w + s_r).
    w1, w2, w3 = w[0], w[1], w[2]
    h1 = h2 = h3 = 0.0
    r0 = 2 * n
    for r in range(n_rotors):
        a0, a1, a2 = geom[r0 + r, 0], geom[r0 + r, 1], geom[r0 + r, 2]
        sr = (speeds[r] if r < n else 0.0) + (a0 * w1 + a1 * w2 + a2 * w3)
        ir = cfg[_C_ROTOR_INERTIA + r]
        h1 += a0 * ir * sr
        h2 += a1 * ir * sr
        h3 += a2 * ir * sr
    # 3. Tracking law.
    u1, u2, u3 = _tracking_torque(
        q, w1, w2, w3, h1, h2, h3, ref[0], ref[1], ref[2], ref[3],
        ref[4], ref[5], ref[6], ref[7], ref[8], ref[9], cfg,
    )  # fmt: skip
    out[0], out[1], out[2] = u1, u2, u3
    # 4. Desaturation hysteresis (allocation.desat_update_kernel) and dumping torque
    # (desat_torque_kernel); wheel allocation (wheel_torques_kernel) when the thrusters are off.
    I_w, lim = cfg[_C_WHEEL_INERTIA], cfg[_C_SPEED_MAX]
    start, stop = cfg[_C_DESAT], cfg[_C_DESAT + 1]
    gain, t_max = cfg[_C_DESAT + 2], cfg[_C_DESAT + 3]
    ht1, ht2, ht3 = cfg[_C_DESAT + 4], cfg[_C_DESAT + 5], cfg[_C_DESAT + 6]
    m1 = m2 = m3 = 0.0  # A w
    for i in range(n):
        m1 += geom[n + i, 0] * speeds[i]
        m2 += geom[n + i, 1] * speeds[i]
        m3 += geom[n + i, 2] * speeds[i]
    if not desat_active:
        peak = 0.0
        for i in range(n):
            peak = max(peak, abs(speeds[i]))
        active = peak > start * lim
    else:
        e1, e2, e3 = I_w * m1 - ht1, I_w * m2 - ht2, I_w * m3 - ht3
        peak = 0.0
        for i in range(n):
            peak = max(peak, abs((geom[i, 0] * e1 + geom[i, 1] * e2 + geom[i, 2] * e3) / I_w))
        active = not peak < stop * lim
    if active:
        T1, T2, T3 = -gain * (I_w * m1 - ht1), -gain * (I_w * m2 - ht2), -gain * (I_w * m3 - ht3)
        tn = math.sqrt(T1 * T1 + T2 * T2 + T3 * T3)
        if tn > t_max:
            c = t_max / tn
            T1, T2, T3 = T1 * c, T2 * c, T3 * c
        out[3], out[4], out[5] = T1, T2, T3
    else:
        out[3] = out[4] = out[5] = 0.0
        peak = 0.0
        for i in range(n):
            tau = -(geom[i, 0] * u1 + geom[i, 1] * u2 + geom[i, 2] * u3)
            out[6 + i] = tau
            peak = max(peak, abs(tau))
        if peak > cfg[_C_TAU_MAX]:
            scale = cfg[_C_TAU_MAX] / peak
            for i in range(n):
                out[6 + i] = out[6 + i] * scale
    # 5. The Sun in body axes, R_i_b^T unit(-r_sc_sun_i), and the wings' best angle.
    x, y, z, qw = q[0], q[1], q[2], q[3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = qw * x, qw * y, qw * z
    R00, R01, R02 = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
    R10, R11, R12 = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
    R20, R21, R22 = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
    rn = math.sqrt(r_sc_sun_i[0] ** 2 + r_sc_sun_i[1] ** 2 + r_sc_sun_i[2] ** 2)
    v0, v1, v2 = -r_sc_sun_i[0] / rn, -r_sc_sun_i[1] / rn, -r_sc_sun_i[2] / rn
    b0 = R00 * v0 + R10 * v1 + R20 * v2
    b1 = R01 * v0 + R11 * v1 + R21 * v2
    b2 = R02 * v0 + R12 * v1 + R22 * v2
    bn = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    wing = math.nan
    if bn > 0.0 and math.isfinite(bn):  # best_wing_angle_kernel
        b0, b1, b2 = b0 / bn, b1 / bn, b2 / bn
        wa = wb = 0.0
        ga, gb, jw = 2 * n + n_rotors, 2 * n + n_rotors + n_wings, _C_ROTOR_INERTIA + n_rotors
        for j in range(n_wings):
            wj = cfg[jw + j]
            wa += wj * (geom[ga + j, 0] * b0 + geom[ga + j, 1] * b1 + geom[ga + j, 2] * b2)
            wb += wj * (geom[gb + j, 0] * b0 + geom[gb + j, 1] * b1 + geom[gb + j, 2] * b2)
        wing = 0.0 if math.hypot(wa, wb) <= cfg[_C_WING_TOL] else math.atan2(wb, wa)
    # 6. The antenna boresight's cosine to Earth (R_i_b antenna_b . unit(r_earth - r_sc)).
    ab0, ab1, ab2 = cfg[_C_ANTENNA], cfg[_C_ANTENNA + 1], cfg[_C_ANTENNA + 2]
    e0 = r_earth_sun_i[0] - r_sc_sun_i[0]
    e1 = r_earth_sun_i[1] - r_sc_sun_i[1]
    e2 = r_earth_sun_i[2] - r_sc_sun_i[2]
    en = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    cos_beam = math.nan
    if en > 0.0 and math.isfinite(en):
        cos_beam = (
            (R00 * ab0 + R01 * ab1 + R02 * ab2) * (e0 / en)
            + (R10 * ab0 + R11 * ab1 + R12 * ab2) * (e1 / en)
            + (R20 * ab0 + R21 * ab1 + R22 * ab2) * (e2 / en)
        )
    # 7. Telemetry: the angles to the mode's target and to the guidance reference.
    perr = _angle_between(x, y, z, qw, q_target[0], q_target[1], q_target[2], q_target[3])
    terr = _angle_between(x, y, z, qw, ref[0], ref[1], ref[2], ref[3])
    return active, wing, perr, terr, cos_beam


class _ControlStepArrays:
    """The constant arrays of :func:`control_step_kernel`, made once from the design (writable
    float64, so that the kernel has one signature; see awareness.onboard.control).

    ``cfg`` (_C_* layout): lambda, J, K (row-major) of the controller; the wheels' torque and
    speed limits and axial inertia; the Desaturation's parameters; the wings' degeneracy
    threshold; the antenna boresight (body); the axial inertias of the body's rotors; the
    weights of the wings. ``geom`` (rows of 3): the wheels' A^+ (n rows), their axes (n), the
    rotor axes (n_rotors), the wings' Rodrigues parts A and B (n_wings each).
    """

    def __init__(
        self,
        controller: TrackingController,
        wheels: WheelAllocator,
        desat: Desaturation,
        body,
        arrays,
        antenna_b: np.ndarray,
    ) -> None:
        # The rotor set wheel_momentum_b uses with omega_b and the wheel speeds alone: the free
        # set (wheels, then wings) when the body has wings, so that h pairs with J_cm.
        rotors = body._free if body.n_wings else body._locked
        A_w, B_w, w_w, tol = wing_kernel_args(arrays)
        self.n_rotors = len(rotors.inertia)
        self.n_wings = len(w_w)
        self.cfg = np.concatenate(
            [
                [controller.lambda_per_s],
                np.asarray(controller.J_b, dtype=float).reshape(-1),
                np.asarray(controller.K_nms, dtype=float).reshape(-1),
                [wheels.max_torque_nm, wheels.max_speed_rad_s, wheels.wheel_inertia_kg_m2],
                desat._params,
                [tol],
                np.asarray(antenna_b, dtype=float).reshape(3),
                rotors.inertia,
                w_w,
            ]
        ).astype(float)
        self.geom = np.ascontiguousarray(
            np.vstack([wheels.A_pinv, wheels.axes_b, rotors.axes.reshape(-1, 3), A_w, B_w]),
            dtype=float,
        )
        self.out = np.empty(6 + wheels.n)
        self.no_slew = np.zeros(SLEW_STATE_SIZE)  # the slew argument when there is none


# The kernel reads the slew state with its own copy of the layout (a global's value is compiled
# into the cached kernel): refuse to run if guidance's layout has moved.
if (_S_T0, _S_ANGLE, _S_ACCEL, _S_T_ACC, _S_T_COAST, _S_PEAK, _S_DURATION, _S_END_TOL) != (
    G.SLEW_T0,
    G.SLEW_ANGLE,
    G.SLEW_ACCEL,
    G.SLEW_T_ACC,
    G.SLEW_T_COAST,
    G.SLEW_PEAK,
    G.SLEW_DURATION,
    G.SLEW_END_TOL,
) or (_S_Q0, _S_AXIS, _S_Q_TARGET) != (G.SLEW_Q0, G.SLEW_AXIS, G.SLEW_Q_TARGET):
    raise ImportError("flight_software: the slew state layout differs from onboard.guidance")
