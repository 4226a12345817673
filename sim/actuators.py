"""Actuators of the truth world: reaction wheels, micro-thrusters and the gimballed SEP thruster.

Each turns a command into what really acts on the spacecraft, after its limits and its faults
(declared inputs, see sim.components). Units SI; torques in N m, forces in N, body axes.
"""

from __future__ import annotations

import math

import numpy as np

from sim.components import Component
from sim.models import portable
from sim.models.attitude import wheel_torque_kernel
from sim.models.design import RPM_TO_RAD_S, SepDesign, ThrustersDesign

__all__ = ["RPM_TO_RAD_S", "ReactionWheels", "SepThruster", "Thrusters"]


class ReactionWheels:
    """n wheels with motor torque and speed limits and viscous friction.

    The torque on each wheel is the commanded motor torque, clipped to the (fault-reduced) limit,
    zero when failed, and zero in the direction that would push the wheel past its maximum speed
    (back-EMF limit), minus viscous friction ``c * Omega``. Its reaction acts on the body
    through the attitude dynamics (sim.models.attitude), so friction exchanges momentum with the
    body exactly as a real bearing does.
    """

    def __init__(
        self,
        n: int,
        max_torque_nm: float,
        max_speed_rad_s: float,
        viscous_friction_nm_s: float,
        power_w: float,
    ) -> None:
        self.components = [
            Component(
                f"wheel_{k + 1}",
                "wheel",
                friction_extra_nm_s=0.0,
                failed=False,
                torque_limit_scale=1.0,
            )
            for k in range(n)
        ]
        self.max_torque_nm = float(max_torque_nm)
        self.max_speed_rad_s = float(max_speed_rad_s)
        self.friction_nm_s = float(viscous_friction_nm_s)
        self.power_w = float(power_w)
        #: Per wheel, as faults leave them: torque limit [N m], viscous friction [N m s/rad],
        #: 1 alive or 0 failed (read by the attitude kernel, sim.models.attitude).
        self.limits_nm = np.full(n, self.max_torque_nm)
        self.friction_nm_s_per_rad = np.full(n, self.friction_nm_s)
        self.alive = np.ones(n)

    def refresh_inputs(self) -> None:
        """Read the declared inputs into arrays (called when a fault changes them)."""
        for k, c in enumerate(self.components):
            self.limits_nm[k] = self.max_torque_nm * float(c.inputs["torque_limit_scale"])
            self.friction_nm_s_per_rad[k] = self.friction_nm_s + float(
                c.inputs["friction_extra_nm_s"]
            )
            self.alive[k] = 0.0 if c.inputs["failed"] else 1.0

    def torques(self, command_nm: np.ndarray, speeds_rad_s: np.ndarray) -> np.ndarray:
        """Torques on the wheels [N m] for a motor-torque command (the attitude kernel's law,
        sim.models.attitude.wheel_torque_kernel)."""
        out = np.empty(len(self.components))
        wheel_torque_kernel(
            np.asarray(command_nm, dtype=float),
            np.asarray(speeds_rad_s, dtype=float),
            self.limits_nm,
            self.friction_nm_s_per_rad,
            self.alive,
            self.max_speed_rad_s,
            out,
        )
        return out


class Thrusters:
    """Micro-thrusters: commanded thrust levels [N] in [0, max], stuck faults, propellant use."""

    def __init__(self, design: ThrustersDesign) -> None:
        count = design.count
        self.components = [
            Component(f"thruster_{k + 1}", "thruster", stuck="none") for k in range(count)
        ]
        self.max_thrust_n = design.max_thrust_n
        self.exhaust_speed_m_s = design.exhaust_speed_m_s
        self.positions_b, self.directions_b = design.positions_b_m, design.directions_b
        #: torque per newton of each thruster, (3, N) [m]
        self.torque_matrix = np.cross(self.positions_b, self.directions_b).T
        self.force_matrix = self.directions_b.T
        self._stuck_on = np.zeros(count, dtype=bool)
        self._stuck_off = np.zeros(count, dtype=bool)
        self._any_stuck = False

    def refresh_inputs(self) -> None:
        for k, c in enumerate(self.components):
            self._stuck_on[k] = c.inputs["stuck"] == "on"
            self._stuck_off[k] = c.inputs["stuck"] == "off"
        self._any_stuck = bool(self._stuck_on.any() or self._stuck_off.any())

    def forces(self, command_n: np.ndarray) -> np.ndarray:
        """Delivered thrust of each thruster [N]: command clipped to [0, max], stuck faults."""
        f = np.clip(command_n, 0.0, self.max_thrust_n)
        if self._any_stuck:
            f = np.where(self._stuck_on, self.max_thrust_n, np.where(self._stuck_off, 0.0, f))
        return f

    def mass_flow_kg_s(self, forces_n: np.ndarray) -> float:
        return float(forces_n.sum()) / self.exhaust_speed_m_s


class SepThruster:
    """Gimballed solar-electric thruster: thrust along the gimballed axis, power and propellant.

    Command: throttle in [0, 1] and two gimbal angles [rad] (about body x then y), each clipped
    to ``gimbal_max_rad``. Thrust = throttle * max * thrust_scale (fault), zero without
    propellant. Electrical draw = throttle * power_w.
    """

    def __init__(self, design: SepDesign) -> None:
        self.component = Component("sep", "sep", thrust_scale=1.0)
        self.max_thrust_n = design.max_thrust_n
        self.exhaust_speed_m_s = design.exhaust_speed_m_s
        self.power_w = design.power_w
        self.gimbal_max_rad = design.gimbal_max_rad
        self.axis_b = design.axis_b

    def thrust_b(self, throttle: float, gimbal_rad: tuple[float, float], propellant_kg: float):
        """Thrust vector [N] in body axes and electrical power [W] for a command."""
        throttle = min(max(float(throttle), 0.0), 1.0)
        if throttle == 0.0 or propellant_kg <= 0.0:
            return np.zeros(3), 0.0
        gx = min(max(gimbal_rad[0], -self.gimbal_max_rad), self.gimbal_max_rad)
        gy = min(max(gimbal_rad[1], -self.gimbal_max_rad), self.gimbal_max_rad)
        cx, sx, cy, sy = math.cos(gx), math.sin(gx), math.cos(gy), math.sin(gy)
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
        Ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
        scale = float(self.component.inputs["thrust_scale"])
        f = throttle * self.max_thrust_n * scale
        return portable.matvec(portable.matmul(Ry, Rx), self.axis_b) * f, throttle * self.power_w

    def mass_flow_kg_s(self, thrust_n: float) -> float:
        return thrust_n / self.exhaust_speed_m_s
