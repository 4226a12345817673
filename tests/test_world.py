"""The truth world: conservation, limits, fault inputs, centre switch, SEP, data, fidelity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.models import attitude as A
from sim.models import power as P
from sim.models.constants import G0_M_S2
from sim.models.interfaces import Command
from sim.scenario import default_scenario, with_overrides
from sim.world import World


def _world(**sections) -> World:
    return World(with_overrides(default_scenario(), **sections) if sections else default_scenario())


def _finite(st) -> bool:
    vals = [
        st.r_sc_sun_i,
        st.v_sc_sun_i,
        st.q_i_b,
        st.omega_b,
        st.wheel_speeds_rad_s,
        st.battery_soc,
        st.array_power_w,
    ]
    return all(np.all(np.isfinite(v)) for v in vals)


def test_default_world_runs_and_stays_physical():
    w = _world()
    w.run(120.0)
    st = w.state
    assert _finite(st)
    assert abs(np.linalg.norm(st.q_i_b) - 1.0) < 1e-12 and st.q_i_b[3] >= 0.0
    assert np.all((st.battery_soc >= 0.0) & (st.battery_soc <= 1.0))
    # 300 km out, closing at 0.5 m/s (scenario initial conditions): 60 m in 120 s, within
    # a few metres (the spacecraft-body relative acceleration is ~1e-7 m/s^2).
    assert np.linalg.norm(st.r_sc_sb_i) == pytest.approx(300e3 - 60.0, abs=2.0)
    assert w.clock.tick == 1200


def test_torque_free_world_conserves_angular_momentum_with_spinning_wheels():
    """No disturbance torques, no commands, wheels spinning with bearing friction (internal):
    total inertial angular momentum is constant."""
    w = _world(
        fidelity={"gravity_torque": "none", "srp": "cannonball"},
        initial={"omega_b_rad_s": [0.01, -0.02, 0.015]},
    )
    st = w.state
    H0 = A.total_angular_momentum_i(w.body, st.q_i_b, st.omega_b, st.wheel_speeds_rad_s)
    w.run(200.0)
    H1 = A.total_angular_momentum_i(w.body, st.q_i_b, st.omega_b, st.wheel_speeds_rad_s)
    assert np.linalg.norm(H1 - H0) < 1e-9 * np.linalg.norm(H0)


def test_wheel_torque_and_speed_limits():
    w = _world()
    lim = w.scenario.spacecraft.wheels.max_torque_nm
    w.apply(Command(w.t_s, "wheels", [1.0, -1.0, 0.0, 0.0]))
    w.step()
    tau = w.state.wheel_torques_nm
    fr = w.wheels.friction_nm_s * w.state.wheel_speeds_rad_s
    assert abs(tau[0]) <= lim + abs(fr[0]) + 1e-12 and abs(tau[1]) <= lim + abs(fr[1]) + 1e-12
    # At maximum speed the motor cannot push the wheel further.
    wmax = w.wheels.max_speed_rad_s
    out = w.wheels.torques(np.array([lim, -lim, lim, 0.0]), np.array([wmax, -wmax, -wmax, 0.0]))
    assert out[0] <= 0.0 and out[1] >= 0.0  # only friction remains, opposing the speed
    assert out[2] == pytest.approx(lim + w.wheels.friction_nm_s * wmax)  # braking is allowed


def test_bad_command_is_named():
    w = _world()
    with pytest.raises(ValueError, match="command wheels"):
        w.apply(Command(0.0, "wheels", [1.0, 2.0]))
    with pytest.raises(ValueError, match="unknown command target 'warp'"):
        w.apply(Command(0.0, "warp", 9))
    with pytest.raises(ValueError, match=r"sep\.throttle"):
        w.apply(Command(0.0, "sep", {"throttle": 1.5}))
    with pytest.raises(KeyError, match="no load 'laser'"):
        w.apply(Command(0.0, "load:laser", True))


def test_faults_act_through_declared_inputs_only():
    w = _world()
    with pytest.raises(KeyError, match="wheel_1 has no input 'max_torque'"):
        w.components["wheel_1"].inputs.set("max_torque", 0.0)
    # wheel failure: no torque at all from that wheel
    w.components["wheel_2"].inputs.set("failed", True)
    w.refresh_inputs()
    out = w.wheels.torques(np.full(4, 1e-3), np.zeros(4))
    assert out[1] == 0.0 and out[0] == pytest.approx(1e-3)
    # reduced torque limit
    w.components["wheel_3"].inputs.set("torque_limit_scale", 0.5)
    w.refresh_inputs()
    out = w.wheels.torques(np.full(4, 1.0), np.zeros(4))
    assert out[2] == pytest.approx(0.5 * w.wheels.max_torque_nm)
    # thruster stuck on: torque appears with no command
    w.components["thruster_1"].inputs.set("stuck", "on")
    w.refresh_inputs()
    w.step()
    assert np.linalg.norm(w.state.thruster_torque_b) == pytest.approx(0.1 * 0.4)


def test_array_string_loss_and_battery_short_and_link_faults():
    w = _world()
    w.run(2.0)
    p0 = w.state.array_power_w.copy()
    lit = int(np.argmax(p0))
    w.components[w.power.arrays_lf.names[lit]].inputs.set("string_loss_fraction", 0.5)
    w.components["battery_1"].inputs.set("voltage_offset_v", -3.7)
    w.refresh_inputs()
    v_before = w.state.battery_voltage_v.copy()
    w.run(1.0)
    # half the strings: half the power (within 1 %: the array runs slightly warmer when it
    # converts less of the absorbed light, and the attitude drifts a little in a second)
    assert w.state.array_power_w[lit] == pytest.approx(0.5 * p0[lit], rel=0.01)
    # battery 2 is the unfaulted twin (same SoC, same share of the load): a 3.7 V step between them
    assert w.state.battery_voltage_v[0] - w.state.battery_voltage_v[1] == pytest.approx(
        -3.7, abs=1e-9
    )
    assert abs(v_before[0] - v_before[1]) < 1e-9
    # transmitter power drop of 3 dB and a 2 dB worse ground receiver: C/N0 drops by 5 dB
    w.apply(Command(w.t_s, "transmitter", True))
    w.run(10.0)
    cn0 = w.state.link_cn0_dbhz
    w.components["transmitter"].inputs.set("tx_power_scale", 10 ** (-0.3))
    w.components["ground_station"].inputs.set("g_over_t_loss_db", 2.0)
    w.refresh_inputs()
    w.run(10.0)
    assert w.state.link_cn0_dbhz == pytest.approx(cn0 - 5.0, abs=0.01)


def test_sep_burn_delta_v_and_propellant():
    """Throttle 1 for 100 s along body +z (identity attitude: inertial +z). The thruster is made
    power-free here (the kinematics alone); the power limit has its own test below."""
    free = {"fidelity": {"srp": "cannonball"}, "spacecraft": {"sep": {"power_w": 0.0}}}
    w = _world(**free)
    v0 = w.state.v_sc_sun_i.copy()
    r0 = w.state.r_sc_sun_i.copy()
    w.apply(Command(w.t_s, "sep", {"throttle": 1.0}))
    w2 = _world(**free)  # the same world without the burn
    w.run(100.0)
    w2.run(100.0)
    dv = (w.state.v_sc_sun_i - v0) - (w2.state.v_sc_sun_i - v0)
    sep = w.scenario.spacecraft.sep
    expected = sep.max_thrust_n / w.scenario.spacecraft.wet_mass_kg * 100.0  # ~2.2e-2 m/s
    # The power step holds the first second's thrust; the burn starts at the first power tick.
    assert dv[2] == pytest.approx(expected, rel=0.02)
    assert abs(dv[0]) < 1e-3 * expected and abs(dv[1]) < 1e-3 * expected
    used = sep.propellant_kg - w.state.sep_propellant_kg
    assert used == pytest.approx(sep.max_thrust_n * 100.0 / (sep.isp_s * G0_M_S2), rel=0.02)
    assert np.all(np.isfinite(r0))


def test_integration_centre_switch_gives_the_same_trajectory():
    """Start 2 km from Bennu (inside its 2.84 km sphere of influence): the small-body-centred
    integration and a forced Sun-centred one agree."""
    s = {
        "initial": {"range_m": 2000.0, "approach_speed_m_s": 0.05},
        "fidelity": {"srp": "cannonball"},
    }
    a = _world(**s)
    b = _world(**s)
    assert a.state.integration_center == "small_body"
    b.state.integration_center = "sun"
    b.soi_m = 0.0
    a.run(600.0)
    b.run(600.0)
    assert a.state.integration_center == "small_body"
    assert np.linalg.norm(a.state.r_sc_sun_i - b.state.r_sc_sun_i) < 0.05  # m, after 10 min


def test_data_fill_drain_and_overflow():
    w = _world(data={"initial_bytes": 0.0})
    w.run(100.0)
    rate = w.scenario.data.instrument_rate_bps
    assert w.state.data_stored_bytes == pytest.approx(rate * 100.0 / 8.0, rel=0.11)
    w.state.data_stored_bytes = w.scenario.data.capacity_bytes
    w.run(20.0)
    assert w.state.data_lost_bytes > 0.0
    assert w.state.data_stored_bytes <= w.scenario.data.capacity_bytes


def test_low_and_high_fidelity_power_agree_within_model_difference():
    """Same attitude and geometry: LF arrays (e = 0.28) against HF cells at MPPT with their own
    temperature and bus conversion loss: totals within 15 % (HF cells: eta*0.2945 = 0.286 at 28 C,
    but run warmer and lose ~5 % in the converter)."""
    lo = _world(fidelity={"power": "low"})
    hi = _world(fidelity={"power": "high"})
    lo.run(3.0)
    hi.run(3.0)
    assert lo.state.solar_power_w > 50.0
    assert hi.state.solar_power_w == pytest.approx(lo.state.solar_power_w, rel=0.15)


def test_power_system_energy_balance():
    """Over many power steps, the HF batteries' stored chemical energy changes by the terminal
    energy less the losses: ohmic I^2 R0, the polarisation pair's I v1, and on charge the
    coulombic loss (1 - eta_c) I OCV (eq:power-charge-hf with an OCV curve and a Thevenin RC)."""
    w = _world()
    params = w.power.battery
    e0 = sum(P.stored_energy_wh(s, params) for s in w.state.battery_soc)
    terminal_wh = loss_wh = 0.0
    for _ in range(300):
        w.run(1.0)
        i = w.state.battery_current_a
        v = w.state.battery_voltage_v
        terminal_wh += float(v @ i) / 3600.0
        v1 = w.state.battery_polarization_v
        ocv = np.array([P.ocv_v(s, params) for s in w.state.battery_soc])
        loss_wh += (
            float(i @ i) * params.r_int_ohm
            + float(i @ v1)
            + (1.0 - params.coulombic_efficiency) * float(np.maximum(i, 0.0) @ ocv)
        ) / 3600.0
    e1 = sum(P.stored_energy_wh(s, params) for s in w.state.battery_soc)
    # capacity fade over 5 minutes is ~1e-7 relative: negligible
    assert e1 - e0 == pytest.approx(terminal_wh - loss_wh, abs=0.02 * abs(terminal_wh) + 1e-3)
    assert math.isfinite(e1)


def test_sep_thrust_is_limited_by_the_power_it_gets():
    """Arrays in the dark and the batteries at their discharge current limit: the SEP gets only
    what the bus can give, and thrusts in proportion."""
    w = _world(initial={"soc": 0.5})
    for name in w.power.arrays_lf.names:
        w.components[name].inputs.set("shading_fraction", 1.0)
    w.refresh_inputs()
    w.apply(Command(w.t_s, "sep", {"throttle": 1.0}))
    w.run(5.0)
    st = w.state
    sep = w.scenario.spacecraft.sep
    assert st.power_shortfall_w > 100.0  # 700 W asked, about 170 W available from the batteries
    f = 1.0 - st.power_shortfall_w / sep.power_w
    assert np.linalg.norm(st.sep_thrust_b) == pytest.approx(f * sep.max_thrust_n, rel=0.05)
    assert np.linalg.norm(st.sep_thrust_b) < 0.5 * sep.max_thrust_n


def test_wing_gimbal_takes_the_short_way_round():
    w = _world()
    w.apply(Command(w.t_s, "wings", math.radians(179.0)))
    w.run(200.0)  # 1 deg/s: 179 deg in 179 s
    assert w.state.wing_angles_rad[0] == pytest.approx(math.radians(179.0), abs=1e-9)
    w.apply(Command(w.t_s, "wings", math.radians(-179.0)))
    w.run(3.0)  # 2 deg across +-180, not 358 deg back
    assert abs(w.state.wing_angles_rad[0]) == pytest.approx(math.radians(179.0), abs=1e-9)
    assert w.state.wing_angles_rad[0] < 0.0


def test_the_state_holds_the_battery_soc_at_its_own_time():
    """A state stamped t holds the SoC at t and the battery current of the power step that ended
    at t (the power updates run at the start of their tick, the first one at t0 too): so each
    step's SoC change is that current's charge (eq:power-charge-hf, SoC_dot = eta I / (3600 Q),
    eta = 1 on discharge, the coulombic efficiency on charge); the first second is not lost."""
    s = with_overrides(default_scenario(), initial={"soc": 0.5})
    w = World(s)
    batt = w.design.battery
    socs, currents = [], []
    for _ in range(30):
        socs.append(w.state.battery_soc.copy())
        currents.append(w.state.battery_current_a.copy())
        w.advance(w.k_power)
    socs, currents = np.array(socs), np.array(currents)
    assert socs[0] == pytest.approx(0.5, abs=0.0)  # the start is the scenario's SoC
    assert np.any(np.abs(currents) > 0.1)  # something flows
    i = currents[1:]  # the current over [t_k, t_k+1], as the state at t_k+1 holds it
    eta = np.where(i > 0.0, batt.coulombic_efficiency, 1.0)
    expected = eta * i * s.steps.power_s / (3600.0 * batt.capacity_ah)
    np.testing.assert_allclose(np.diff(socs, axis=0), expected, rtol=2e-3, atol=1e-12)


# --- the fused second (sim.models.world_step) against the step-by-step path ------------------


def _state_arrays(w: World) -> dict:
    st = w.state
    return {
        k: np.array(v, dtype=float)
        for k, v in vars(st).items()
        if isinstance(v, (int, float, np.ndarray)) and not isinstance(v, bool)
    }


def _twins(**sections) -> tuple[World, World]:
    fused, stepwise = _world(**sections), _world(**sections)
    stepwise._fused_cells = None  # the step-by-step path alone
    return fused, stepwise


def _drive(w: World, seconds: int) -> None:
    """Wheel torques and wing commands that change each second, a transmitter on and off, a
    load switched, an array fault: the World's inputs moving while the fused kernel runs."""
    for k in range(seconds):
        w.apply(Command(w.t_s, "wheels", 1e-3 * np.array([np.sin(k), np.cos(k), 0.5, -0.3])))
        w.apply(Command(w.t_s, "wings", 0.3 * np.sin(0.05 * k)))
        if k == 7:
            w.apply(Command(w.t_s, "transmitter", True))
        if k == 13:
            w.apply(Command(w.t_s, f"load:{w.power.load_names[0]}", False))
        if k == 17:
            w.components[w.power.arrays_lf.names[0]].inputs.set("string_loss_fraction", 0.25)
            w.components["battery_2"].inputs.set("voltage_offset_v", -1.0)
            w.refresh_inputs()
        w.run(1.0)


