"""Truth communications and data storage: transmitter, ground station link, onboard memory.

Each comms step: the angle of Earth off the antenna boresight (plus any mispointing fault) and
the range give the *true* C/N0 (eq:carrier-to-noise, sim.models.comms, with the fault-affected
transmitter power and ground G/T). The raw rate is *planned*, not measured: when the transmitter
comes on with no commanded rate, the pass's rate is set from the nominal link (the design
parameters, no faults, boresight exactly on the Earth, the range at that moment) less the margin
(eq:data-rate), and held until the transmitter goes off; a ``link_rate`` command
(:meth:`CommsSystem.command_rate`) overrides it. The frame error rate is then that of the code at
the true ``Eb/N0 = C/N0 - 10 log10(R_b)``, and the Go-Back-N rate (eq:arq-data-rate) follows
from it; while the transmitter is on, memory drains at that effective rate. So a mispointed
antenna, a weaker transmitter or a noisier receiver appear as frame errors and ARQ throughput
loss at the planned rate, as on a real link, rather than as a silently lower rate.

Range: the truth range stands for the ground's predicted range (deep-space orbit determination
knows the range to far better than the 0.01 dB it would matter by). Instruments fill memory at
their rate while the camera load is on; data arriving at a full memory is lost (counted). Ground
station: the Earth's centre with a DSN 34 m BWG G/T (see LinkParams); station location and
visibility are the sensors' pass schedule, not the link's.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from sim.components import Component
from sim.models import comms as C
from sim.models import portable
from sim.state import TruthState

GO_BACK_N_WINDOW = C.GO_BACK_N_WINDOW
#: ACK-channel frame error rate P_ack of eq:arq-data-rate, assumed (the uplink is strong).
ACK_CHANNEL_FER = 1e-3


class CommsSystem:
    """Transmitter, ground-station link and onboard memory of the truth world.

    ``params`` is the design link (what the planners believe); the truth link is ``params`` with
    the fault inputs applied (``transmitter.tx_power_scale``, ``ground_station.g_over_t_loss_db``,
    ``transmitter.mispointing_rad``). ``planned_rate_bps`` is the rate the link runs at during a
    pass (``None`` between passes with no commanded rate), ``planned_cn0_dbhz`` the predicted C/N0
    it was planned from (``None`` for a commanded rate), ``commanded_rate_bps`` the rate set by
    command (``None``: plan each pass automatically).
    """

    def __init__(self, scenario, design=None) -> None:
        """``design``: the spacecraft as designed (default: the scenario's); its link budget and
        antenna are the truth's until a fault acts."""
        c = scenario.comms
        if design is None:
            from sim.scenario import design_of

            design = design_of(scenario)
        self.params = design.link  # the design link budget; faults act on a copy
        self.boresight_b = design.antenna.boresight_b
        self.transmitter_power_w = c.transmitter_power_w
        self.transmitter = Component(
            "transmitter", "transmitter", mispointing_rad=0.0, tx_power_scale=1.0
        )
        self.ground_station = Component("ground_station", "ground_station", g_over_t_loss_db=0.0)
        d = scenario.data
        self.capacity_bytes = d.capacity_bytes
        self.instrument_rate_bps = d.instrument_rate_bps
        self._params_faulted = self.params
        self.planned_rate_bps: float | None = None
        self.planned_cn0_dbhz: float | None = None
        self.commanded_rate_bps: float | None = None
        self.last_link: C.LinkState | None = None

    @property
    def components(self) -> list[Component]:
        return [self.transmitter, self.ground_station]

    def refresh_inputs(self) -> None:
        scale = float(self.transmitter.inputs["tx_power_scale"])
        loss = float(self.ground_station.inputs["g_over_t_loss_db"])
        self._params_faulted = dataclasses.replace(
            self.params,
            tx_power_w=self.params.tx_power_w * scale,
            rx_g_over_t_dbk=self.params.rx_g_over_t_dbk - loss,
        )

    def command_rate(self, rate_bps: float | None) -> None:
        """Set the downlink rate [bps] by command (``Command("link_rate", value)``), held over
        this and later passes; ``None`` returns to automatic planning, which re-plans from the
        nominal link at the next comms step if the transmitter is on.

        The rate must be in ``[params.min_rate_bps, params.max_rate_bps]``.
        """
        if rate_bps is None:
            self.commanded_rate_bps = None
            self.planned_rate_bps = None
            self.planned_cn0_dbhz = None
            return
        if isinstance(rate_bps, bool) or not isinstance(
            rate_bps, (int, float, np.integer, np.floating)
        ):
            raise ValueError(f"command link_rate: expected bit/s or None, got {rate_bps!r}")
        r = float(rate_bps)
        lo, hi = self.params.min_rate_bps, self.params.max_rate_bps
        if not (math.isfinite(r) and lo <= r <= hi):
            raise ValueError(f"command link_rate: must be in [{lo}, {hi}] bit/s, got {rate_bps!r}")
        self.commanded_rate_bps = r
        self.planned_rate_bps = r
        self.planned_cn0_dbhz = None

    def _plan(self, range_m: float) -> float:
        """The pass's rate from the nominal link at ``range_m`` (eq:data-rate, less the margin)."""
        self.planned_cn0_dbhz = C.nominal_cn0_dbhz(self.params, range_m)
        return C.planned_rate_bps(self.params, self.planned_cn0_dbhz)

    def step(self, state: TruthState, R_i_b: np.ndarray, dt_s: float, instruments_on: bool) -> None:
        los_i = state.r_earth_sun_i - state.r_sc_sun_i
        rng = portable.norm(los_i)
        bore_i = portable.matvec(R_i_b, self.boresight_b)
        cos_off = portable.dot(bore_i, los_i) / rng
        off = math.acos(min(1.0, max(-1.0, cos_off))) + float(
            self.transmitter.inputs["mispointing_rad"]
        )
        state.range_earth_m = rng
        state.earth_off_boresight_rad = min(off, math.pi)
        if state.transmitting:
            if self.planned_rate_bps is None:  # a new pass (or back to automatic planning)
                self.planned_rate_bps = self._plan(rng)
            true_cn0 = C.carrier_to_noise_dbhz(
                self._params_faulted, rng, state.earth_off_boresight_rad
            )
            link = C.link_state_at_rate(
                self.params,
                self.planned_rate_bps,
                true_cn0,
                window_n=GO_BACK_N_WINDOW,
                p_ack=ACK_CHANNEL_FER,
            )
            self.last_link = link
            state.link_cn0_dbhz = link.cn0_dbhz
            state.link_rate_bps = link.rate_bps
            state.link_fer = link.fer
            state.link_eb_n0_db = link.eb_n0_db
            state.link_effective_rate_bps = link.effective_rate_bps
            sent = min(state.data_stored_bytes, link.effective_rate_bps * dt_s / 8.0)
            state.data_stored_bytes -= sent
            state.data_downlinked_bytes += sent
        else:
            if self.commanded_rate_bps is None:  # the pass is over: plan the next one afresh
                self.planned_rate_bps = None
                self.planned_cn0_dbhz = None
            self.last_link = None
            state.link_cn0_dbhz = -math.inf
            state.link_rate_bps = state.link_effective_rate_bps = 0.0
            state.link_fer = 1.0
            state.link_eb_n0_db = -math.inf
        if instruments_on:
            new = self.instrument_rate_bps * dt_s / 8.0
            room = self.capacity_bytes - state.data_stored_bytes
            kept = min(new, max(room, 0.0))
            state.data_stored_bytes += kept
            state.data_generated_bytes += new
            state.data_lost_bytes += new - kept
