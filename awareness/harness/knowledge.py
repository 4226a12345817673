"""Knowledge sources the harness hands to the onboard software.

:class:`PerfectKnowledge` copies the truth into an onboard ``Knowledge``, labelled as such in
``Knowledge.source`` and in every record. It stands in for the estimators until they exist (as
the paper's case study does: "we assume ground-truth access", sec:experiments). It lives in the
harness, not onboard, because it reads the truth: the onboard code only ever sees ``Knowledge``.
"""

from __future__ import annotations

import math

import numpy as np

from awareness.onboard.knowledge import InitialKnowledge, Knowledge
from sim.models import quaternion as Q

PERFECT = "perfect-knowledge (truth, harness-supplied)"


class PerfectKnowledge:
    label = PERFECT

    def __init__(self, world) -> None:
        self.world = world

    #: It reads the truth, not the measurements (the runner batches them the more).
    reads_measurements = False

    def update(self, t_s: float, measurements=(), last_commands=()) -> Knowledge:
        """The truth now (measurements and commands are not needed: it is perfect)."""
        return self.read()

    def control_view(self) -> tuple:
        """What the control step reads, as the truth holds it now (not copied: read at once,
        kept by no one): ``(t_s, q_i_b, omega_b, wheel_speeds_rad_s, r_sc_sun_i,
        r_earth_sun_i)``, the same values as :meth:`read`'s."""
        st = self.world.state
        return st.t_s, st.q_i_b, st.omega_b, st.wheel_speeds_rad_s, st.r_sc_sun_i, st.r_earth_sun_i

    def read(self) -> Knowledge:
        """A copy of the truth now: every array copied (the World updates its state in place),
        ``soc`` the mean over the packs.

        Built positionally, the SoC mean in plain floats: this runs at every control step, where
        keyword construction and numpy's mean of two numbers cost more than the rest of the
        read (a plain loop adds in the same order as numpy's mean for fewer than 8 packs, and to
        rounding beyond)."""
        st = self.world.state
        soc = 0.0
        packs = st.battery_soc.tolist()
        for x in packs:  # (not sum(): from Python 3.12 it compensates, numpy's mean does not)
            soc += x
        return Knowledge.trusted(
            st.t_s,
            PERFECT,
            st.q_i_b.copy(),
            st.omega_b.copy(),
            st.wheel_speeds_rad_s.copy(),
            st.r_sc_sun_i.copy(),
            st.v_sc_sun_i.copy(),
            st.r_sb_sun_i.copy(),
            st.v_sb_sun_i.copy(),
            st.r_earth_sun_i.copy(),
            soc / len(packs),
            st.mass_kg,
            st.data_stored_bytes,
            st.sep_propellant_kg,
        )


def uplinked_initial(world, estimation, rng: np.random.Generator) -> InitialKnowledge:
    """The ground's initial knowledge of a run: the truth at the start plus an error drawn from
    the uplinked 1-sigma figures of ``estimation`` (the scenario's ``[estimation]``), so that
    the onboard filters start from a prior that is consistent with the truth.

    The attitude error is a small rotation of ``initial_attitude_sigma_deg`` per axis (body
    axes), the position and velocity errors ``initial_position_sigma_m`` and
    ``initial_velocity_sigma_m_s`` per axis, the SoC error ``initial_soc_sigma`` per pack
    (clipped to [0, 1]). Wheel speeds, the memory fill and the mass are uplinked exactly (the
    flight computer reads them itself at once)."""
    st = world.state
    e = estimation
    sig_att = math.radians(e.initial_attitude_sigma_deg)
    dtheta = sig_att * rng.standard_normal(3)
    q = Q.normalize(Q.multiply(st.q_i_b, Q.from_rotvec(dtheta)))
    dr = e.initial_position_sigma_m * rng.standard_normal(3)
    dv = e.initial_velocity_sigma_m_s * rng.standard_normal(3)
    soc = np.clip(
        st.battery_soc + e.initial_soc_sigma * rng.standard_normal(st.battery_soc.size), 0.0, 1.0
    )
    return InitialKnowledge(
        t_s=st.t_s,
        q_i_b=q,
        r_sc_sun_i=st.r_sc_sun_i + dr,
        v_sc_sun_i=st.v_sc_sun_i + dv,
        soc=soc,
        wheel_speeds_rad_s=st.wheel_speeds_rad_s.copy(),
        data_stored_bytes=float(st.data_stored_bytes),
        mass_kg=float(st.mass_kg),
        sep_propellant_kg=float(st.sep_propellant_kg),
        attitude_sigma_rad=sig_att,
        position_sigma_m=e.initial_position_sigma_m,
        velocity_sigma_m_s=e.initial_velocity_sigma_m_s,
        soc_sigma=e.initial_soc_sigma,
    )