@pytest.mark.parametrize(
    "sections",
    [
        {},
        {"fidelity": {"power": "low", "battery": "low", "gravity_torque": "none"}},
    ],
)
def test_the_fused_second_gives_the_step_by_step_bits(sections, monkeypatch):
    fused, stepwise = _twins(**sections)
    assert fused._fused_cells is not None
    calls = []
    step_fused = World._step_fused
    monkeypatch.setattr(World, "_step_fused", lambda w, *a: calls.append(1) or step_fused(w, *a))
    _drive(fused, 40)
    assert len(calls) == 40  # every second (with a link or orbit step: the power step alone)
    _drive(stepwise, 40)
    a, b = _state_arrays(fused), _state_arrays(stepwise)
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def test_the_fused_second_is_not_built_for_a_cannonball():
    assert _world(fidelity={"srp": "cannonball"})._fused_cells is None


def test_the_fused_second_raises_the_models_own_error():
    """A state the kernel refuses (here a NaN attitude) is finished on the checking path, which
    names the fault as it did before the fused kernel."""
    errors = []
    for w in _twins():
        w.run(0.5)
        w.state.q_i_b[:] = np.nan
        with pytest.raises(ValueError) as info:
            w.run(1.0)
        errors.append(str(info.value))
    assert errors[0] == errors[1]
