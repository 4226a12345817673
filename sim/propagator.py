"""The truth orbit, a part of the World: heliocentric state of the spacecraft, the small body and
the Earth, propagated by RK4 steps of eq:nav-dynamics-lf between which the forces are constant.

The integration centre is the Sun, switched to the small body inside its sphere of influence
(paper, after eq:nav-integrate-lf) with 10 % hysteresis; the small body's position is evaluated
from its conic at every RK4 stage (sim.models.orbit.truth_orbit_rk4_kernel). The World calls
:meth:`OrbitPropagator.flush_to` every ``steps.orbit_s`` and before any change of a force on the
orbit (thrust, a fault), so forces are piecewise constant exactly as commanded; between steps
:meth:`sync` gives every tick its own state by a second-order Taylor step from the last one
(error ``j tau^3 / 6`` with the heliocentric jerk ``j ~ a v / r ~ 1e-9 m/s^3``: about 2e-7 m
at ``tau`` = 10 s).
"""

from __future__ import annotations

import numpy as np

from sim.models import environment as E
from sim.models import gravity as G
from sim.models import orbit as O
from sim.models import portable
from sim.models.constants import GM_SUN_M3_S2
from sim.state import TruthState

SOI_HYSTERESIS = 1.1


class OrbitPropagator:
    """The orbit of one run. Its own state: the time the orbit is valid at and the anchor
    (positions, velocities, accelerations of spacecraft, small body and Earth then)."""

    def __init__(self, ephemeris: E.Ephemeris, gm_sb: float, soi_m: float, t0_s: float) -> None:
        self.ephemeris = ephemeris
        self.gm_sb = float(gm_sb)
        self.soi_m = float(soi_m)
        self.t_valid_s = float(t0_s)
        self._sb_conic = ephemeris.small_body._row  # the small body's packed conic
        self._anchor_r = self._anchor_v = self._anchor_a = np.zeros((3, 3))

    def set_anchor(self, st: TruthState, force_i: np.ndarray) -> None:
        """Anchor the Taylor steps at the state the orbit is valid at, with ``force_i`` [N]."""
        r_sc, r_sb, r_e = st.r_sc_sun_i, st.r_sb_sun_i, st.r_earth_sun_i
        a_sc = (
            G.point_mass_acceleration(r_sc, GM_SUN_M3_S2)
            + G.point_mass_acceleration(r_sc - r_sb, self.gm_sb)
            + force_i / st.mass_kg
        )
        self._anchor_r = np.array([r_sc, r_sb, r_e])
        self._anchor_v = np.array([st.v_sc_sun_i, st.v_sb_sun_i, st.v_earth_sun_i])
        self._anchor_a = np.array(
            [
                a_sc,
                G.point_mass_acceleration(r_sb, GM_SUN_M3_S2),
                G.point_mass_acceleration(r_e, GM_SUN_M3_S2),
            ]
        )

    def flush_to(self, st: TruthState, t_end_s: float, force_i: np.ndarray) -> None:
        """One RK4 step from the time the orbit is valid at to ``t_end_s`` with ``force_i``
        held, then re-anchor (nothing to do if it is already valid there)."""
        dt = t_end_s - self.t_valid_s
        if dt <= 0.0:
            return
        self._step(st, dt, force_i)
        self.t_valid_s = t_end_s
        self.set_anchor(st, force_i)

    def sync(self, st: TruthState, t_s: float) -> None:
        """Positions and velocities at ``t_s`` (between steps) into the state."""
        tau = t_s - self.t_valid_s
        if tau == 0.0:
            r, v = self._anchor_r, self._anchor_v
        else:
            r, v = np.empty((3, 3)), np.empty((3, 3))
            O.taylor_kernel(tau, self._anchor_r, self._anchor_v, self._anchor_a, r, v)
        self.set_state(st, r, v)

    @staticmethod
    def set_state(st: TruthState, r: np.ndarray, v: np.ndarray) -> None:
        """Positions ``r`` [m] and velocities ``v`` [m/s] (rows: spacecraft, small body, Earth;
        heliocentric inertial, as taylor_kernel gives them) into the state, as row views."""
        st.r_sc_sun_i, st.r_sb_sun_i, st.r_earth_sun_i = r[0], r[1], r[2]
        st.v_sc_sun_i, st.v_sb_sun_i, st.v_earth_sun_i = v[0], v[1], v[2]

    def _step(self, st: TruthState, dt: float, force_i: np.ndarray) -> None:
        """RK4 over ``dt`` about the current centre of integration, from the anchor (the state
        at the valid time, not the extrapolated fields of the tick)."""
        t = self.t_valid_s
        r_sc0, r_sb0 = self._anchor_r[0], self._anchor_r[1]
        v_sc0, v_sb0 = self._anchor_v[0], self._anchor_v[1]
        about_sun = st.integration_center == "sun"
        x0 = (
            np.concatenate((r_sc0, v_sc0))
            if about_sun
            else np.concatenate((r_sc0 - r_sb0, v_sc0 - v_sb0))
        )
        x = np.empty(6)
        if not O.truth_orbit_rk4_kernel(
            about_sun, t, dt, x0, self._sb_conic, GM_SUN_M3_S2, self.gm_sb, force_i, st.mass_kg, x
        ):
            raise ValueError(
                f"orbit step from t = {t} s produced a non-finite state: check the thrust and "
                "SRP forces and the spacecraft mass"
            )
        r_sb, v_sb = self.ephemeris.small_body_state_i(t + dt)
        if about_sun:
            st.r_sc_sun_i, st.v_sc_sun_i = x[:3], x[3:]
        else:
            st.r_sc_sun_i, st.v_sc_sun_i = r_sb + x[:3], v_sb + x[3:]
        st.r_sb_sun_i, st.v_sb_sun_i = r_sb, v_sb
        st.r_earth_sun_i, st.v_earth_sun_i = self.ephemeris.earth_state_i(t + dt)
        d_sb = portable.norm(st.r_sc_sb_i)
        if about_sun and d_sb < self.soi_m:
            st.integration_center = "small_body"
        elif not about_sun and d_sb > SOI_HYSTERESIS * self.soi_m:
            st.integration_center = "sun"


__all__ = ["SOI_HYSTERESIS", "OrbitPropagator"]
