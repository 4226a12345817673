"""Scalar sensors sampled in groups (sim.sensors.groups) give the very Measurements, bit for
bit, that each sensor sampled on its own gives: same draws, same pipeline, same order, with and
without fault inputs; and a grouped sensor cannot be sampled behind its group's back."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from awareness.harness.runner import build
from sim.scenario import default_scenario, sensors_config
from sim.seeding import RunSeeds
from sim.sensors import SensorSuite
from sim.sensors.groups import ScalarGroup


def _suites(seed: int = 11, quantised: bool = False):
    run = build(default_scenario(), knowledge=None, seed=seed)
    cfg = sensors_config(run.scenario)
    if quantised:  # ADC steps (none by default), ties included: tachometer step 0.5 rpm
        r = dataclasses.replace
        cfg = r(
            cfg,
            wheel_tach=r(cfg.wheel_tach, lsb_rpm=0.5),
            bus_voltage=r(cfg.bus_voltage, lsb=0.02),
            battery_current=r(cfg.battery_current, lsb=1e-3),
        )
    dt = run.scenario.steps.attitude_s
    grouped = SensorSuite(cfg, RunSeeds(seed), dt, t0_s=run.world.t0_s)
    single = SensorSuite(cfg, RunSeeds(seed), dt, t0_s=run.world.t0_s, grouped=False)
    return run.world, grouped, single


def _same(a, b) -> None:
    assert [m.sensor_id for m in a] == [m.sensor_id for m in b]
    for x, y in zip(a, b, strict=True):
        assert x.t_s == y.t_s and x.t_avail_s == y.t_avail_s and x.valid == y.valid, x.sensor_id
        assert x.value.tobytes() == y.value.tobytes(), (x.sensor_id, x.value, y.value)
        np.testing.assert_array_equal(x.cov, y.cov)


def _faults(suite: SensorSuite) -> None:
    """Every generic input away from nominal on some grouped members."""
    c = suite.components
    c["bus_voltage"].inputs.set("bias", 0.3)
    c["array_current_wing_1"].inputs.set("scale_factor", 1.07)
    c["battery_voltage_1"].inputs.set("drift_rate", 1e-3)
    c["battery_voltage_1"].inputs.set("drift_start_s", 30.0)
    c["wheel_tach_2"].inputs.set("noise_scale", 4.0)
    c["wheel_tach_3"].inputs.set("spike_prob", 0.3)
    c["wheel_tach_3"].inputs.set("spike_magnitude", 5.0)
    c["battery_current_2"].inputs.set("stuck", True)
    c["sun_sensor_mz"].inputs.set("dropout_prob", 0.5)
    c["sun_sensor_py"].inputs.set("bias", np.array([0.02]))  # a one-element array, as faults may
    c["data_stored"].inputs.set("dropout_prob", 1.0)


def test_the_default_suite_groups_its_one_hertz_scalar_channels():
    _, grouped, single = _suites()
    groups = [x for _, x in grouped.schedule if isinstance(x, ScalarGroup)]
    names = [s.name for g in groups for s in g.members]
    assert len(groups) == 2  # the six sun sensors; power telemetry and tachometers
    assert "sun_sensor_px" in names and "bus_voltage" in names and "wheel_tach_4" in names
    assert len(names) == 6 + 10 + 1 + 6 + 4
    assert "gyro" not in names and "data_stored" not in names  # (the fill: every 10 s)
    assert not any(isinstance(x, ScalarGroup) for _, x in single.schedule)


@pytest.mark.parametrize("faulty, quantised", [(False, False), (True, False), (True, True)])
def test_grouped_samples_are_the_single_samples_bit_for_bit(faulty, quantised):
    world, grouped, single = _suites(quantised=quantised)
    n = 0
    for k in range(3000):  # 300 s of ticks: more than one block of 256 draws per channel
        world.step()
        if k == 400 and faulty:
            _faults(grouped)
            _faults(single)
        if k == 2000 and faulty:  # and back to nominal
            for suite in (grouped, single):
                suite.components["battery_current_2"].inputs.reset()
                suite.components["wheel_tach_3"].inputs.reset("spike_prob")
        a = grouped.sample(world.state, world.t_s)
        b = single.sample(world.state, world.t_s)
        _same(a, b)
        n += len(a)
        for m in a if quantised else ():
            if m.sensor_id == "bus_voltage":  # on the ADC's steps
                assert abs(m.value[0] / 0.02 - round(m.value[0] / 0.02)) < 1e-9
    assert n > 300 * 28


def test_a_grouped_sensor_is_sampled_only_through_its_group():
    world, grouped, _ = _suites()
    with pytest.raises(RuntimeError, match="bus_voltage is sampled through its sensor group"):
        grouped.components["bus_voltage"].sample(world.state, world.t_s)


def test_reports_of_a_group_are_read_only_views():
    world, grouped, _ = _suites()
    ms = grouped.sample(world.state, world.t_s)
    bus = next(m for m in ms if m.sensor_id == "bus_voltage")
    with pytest.raises(ValueError):
        bus.value[0] = 0.0


def _block(t_avail):
    from sim.models.interfaces import MeasurementBlock

    n = len(t_avail)
    values = np.arange(float(n))[:, None]
    values.setflags(write=False)
    return MeasurementBlock(
        np.zeros(n),
        tuple(f"s{j}" for j in range(n)),
        values,
        (np.eye(1),) * n,
        np.array(t_avail, dtype=float),
        np.ones(n, dtype=bool),
    )


def test_a_block_reads_as_its_measurements_and_reports_flatten_blocks():
    from sim.models.interfaces import Measurement, Reports

    b = _block([0.0, 1.0, 2.0])
    ms = list(b)
    assert [m.sensor_id for m in ms] == ["s0", "s1", "s2"] and len(b) == 3
    assert isinstance(b[1], Measurement) and b[1].value.tolist() == [1.0]
    assert b[1].t_avail_s == 1.0 and b[1:][0].sensor_id == "s1"
    single = Measurement(5.0, "x", np.array([7.0]), np.eye(1))
    r = Reports([b, single, _block([])])
    assert len(r) == 4 and [m.sensor_id for m in r] == ["s0", "s1", "s2", "x"]
    assert r[3] is single


def test_reports_become_available_at_their_time_and_a_straddling_block_splits():
    from awareness.harness.runner import _available
    from sim.models.interfaces import Reports

    late = _block([5.0, 6.0])
    straddling = _block([1.0, 3.0, 2.0])
    ready, later = _available([_block([0.0, 1.0]), late, straddling, _block([])], 2.0)
    assert len(Reports(ready)) == 4  # the first block whole, two of the straddling one
    assert later[0] is late and [m.t_avail_s for m in later[1:]] == [3.0]


def test_draws_taken_in_runs_across_blocks_are_the_rows_drawn_one_by_one():
    from sim.sensors.base import _BLOCK, _Draws

    a = _Draws(np.random.default_rng(4), 6, 5)
    b = _Draws(np.random.default_rng(4), 6, 5)
    for k in (3, 100, 250, 1, 600, 7):  # crossing one and several blocks of _BLOCK rows
        na, ua = a.take(k)
        rows = [b.next() for _ in range(k)]
        assert na.tobytes() == np.array([r[0] for r in rows]).tobytes()
        assert ua.tobytes() == np.array([r[1] for r in rows]).tobytes()
    assert _BLOCK < 600
