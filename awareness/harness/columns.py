"""The record's columns: what a run keeps of the truth and of the commands, with units.

This list is the record's schema (README.md shows it as a table, generated from here by
``awareness schema``).
"""

from __future__ import annotations

import math

import numpy as np

from awareness.harness.recorder import QUAT, XYZ, Column
from sim.models import portable


def _cn0(w) -> float:
    v = w.state.link_cn0_dbhz
    return v if math.isfinite(v) else math.nan  # NaN: no carrier (transmitter off)


def _gyro_bias(w) -> np.ndarray:
    return w.components["gyro"].bias_rad_s


def truth_columns(world) -> list[Column]:
    """Columns of a world's truth and commands (widths from the world's configuration)."""
    n_w = len(world.wheels.components)
    arrays = tuple(world.power.arrays_lf.names)
    n_b = len(world.power.battery_components)
    batt = tuple(str(k + 1) for k in range(n_b))
    wheels = tuple(str(k + 1) for k in range(n_w))
    S = lambda name: lambda w: getattr(w.state, name)  # noqa: E731
    return [
        Column("t_s", "s TDB since J2000", S("t_s")),
        Column("elapsed_s", "s", lambda w: w.elapsed_s, doc="time since the start of the run"),
        Column("r_sc_sun_i", "m", S("r_sc_sun_i"), 3, XYZ, "spacecraft from Sun, J2000"),
        Column("v_sc_sun_i", "m/s", S("v_sc_sun_i"), 3, XYZ),
        Column("r_sc_sb_i", "m", lambda w: w.state.r_sc_sb_i, 3, XYZ, "spacecraft from small body"),
        Column("v_sc_sb_i", "m/s", lambda w: w.state.v_sc_sb_i, 3, XYZ),
        Column("range_sb_m", "m", lambda w: portable.norm(w.state.r_sc_sb_i)),
        Column(
            "center_is_small_body",
            "bool",
            lambda w: float(w.state.integration_center == "small_body"),
            doc="integration centre: false Sun, true small body (sphere of influence)",
            dtype="bool",
        ),
        Column("mass_kg", "kg", S("mass_kg")),
        Column("sep_propellant_kg", "kg", S("sep_propellant_kg")),
        Column("q_i_b", "-", S("q_i_b"), 4, QUAT, "attitude, scalar-last, body to inertial"),
        Column("omega_b", "rad/s", S("omega_b"), 3, XYZ, "body rate w.r.t. inertial"),
        *(
            [Column("gyro_bias_b", "rad/s", _gyro_bias, 3, XYZ, "the gyro's true bias")]
            if "gyro" in world.components
            else []
        ),
        Column("wheel_speed", "rad/s", S("wheel_speeds_rad_s"), n_w, wheels, "relative to body"),
        Column("wheel_torque", "N m", S("wheel_torques_nm"), n_w, wheels, "on the wheel"),
        Column("wing_angle", "rad", lambda w: w.state.wing_angles_rad[0]),
        Column(
            "disturbance_torque_b",
            "N m",
            S("disturbance_torque_b"),
            3,
            XYZ,
            "environment: gravity gradient + SRP",
        ),
        Column("srp_torque_b", "N m", S("srp_torque_b"), 3, XYZ, "its SRP part"),
        Column("thruster_torque_b", "N m", S("thruster_torque_b"), 3, XYZ),
        Column("sep_thrust_b", "N", S("sep_thrust_b"), 3, XYZ),
        Column("u_sun_b", "-", S("u_sun_b"), 3, XYZ, "unit vector to the Sun, body"),
        Column("irradiance_w_m2", "W/m^2", S("irradiance_w_m2"), doc="solar, at the spacecraft"),
        Column("array_power", "W", S("array_power_w"), len(arrays), arrays),
        Column("array_current", "A", S("array_current_a"), len(arrays), arrays),
        Column("array_voltage", "V", S("array_voltage_v"), len(arrays), arrays),
        Column("array_temperature", "K", S("array_temperature_k"), len(arrays), arrays),
        Column("solar_power_w", "W", S("solar_power_w"), doc="delivered to the bus"),
        Column("load_power_w", "W", S("load_power_w")),
        Column("power_shortfall_w", "W", S("power_shortfall_w"), doc="load not served"),
        Column("bus_voltage_v", "V", S("bus_voltage_v")),
        Column("battery_soc", "-", S("battery_soc"), n_b, batt),
        Column("battery_current", "A", S("battery_current_a"), n_b, batt, "+ charging"),
        Column("battery_voltage", "V", S("battery_voltage_v"), n_b, batt),
        Column("battery_capacity_wh", "Wh", S("battery_capacity_wh"), n_b, batt),
        Column("data_stored_bytes", "B", S("data_stored_bytes")),
        Column("data_generated_bytes", "B", S("data_generated_bytes"), doc="cumulative"),
        Column("data_downlinked_bytes", "B", S("data_downlinked_bytes"), doc="cumulative"),
        Column("data_lost_bytes", "B", S("data_lost_bytes"), doc="cumulative, memory full"),
        Column("transmitting", "bool", lambda w: float(w.state.transmitting), dtype="bool"),
        Column("earth_off_boresight_rad", "rad", S("earth_off_boresight_rad")),
        Column("range_earth_m", "m", S("range_earth_m")),
        Column("link_cn0_dbhz", "dB-Hz", _cn0, doc="NaN while not transmitting"),
        Column("link_rate_bps", "bit/s", S("link_rate_bps"), doc="held for the pass (planned)"),
        Column("link_effective_rate_bps", "bit/s", S("link_effective_rate_bps")),
        Column("link_fer", "-", S("link_fer"), doc="frame error rate at the delivered Eb/N0"),
        Column(
            "link_eb_n0_db",
            "dB",
            lambda w: w.state.link_eb_n0_db if math.isfinite(w.state.link_eb_n0_db) else math.nan,
            doc="delivered at the held (planned) rate; NaN while not transmitting",
        ),
        Column("cmd_wheel_torque", "N m", lambda w: w.cmd_wheel_torques_nm, n_w, wheels),
        Column("cmd_sep_throttle", "-", lambda w: w.cmd_sep_throttle),
        Column("cmd_wing_angle", "rad", lambda w: w.cmd_wing_angle_rad),
        Column("cmd_thrust_total_n", "N", lambda w: float(np.sum(w.cmd_thruster_forces_n))),
    ]
