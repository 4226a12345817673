"""The World's second in one compiled call: the power-rate update and the attitude ticks after it.

Every ``steps.power_s`` the World (sim.world) evaluates, in this order: the Sun's direction in
body axes and the irradiance (eq:light-irradiance), the gravity-gradient torques of the Sun and
the small body over the design's mass cells (eq:gravity-net-torque-approx), the flat-plate SRP
force and torque (Montenbruck & Gill eq. 3.72-3.73), the solar arrays (eq:power-solar-lf or
the HF cells at MPPT), the bus and batteries over the step; then it runs the attitude ticks up
to its next event with the disturbance and thruster torques held. :func:`world_step_kernel`
does all of that in one call by calling the models' own kernels in the same order with the same
arguments, so its results are the same bits as the World's step-by-step path (which stays for
the cases this one leaves out; tests/test_world.py pins the two against each other).

It stops at the first stage a kernel refuses and says which (``STAGE_*``), leaving everything
after it undone, so that the World can finish the step on its checking path (which raises the
model's own error, or, for an array whose MPP did not converge, falls back to the slow solver).
"""

from __future__ import annotations

import inspect
import math

import numba
import numpy as np

from sim.models.attitude import gimbal_slew_kernel, propagate_kernel
from sim.models.constants import AU_M, C_M_S, SOLAR_IRRADIANCE_1AU_W_M2
from sim.models.gravity import gg_torque_kernel
from sim.models.power import bus_step_kernel, solar_arrays_kernel
from sim.models.quaternion import to_matrix_kernel
from sim.models.srp import nplate_kernel

STAGE_DONE = 0  # everything, the ticks included
STAGE_GEOMETRY = 1  # the Sun's distance is not finite and > 0, or a torque kernel refused
STAGE_ARRAYS = 2  # some array needs the checking path (outputs of the others are written)
STAGE_BUS = 3  # the bus or a battery was refused (``out`` holds the kernel's status and k)

#: Slots of ``out``.
OUT_IRRADIANCE, OUT_P_IN, OUT_P_LOADS, OUT_SHORTFALL, OUT_BUS_V = 0, 1, 2, 3, 4
OUT_BUS_STATUS, OUT_BUS_K, OUT_TICKS_DONE, OUT_WING = 5, 6, 7, 8
OUT_SIZE = 9


