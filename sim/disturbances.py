"""The environment's torques and the SRP force on the truth spacecraft, a part of the World.

Built once from the design at the scenario's fidelity (the choice is made here, not in the
step): gravity-gradient torque of the Sun and the small body over point-mass cells whose inertia
is the design's (eq:gravity-net-torque-approx), or none; SRP over the flat plates of bus and
wings (Montenbruck & Gill eq. 3.72-3.73, rebuilt as the wings turn) or a cannonball (the paper's
low fidelity). Evaluated at the power rate and held in between (a zero-order hold).
"""

from __future__ import annotations

import math

import numpy as np

from sim.models import gravity as G
from sim.models import srp as S
from sim.models.constants import GM_SUN_M3_S2
from sim.models.design import SpacecraftDesign
from sim.models.environment import srp_pressure_n_m2
from sim.state import TruthState

#: K of eq:gravity-net-torque-approx: 27 bus cells and 9 per wing, moment-matched so that their
#: inertia is the design's (the dynamics') exactly (sim.models.gravity.cuboid_mass_cells).
GRAVITY_TORQUE_CELLS_PER_AXIS = 3

#: The wings' plates are rebuilt when the gimbal has turned by more than this [rad].
PLATES_REBUILD_RAD = 1e-3


class Disturbances:
    """``update(state, R_i_b)`` writes ``disturbance_torque_b``, ``srp_torque_b`` and
    ``srp_force_i`` into the truth state."""

    def __init__(
        self, design: SpacecraftDesign, gravity_torque: str, srp: str, gm_sb_m3_s2: float
    ) -> None:
        self.design = design
        self.gm_sb = float(gm_sb_m3_s2)
        self.mass_cells = (
            design.mass_cells(GRAVITY_TORQUE_CELLS_PER_AXIS) if gravity_torque == "cuboid" else None
        )
        self.nplate = srp == "nplate"
        self._srp = self._srp_nplate if self.nplate else self._srp_cannonball
        self._cannonball_cr = 1.0 + design.bus_reflectivity
        self._plates: S.Plates | None = None
        self._plates_angle = 0.0
        self._gg = np.empty(3)  # kernel outputs, reused
        self._force = np.empty(3)
        self._torque = np.empty(3)

    def plates(self, wing_angle_rad: float) -> S.Plates:
        """The design's plates at ``wing_angle_rad`` (cached while the wings stay put)."""
        if self._plates is None or abs(wing_angle_rad - self._plates_angle) > PLATES_REBUILD_RAD:
            self._plates = self.design.srp_plates(wing_angle_rad)
            self._plates_angle = wing_angle_rad
        return self._plates

    def update(self, st: TruthState, R_i_b: np.ndarray) -> None:
        """The torques and the SRP force at the state's position and attitude. The kernels are
        called directly: the truth's inputs are finite and of the right shapes by construction
        (the checking wrappers are for everyone else, and name the fault if a kernel refuses)."""
        tx = ty = tz = 0.0
        c = self.mass_cells
        if c is not None:
            # The torque is linear in the masses: scale the design's cells by the mass left
            # (propellant used; the design is the spacecraft at its wet mass).
            f = st.mass_kg / self.design.wet_mass_kg
            r_sun = st.r_sc_sun_i
            for r, gm in ((r_sun, GM_SUN_M3_S2), (r_sun - st.r_sb_sun_i, self.gm_sb)):
                if G.gg_torque_kernel(
                    r, R_i_b, gm, c.positions_b, c.radii2_m2, c.moments_kg_m,
                    c.moment_sum_kg_m, 1.0, self._gg,
                ):  # fmt: skip
                    G.gravity_gradient_torque_cells(r, R_i_b, gm, c)  # raises, naming why
                gx, gy, gz = self._gg.tolist()
                tx, ty, tz = tx + f * gx, ty + f * gy, tz + f * gz
        F_i, T_srp = self._srp(st, R_i_b)
        st.srp_force_i = F_i
        st.srp_torque_b = T_srp
        sx, sy, sz = T_srp.tolist()
        st.disturbance_torque_b = np.array((tx + sx, ty + sy, tz + sz))

    def _srp_nplate(self, st: TruthState, R_i_b: np.ndarray):
        p = self.plates(float(st.wing_angles_rad[0]))
        r = st.r_sc_sun_i
        x, y, z = r.tolist()
        pressure = srp_pressure_n_m2(math.sqrt(x * x + y * y + z * z))
        if S.nplate_kernel(
            r, pressure, R_i_b, p.normals_b, p.centers_b, p.c_cross_n_m, p.k_light_m2,
            p.k_specular_m2, p.k_diffuse_m2, self._force, self._torque,
        ):  # fmt: skip
            S.nplate_force_torque(p, r, R_i_b)  # raises, naming why
        return self._force.copy(), self._torque.copy()

    def _srp_cannonball(self, st: TruthState, R_i_b: np.ndarray):
        F = S.cannonball_force_i(st.r_sc_sun_i, self.design.srp_area_m2, self._cannonball_cr)
        return F, np.zeros(3)


__all__ = ["GRAVITY_TORQUE_CELLS_PER_AXIS", "Disturbances"]
