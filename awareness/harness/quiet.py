"""Quiet seconds on perfect knowledge: several of the loop's seconds in one compiled call.

On perfect knowledge most seconds of a run are alike: the World's second (the power step, ten
attitude ticks; World.fused_args and sim.models.world_step.world_step_kernel), the orbit's
Taylor step to its end (OrbitPropagator.sync), the 1 Hz sensor groups' truth held, then a
control-only step of the flight software on the truth (FlightSoftware.step_controls: the
control step's kernel, awareness.onboard.kernels.control_step_kernel) whose wheel torques and
wing angle the World takes for the next second (World.apply_controls). The Python around those
kernels costs several times their arithmetic. :func:`quiet_seconds_kernel` runs such seconds
back to back, calling the same kernels with the same arguments in the same order, so that the
record is the same bits (tests/test_quiet.py pins it against the second-by-second loop).

The runner (awareness.harness.runner.Run) asks for quiet seconds only where nothing else can
happen in them: no orbit or link step, no executive step, no record row, no fault, no sensor
due but the groups, no SEP burn or thruster firing, no TCM, no desaturation. The kernel stops
at the first second that is not quiet after all and says why (``STOP_*``): the wings turned
far enough for the SRP plates to be rebuilt (before the second), a stage of the World's second
refused (the World finishes that second on its own path), or a control step that would do
more than control (the flight software's full step takes it).

This module is the harness's: it reads the truth and runs the flight software's kernel on it,
as the perfect knowledge source does (awareness.harness.knowledge). The onboard code never
imports it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from awareness.onboard.kernels import control_step_kernel
from sim.models.orbit import taylor_kernel
from sim.models.world_step import OUT_TICKS_DONE, OUT_WING, STAGE_DONE, world_step_kernel

STOP_NONE = 0  # every second asked for was run
STOP_PLATES = 1  # before a second: the SRP plates are to be rebuilt (Python, then go on)
STOP_CONTROL = 2  # after a World second: its control step needs the full step
STOP_WORLD = 3  # a stage of a World second refused (its STAGE_*, or non-finite ticks: done)

#: The state arrays the kernel records each second, in this order (then SNAP_SCALARS): what
#: the sensor groups read of the truth at a second's end (see Run._quiet).
SNAP_ARRAYS = (
    "q_i_b",
    "omega_b",
    "wheel_speeds_rad_s",
    "array_power_w",
    "array_voltage_v",
    "array_current_a",
    "array_temperature_k",
    "battery_soc",
    "battery_polarization_v",
    "battery_current_a",
    "battery_voltage_v",
    "battery_capacity_wh",
    "u_sun_b",
)
#: What a quiet second changes but does not record: a sensor group reading one of them leaves
#: a run without quiet seconds (every other field of the truth stays put in a quiet second).
QUIET_UNRECORDED = frozenset(
    {
        "t_s",
        "wheel_torques_nm",
        "wing_angles_rad",
        "r_sc_sun_i",
        "v_sc_sun_i",
        "r_sb_sun_i",
        "v_sb_sun_i",
        "r_earth_sun_i",
        "v_earth_sun_i",
        "r_sc_sb_i",
        "v_sc_sb_i",
        "srp_force_i",
        "srp_torque_b",
        "disturbance_torque_b",
    }
)
#: The scalars of the World's second (world_step_kernel's ``out[0:5]``), as TruthState names them.
SNAP_SCALARS = (
    "irradiance_w_m2",
    "solar_power_w",
    "load_power_w",
    "power_shortfall_w",
    "bus_voltage_v",
)


@numba.njit(cache=True)
def _copy_into(row, j, a):
    for i in range(a.shape[0]):
        row[j + i] = a[i]
    return j + a.shape[0]


@numba.njit(cache=True)
def quiet_seconds_kernel(
    n_seconds, tick0, t0_s, age0, plates_angle, plates_tol, wings,
    n_ticks, dt, wing_angle, wing_command, wing_step, q, w, ws, r_sc, r_sb, mass_scale, gm_sun,
    gm_sb,
    cells_on, positions, radii2, moments, moment_sum,
    normals, centers, arms, k_light, k_specular, k_diffuse,
    hf, age, geom, apar, cells, thermal, p_arr, v_arr, i_arr, t_arr, cos_arr, st_arr,
    converter_hf, cpar, ratings, loads_on, extra_load, dt_power, hf_batt, bpar, soc_tab,
    ocv_tab, capacity_scale, voltage_offset, throughput, soc, v1, current, voltage, capacity,
    cmd, limits, friction, alive, max_speed, torque_thr, J, K, axes, inertia, tau_out,
    q_hist, w_hist, h0,
    u_sun, f_srp, t_srp, t_dist, out,
    t_valid, anchor_r, anchor_v, anchor_a, r_buf, v_buf, u_hist,
    slew, has_slew, q_target, cfg, geom_c, n_rotors, n_wings, ctl_out, downlink, transmit,
    half_beam,
    snap, t_rows, ctl_rows, result,
):  # fmt: skip
    """Up to ``n_seconds`` quiet seconds from tick ``tick0`` (see the module doc).

    World: world_step_kernel's arguments as World.fused_args gives them for the first second
    (``n_ticks`` ticks a second; ``wing_angle``, ``wing_command``, ``age``, ``h0`` and the
    positions are carried from second to second here; ``cmd`` is the kernel's own copy of the
    wheel torque command, which the control steps update), ``wings`` the state's wing angles
    (written each second), ``t0_s`` and ``age0`` the clock's and the power system's origins.
    Orbit: OrbitPropagator's anchor (``t_valid``, ``anchor_*``); ``r_buf``, ``v_buf`` (3, 3)
    take the positions and velocities at each second's end. ``u_hist``: the attitude
    history's Sun rows. Control: FlightSoftware.step_controls' kernel arguments, the mode
    (``downlink``), the transmitter's state and the antenna's half beam [rad].

    Per second ``s`` done: ``t_rows[s]`` its end time, ``snap[s]`` the SNAP_ARRAYS then
    SNAP_SCALARS there, ``ctl_rows[s]`` its control step's pointing and tracking errors [rad]
    and control torque (3) when applied. ``result`` (5,): the World seconds done, the control
    steps applied (one fewer on STOP_CONTROL), the STOP_*, the refused STAGE_* (STOP_WORLD: of
    the second after those done, partly done) and the last wing command. ``r_sc`` and ``r_sb``
    are read, not written.
    """
    for k in range(3):
        r_buf[0, k] = r_sc[k]
        r_buf[1, k] = r_sb[k]
    n_done = n_applied = 0
    stop = world_stage = STOP_NONE
    for s in range(n_seconds):
        if abs(wing_angle - plates_angle) > plates_tol:  # Disturbances.plates would rebuild
            stop = STOP_PLATES
            break
        tick = tick0 + s * n_ticks
        stage = world_step_kernel(
            n_ticks, dt, wing_angle, wing_command, wing_step, q, w, ws, r_buf[0], r_buf[1],
            mass_scale, gm_sun, gm_sb, cells_on, positions, radii2, moments, moment_sum,
            normals, centers, arms, k_light, k_specular, k_diffuse,
            hf, age0 + tick * dt, geom, apar, cells, thermal, p_arr, v_arr, i_arr, t_arr,
            cos_arr, st_arr, converter_hf, cpar, ratings, loads_on, extra_load, dt_power,
            hf_batt, bpar, soc_tab, ocv_tab, capacity_scale, voltage_offset, throughput, soc, v1,
            current, voltage, capacity, cmd, limits, friction, alive, max_speed, torque_thr, J,
            K, axes, inertia, tau_out, q_hist, w_hist, h0 + s * n_ticks,
            u_sun, f_srp, t_srp, t_dist, out,
        )  # fmt: skip
        if stage != STAGE_DONE or out[OUT_TICKS_DONE] < n_ticks:
            stop, world_stage = STOP_WORLD, stage
            break
        # What follows the ticks (World._after_ticks): the wings, the clock, the orbit's sync.
        wing_angle = out[OUT_WING]
        for k in range(wings.shape[0]):
            wings[k] = wing_angle
        t = t0_s + (tick + n_ticks) * dt
        taylor_kernel(t - t_valid, anchor_r, anchor_v, anchor_a, r_buf, v_buf)
        # The Sun rows of the history (Run._hold) and what the groups read (SNAP_*).
        for i in range(h0 + s * n_ticks, h0 + (s + 1) * n_ticks):
            u_hist[i, 0], u_hist[i, 1], u_hist[i, 2] = u_sun[0], u_sun[1], u_sun[2]
        row = snap[s]
        j = _copy_into(row, 0, q)
        j = _copy_into(row, j, w)
        j = _copy_into(row, j, ws)
        j = _copy_into(row, j, p_arr)
        j = _copy_into(row, j, v_arr)
        j = _copy_into(row, j, i_arr)
        j = _copy_into(row, j, t_arr)
        j = _copy_into(row, j, soc)
        j = _copy_into(row, j, v1)
        j = _copy_into(row, j, current)
        j = _copy_into(row, j, voltage)
        j = _copy_into(row, j, capacity)
        j = _copy_into(row, j, u_sun)
        for i in range(5):
            row[j + i] = out[i]
        t_rows[s] = t
        n_done = s + 1
        # The control step on the truth (FlightSoftware.step_controls), which gives way to the
        # full step for a desaturation, an undefined Sun or Earth, a transmitter to switch, or
        # a command the World would refuse (World.apply_controls raises on it there).
        active, wing_c, perr, terr, cos_beam = control_step_kernel(
            t, q, w, ws, r_buf[0], r_buf[2], slew, has_slew, q_target, False, cfg, geom_c,
            n_rotors, n_wings, ctl_out,
        )  # fmt: skip
        if active or not math.isfinite(wing_c):
            stop = STOP_CONTROL
            break
        if downlink:
            if math.isnan(cos_beam):
                stop = STOP_CONTROL
                break
            tx = math.acos(min(1.0, cos_beam)) < half_beam
        else:
            tx = False
        if tx != transmit:
            stop = STOP_CONTROL
            break
        finite = True
        for i in range(cmd.shape[0]):
            finite = finite and math.isfinite(ctl_out[6 + i])
        if not finite:
            stop = STOP_CONTROL
            break
        for i in range(cmd.shape[0]):
            cmd[i] = ctl_out[6 + i]
        wing_command = wing_c
        ctl_rows[s, 0], ctl_rows[s, 1] = perr, terr
        ctl_rows[s, 2], ctl_rows[s, 3], ctl_rows[s, 4] = ctl_out[0], ctl_out[1], ctl_out[2]
        n_applied = s + 1
    result[0], result[1], result[2], result[3] = n_done, n_applied, stop, world_stage
    result[4] = wing_command


def snap_layout(state) -> dict:
    """Where each of SNAP_ARRAYS and SNAP_SCALARS lies in a row of ``snap``: name -> (start,
    stop), and the row's length under ``""``."""
    out, j = {}, 0
    for name in SNAP_ARRAYS:
        n = np.size(getattr(state, name))
        out[name] = (j, j + n)
        j += n
    for name in SNAP_SCALARS:
        out[name] = (j, j + 1)
        j += 1
    out[""] = (0, j)
    return out


__all__ = [
    "QUIET_UNRECORDED",
    "SNAP_ARRAYS",
    "SNAP_SCALARS",
    "STOP_CONTROL",
    "STOP_NONE",
    "STOP_PLATES",
    "STOP_WORLD",
    "quiet_seconds_kernel",
    "snap_layout",
]