@numba.njit(cache=True)
def world_step_kernel(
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
):  # fmt: skip
    """One power step's update and ``n_ticks`` attitude ticks after it (see the module doc);
    then the wing gimbal's slew over the ticks from ``wing_angle`` towards ``wing_command``
    (sim.models.attitude.gimbal_slew_kernel), the new angle into ``out[OUT_WING]``.

    In place: the attitude, body rate and wheel speeds (``q``, ``w``, ``ws``, ``tau_out``, the
    history rows from ``h0`` if ``h0 >= 0``), the arrays' outputs, the batteries' state;
    into ``u_sun``, ``f_srp`` (inertial), ``t_srp`` and ``t_dist`` (body) and ``out``
    (``OUT_*``). The arguments are those of the models' kernels, grouped as the World holds
    them: the gravity-gradient cells (``cells_on`` False: no such torque), the plates, the
    arrays (sim.models.power.solar_arrays_kernel), the bus (bus_step_kernel), the ticks
    (sim.models.attitude.propagate_kernel; ``torque_thr`` the thrusters' torque). Returns a
    ``STAGE_*``.
    """
    R = to_matrix_kernel(q)
    # The Sun's direction in body axes and the irradiance (sim.electrical.sun_geometry).
    x, y, z = r_sc[0], r_sc[1], r_sc[2]
    d = math.sqrt(x * x + y * y + z * z)
    if not (math.isfinite(d) and d > 0.0):
        return STAGE_GEOMETRY
    ux, uy, uz = -x / d, -y / d, -z / d
    u_sun[0] = R[0, 0] * ux + R[1, 0] * uy + R[2, 0] * uz
    u_sun[1] = R[0, 1] * ux + R[1, 1] * uy + R[2, 1] * uz
    u_sun[2] = R[0, 2] * ux + R[1, 2] * uy + R[2, 2] * uz
    a = AU_M / d
    irradiance = SOLAR_IRRADIANCE_1AU_W_M2 * a * a  # sim.models.environment.solar_irradiance
    out[OUT_IRRADIANCE] = irradiance
    # Gravity-gradient torques, Sun then small body (sim.disturbances.Disturbances.update).
    tx = ty = tz = 0.0
    if cells_on:
        gg = np.empty(3)
        r_rel = np.empty(3)
        for b in range(2):
            if b == 0:
                gm = gm_sun
                r_rel[0], r_rel[1], r_rel[2] = r_sc[0], r_sc[1], r_sc[2]
            else:
                gm = gm_sb
                r_rel[0], r_rel[1], r_rel[2] = (
                    r_sc[0] - r_sb[0],
                    r_sc[1] - r_sb[1],
                    r_sc[2] - r_sb[2],
                )
            if gg_torque_kernel(r_rel, R, gm, positions, radii2, moments, moment_sum, 1.0, gg):
                return STAGE_GEOMETRY
            tx, ty, tz = tx + mass_scale * gg[0], ty + mass_scale * gg[1], tz + mass_scale * gg[2]
    pressure = irradiance / C_M_S  # sim.models.environment.srp_pressure_n_m2
    if nplate_kernel(
        r_sc, pressure, R, normals, centers, arms, k_light, k_specular, k_diffuse, f_srp, t_srp
    ):
        return STAGE_GEOMETRY
    t_dist[0], t_dist[1], t_dist[2] = tx + t_srp[0], ty + t_srp[1], tz + t_srp[2]
    # The arrays, then the bus and batteries (sim.electrical.PowerSystem.arrays and .step).
    if solar_arrays_kernel(
        hf, irradiance, wing_angle, age, u_sun, geom, apar, cells, thermal,
        p_arr, v_arr, i_arr, t_arr, cos_arr, st_arr,
    ):  # fmt: skip
        return STAGE_ARRAYS
    p_in, p_loads, shortfall, bus_v, status, k = bus_step_kernel(
        p_arr, converter_hf, cpar, ratings, loads_on, extra_load, dt_power, age, hf_batt, bpar,
        soc_tab, ocv_tab, capacity_scale, voltage_offset, throughput, soc, v1, current, voltage,
        capacity,
    )  # fmt: skip
    out[OUT_P_IN], out[OUT_P_LOADS] = p_in, p_loads
    out[OUT_SHORTFALL], out[OUT_BUS_V] = shortfall, bus_v
    out[OUT_BUS_STATUS], out[OUT_BUS_K] = status, k
    if status:
        return STAGE_BUS
    # The attitude ticks with the disturbance and thruster torques held (World._run_ticks).
    T = np.empty(3)
    for j in range(3):
        T[j] = t_dist[j] + torque_thr[j]
    out[OUT_TICKS_DONE] = propagate_kernel(
        n_ticks, dt, q, w, ws, cmd, limits, friction, alive, max_speed, T, J, K, axes, inertia,
        tau_out, q_hist, w_hist, h0,
    )  # fmt: skip
    # The wing gimbal over the ticks (World._after_ticks), from the angle the arrays saw.
    if wing_angle != wing_command:
        wing_angle = gimbal_slew_kernel(n_ticks, wing_angle, wing_command, wing_step)
    out[OUT_WING] = wing_angle
    return STAGE_DONE


_PARAMS = tuple(inspect.signature(world_step_kernel.py_func).parameters)
#: Slots of world_step_kernel's arguments (World.fused_args) that callers read or change.
(ARG_TICKS, ARG_WING, ARG_WING_COMMAND, ARG_R_SC, ARG_R_SB, ARG_AGE, ARG_EXTRA_LOAD,
 ARG_DT_POWER, ARG_CMD, ARG_H0, ARG_F_SRP, ARG_T_SRP, ARG_T_DIST, ARG_OUT) = (
    _PARAMS.index(n)
    for n in ("n_ticks", "wing_angle", "wing_command", "r_sc", "r_sb", "age", "extra_load",
              "dt_power", "cmd", "h0", "f_srp", "t_srp", "t_dist", "out")
)  # fmt: skip


__all__ = ["OUT_SIZE", "STAGE_ARRAYS", "STAGE_BUS", "STAGE_DONE", "STAGE_GEOMETRY",
           "world_step_kernel"]  # fmt: skip
