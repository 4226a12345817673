"""A run as a function: simulate(scenario, faults, seed, knowledge) -> RunRecord, no file I/O, a
record that pickles with the standard library, identical bits for the same inputs in another
process, one time base (TDB seconds) for table, fault log, modes and measurements."""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import pickle
from types import SimpleNamespace

import numpy as np
import pytest

from awareness.harness.record import RunRecord
from awareness.harness.runner import RunStopped, simulate
from faults import FaultSpecError, faults_from_tables
from sim.scenario import ScenarioError, default_scenario, undispersed, with_overrides
from sim.world import World

DURATION_S = 60.0
GYRO_BIAS = {"target": "gyro", "kind": "bias", "onset": 20.0, "magnitude": 0.01}


def _run(seed=None, faults=(), scenario=None, **kw) -> RunRecord:
    """A short run on perfect knowledge: the harness's properties, with a truth that the sensor
    noise cannot change."""
    kw.setdefault("knowledge", "perfect")
    return simulate(
        scenario or undispersed(default_scenario()),
        faults,
        seed=seed,
        duration_s=DURATION_S,
        record_measurements=True,
        **kw,
    )


def _every_sample():
    """The default scenario recording every tick, so that every measurement is kept."""
    from sim.scenario import with_overrides

    return with_overrides(default_scenario(), steps={"record_s": 0.1})


@pytest.fixture(scope="module")
def record() -> RunRecord:
    return _run(seed=7, faults=faults_from_tables([GYRO_BIAS]))


def test_record_pickles_and_unpickles_equal(record, tmp_path):
    again = pickle.loads(pickle.dumps(record))
    assert again == record
    assert again.table["t_s"].dtype == np.float64
    # No live objects travel with it: no World, no lambdas, no open files.
    blob = pickle.dumps(record)
    assert b"sim.world" not in blob and b"<lambda>" not in blob
    assert record.complete and record.reason == ""


def test_record_equality_sees_a_difference(record):
    other = _run(seed=8, faults=faults_from_tables([GYRO_BIAS]))
    assert other != record  # different sensor noise
    assert np.array_equal(other.table["q_i_b_w"], record.table["q_i_b_w"])  # same truth


def _in_child(seed: int) -> bytes:
    return pickle.dumps(_run(seed=seed, faults=faults_from_tables([GYRO_BIAS])))


def test_same_seed_gives_identical_records_in_two_processes(record):
    ctx = multiprocessing.get_context("spawn")  # a fresh interpreter, as a campaign worker
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=ctx) as pool:
        theirs = pickle.loads(pool.submit(_in_child, 7).result(timeout=300))
    assert theirs == record
    for name, col in record.table.items():
        assert col.tobytes() == theirs.table[name].tobytes(), name


def test_seed_as_int_or_seed_sequence_and_the_scenario_default():
    seq = np.random.SeedSequence(7)
    a, b = _run(seed=7), _run(seed=seq)
    assert a == b and a.seed_entropy == 7
    child = np.random.SeedSequence(7).spawn(2)[1]  # what a campaign hands a worker
    c = _run(seed=child)
    assert c.seed_spawn_key == (1,) and c != a
    d = _run()  # the scenario's run.seed
    assert d.seed_entropy == default_scenario().run.seed
    with pytest.raises(ScenarioError, match="seed"):
        _run(seed=-1)


def test_one_time_base(record):
    t0 = World(default_scenario()).t0_s
    tbl = record.table
    assert record.t0_s == t0
    np.testing.assert_array_equal(tbl["t_s"] - t0, tbl["elapsed_s"])
    (onset,) = record.fault_log
    assert onset.t_s == t0 + 20.0 and onset.elapsed_s == 20.0
    m = record.measurements
    assert np.all(m.t_s >= t0) and np.all(m.t_s <= t0 + DURATION_S + 1e-9)


def test_sensor_fault_shows_in_the_recorded_measurements(record):
    nominal = _run(seed=7)
    t_f, gyro_f = record.measurements.of("gyro")
    t_n, gyro_n = nominal.measurements.of("gyro")
    np.testing.assert_array_equal(t_f, t_n)
    before = t_f < record.t0_s + 20.0
    np.testing.assert_array_equal(gyro_f[before], gyro_n[before])
    np.testing.assert_allclose(gyro_f[~before] - gyro_n[~before], 0.01, atol=1e-12)


def test_faults_injected_counts_faults_that_acted():
    late = {"id": "late", "target": "wheel_2", "kind": "wheel_failure", "onset": 2 * DURATION_S}
    with pytest.raises(FaultSpecError, match="'late': onset 120 s is after the end"):
        _run(faults=faults_from_tables([GYRO_BIAS, late]))
    with pytest.warns(UserWarning, match="'late'"):
        r = _run(faults=faults_from_tables([GYRO_BIAS, late]), allow_late_faults=True)
    s = r.summary()
    assert s["faults_specified"] == 2 and s["faults_injected"] == 1


def test_sensor_fault_without_sensors_is_named():
    with pytest.raises(FaultSpecError, match="'f1': target 'gyro' is a sensor"):
        simulate(
            default_scenario(),
            faults_from_tables([GYRO_BIAS]),
            knowledge=None,
            with_sensors=False,
            duration_s=10.0,
        )


def test_record_size_is_bounded_before_anything_runs():
    with pytest.raises(ScenarioError, match=r"run.duration_s: .* GiB record"):
        simulate(default_scenario(), duration_s=100000 * 86400.0)


def test_an_error_mid_run_keeps_what_was_computed(monkeypatch):
    after_ticks = World._after_ticks  # every stretch of ticks of the World ends in it

    def failing(self, m, *rest):
        if self.clock.tick >= 249:  # 24.9 s in
            raise RuntimeError("wheel model exploded")
        after_ticks(self, m, *rest)

    monkeypatch.setattr(World, "_after_ticks", failing)
    with pytest.raises(RunStopped) as info:
        _run(seed=1)
    rec = info.value.record
    assert not rec.complete and "RuntimeError: wheel model exploded" in rec.reason
    assert rec.rows == 3 and rec.table["elapsed_s"][-1] == 20.0  # rows at 0, 10, 20 s
    assert rec.summary()["complete"] is False
    assert isinstance(info.value.__cause__, RuntimeError)


def test_truth_only_and_perfect_knowledge_are_labelled():
    truth = simulate(default_scenario(), knowledge=None, with_sensors=False, duration_s=20.0)
    assert truth.measurement_counts == {} and "mode" not in truth.table
    assert truth.summary()["knowledge_source"].startswith("none")
    perfect = simulate(default_scenario(), duration_s=20.0, knowledge="perfect")
    assert perfect.summary()["knowledge_source"].startswith("perfect-knowledge")
    assert perfect.table["mode"].dtype == np.int64 and perfect.table["transmitting"].dtype == bool
    assert perfect.innovations is None and "q_i_b_est_x" not in perfect.table
    closed = simulate(default_scenario(), duration_s=20.0)  # the default: the estimators
    assert closed.summary()["knowledge_source"].startswith("estimated (AttitudeMEKF, OrbitUKF")
    assert closed.innovations["sensor_id"].size > 0 and "q_i_b_est_x" in closed.table


def test_default_truth_run_records_a_nonzero_srp_torque():
    """The default scenario's CoM sits a few cm off the bus centre and the wings have their own
    normals, so SRP loads the wheels as on a real spacecraft: order 1e-7 N m at 1 au (the
    bus-plus-wings force, ~1.5e-5 N, on a ~4 cm arm; Montenbruck & Gill eq. 3.72-3.73)."""
    rec = simulate(default_scenario(), knowledge=None, with_sensors=False, duration_s=30.0)
    srp = np.column_stack([rec.table[f"srp_torque_b_{a}"] for a in "xyz"])
    total = np.column_stack([rec.table[f"disturbance_torque_b_{a}"] for a in "xyz"])
    mag = np.linalg.norm(srp, axis=1)
    assert np.all((mag > 1e-8) & (mag < 1e-6))
    assert rec.summary()["max_srp_torque_nm"] == pytest.approx(mag.max())
    # SRP dominates the environment torque out here (gravity gradient ~1e-10 N m at 300 km).
    np.testing.assert_allclose(total, srp, rtol=0.05, atol=1e-10)


def test_a_run_forked_at_a_fault_onset_equals_the_unforked_run():
    """Every piece of a run's state lives in its objects, so a nominal run taken to a fault's
    onset and forked with the fault gives, bit for bit, the run that had the fault all along;
    and the nominal run goes on unchanged beside the fork."""
    from awareness.harness.runner import build

    wheel = {"target": "wheel_2", "kind": "wheel_friction", "onset": 30.0, "magnitude": 1e-4}
    spec = faults_from_tables([wheel])
    s = with_overrides(default_scenario(), awareness={"enabled": False})
    whole = simulate(s, spec, seed=3, duration_s=DURATION_S)  # on the estimators
    nominal = simulate(s, seed=3, duration_s=DURATION_S)

    run = build(s, seed=3, knowledge="estimated")
    run.start(DURATION_S)
    onset_tick = round(30.0 / s.steps.attitude_s)
    run.advance_to(onset_tick)
    fork = run.fork(spec)
    end = round(DURATION_S / s.steps.attitude_s)
    fork.advance_to(end)
    run.advance_to(end)
    forked, unforked = fork.record(DURATION_S), run.record(DURATION_S)
    assert forked.table.keys() == whole.table.keys()
    for name, col in whole.table.items():
        np.testing.assert_array_equal(forked.table[name], col, err_msg=name)
        np.testing.assert_array_equal(unforked.table[name], nominal.table[name], err_msg=name)
    assert [e.to_dict() for e in forked.fault_log] == [e.to_dict() for e in whole.fault_log]
    assert forked.measurement_counts == whole.measurement_counts
    assert not np.array_equal(forked.table["wheel_speed_2"], unforked.table["wheel_speed_2"])
    with pytest.raises(FaultSpecError, match="before the fork"):
        run.fork(faults_from_tables([{**wheel, "onset": 10.0}]))
    aware = build(default_scenario(), seed=3, knowledge="estimated")
    with pytest.raises(ValueError, match="awareness"):  # its smoother cannot be copied
        aware.fork()


def test_sampling_the_fast_sensors_from_the_attitude_history_changes_nothing(monkeypatch):
    """The 10 Hz star tracker and gyro are sampled after each 1 s stretch from the World's
    per-tick attitude history; a run that steps tick by tick (the sensors marked as reading more
    than the attitude) gives the same record and the same measurements bit for bit, also with
    sensor faults whose onsets fall between control steps."""
    from sim.sensors.attitude_sensors import Gyro, StarTracker

    faults = faults_from_tables(
        [
            {"target": "gyro", "kind": "bias", "onset": 20.35, "magnitude": 0.01},
            {"target": "star_tracker_1", "kind": "loss_of_track", "onset": 33.45, "duration": 2.2},
        ]
    )
    strided = _run(seed=5, faults=faults, scenario=_every_sample())
    monkeypatch.setattr(StarTracker, "attitude_only", False)
    monkeypatch.setattr(Gyro, "attitude_only", False)
    ticked = _run(seed=5, faults=faults, scenario=_every_sample())
    assert len(strided.measurements.of("gyro")[0]) == 600  # every sample kept and compared
    assert strided == ticked
    m = strided.measurements
    t, g = m.of("gyro")
    assert np.all(np.abs(g[t >= strided.t0_s + 20.35] - 0.01) < 0.005)  # the bias from its tick


def test_the_gyros_vectorised_block_equals_sample_by_sample(monkeypatch):
    """The gyro's samples between control steps are drawn in one vectorised pass
    (Gyro._rows); with every kind of gyro fault in turn, between control steps, the
    record and the measurements equal those of the sample-by-sample path bit for bit."""
    from sim.sensors.attitude_sensors import Gyro, StarTracker

    g = {"target": "gyro"}
    faults = faults_from_tables(
        [
            {**g, "kind": "noise_increase", "onset": 3.35, "duration": 4.0, "magnitude": 30.0},
            {**g, "kind": "drift", "onset": 8.25, "duration": 5.0, "magnitude": 1e-3},
            {**g, "kind": "scale_factor", "onset": 14.15, "duration": 4.0, "magnitude": 1.5},
            {**g, "kind": "dropout", "onset": 19.45, "duration": 6.0, "magnitude": 0.5},
            {
                **g,
                "kind": "spikes",
                "onset": 26.05,
                "duration": 6.0,
                "magnitude": 0.2,
                "probability": 0.3,
            },
            {**g, "kind": "stuck", "onset": 33.55, "duration": 3.0},
            {**g, "kind": "gyro_axis_failure", "onset": 38.65, "duration": 4.0, "axis": 1},
            {**g, "kind": "gyro_bias_jump", "onset": 44.75, "magnitude": 1e-3},
        ]
    )
    blocks = _run(seed=9, faults=faults, scenario=_every_sample())
    t, _ = blocks.measurements.of("gyro")
    assert 300 < len(t) < 600  # every sample kept (less the dropouts)
    monkeypatch.setattr(Gyro, "_rows", None)  # sample by sample from the history
    by_sample = _run(seed=9, faults=faults, scenario=_every_sample())
    assert blocks == by_sample
    monkeypatch.setattr(StarTracker, "attitude_only", False)
    monkeypatch.setattr(Gyro, "attitude_only", False)
    assert _run(seed=9, faults=faults, scenario=_every_sample()) == blocks  # and tick by tick


def test_the_star_trackers_vectorised_block_equals_sample_by_sample(monkeypatch):
    """As for the gyro: StarTracker._rows against the sample-by-sample path, every
    sample compared, with each kind of star-tracker fault in turn between control steps."""
    from sim.sensors.attitude_sensors import StarTracker

    st = {"target": "star_tracker_1"}
    faults = faults_from_tables(
        [
            {**st, "kind": "bias", "onset": 2.35, "duration": 4.0, "magnitude": [1e-3, 0, 2e-3]},
            {**st, "kind": "noise_increase", "onset": 7.45, "duration": 4.0, "magnitude": 20.0},
            {
                **st,
                "kind": "misalignment",
                "onset": 12.55,
                "duration": 5.0,
                "magnitude": [0.01, 0, 0],
            },
            {**st, "kind": "dropout", "onset": 18.65, "duration": 5.0, "magnitude": 0.4},
            {
                **st,
                "kind": "spikes",
                "onset": 24.75,
                "duration": 5.0,
                "magnitude": 0.05,
                "probability": 0.3,
            },
            {**st, "kind": "stuck", "onset": 30.85, "duration": 3.0},
            {**st, "kind": "loss_of_track", "onset": 34.95, "duration": 3.0},
            {**st, "kind": "drift", "onset": 39.05, "duration": 6.0, "magnitude": 1e-4},
        ]
    )
    blocks = _run(seed=11, faults=faults, scenario=_every_sample())
    t, _ = blocks.measurements.of("star_tracker_1")
    assert 500 < len(t) < 600
    monkeypatch.setattr(StarTracker, "_rows", None)
    assert _run(seed=11, faults=faults, scenario=_every_sample()) == blocks


def test_a_run_on_estimates_pickles_with_its_innovations_and_stops_with_them():
    """A record on the estimators (the default) is plain data: it pickles, and its innovation
    log survives the trip; a run stopped half way still carries the innovations so far."""
    rec = simulate(default_scenario(), duration_s=30.0, seed=4)
    twin = pickle.loads(pickle.dumps(rec))
    assert twin == rec and twin.innovations["nis"].size == rec.innovations["nis"].size > 0
    assert np.all(np.isfinite(rec.innovations["nis"]))
    accepted = rec.innovations["accepted"] & (rec.innovations["dof"] > 0)
    assert np.all(rec.innovations["nis"][accepted] >= 0.0)

    from awareness.harness.runner import build

    run = build(default_scenario(), seed=4, knowledge="estimated", duration_s=60.0)
    run.start(60.0)
    run.advance_to(150)
    half = run.record(60.0, stop=KeyboardInterrupt())
    assert not half.complete and "interrupted" in half.reason
    assert 0 < half.innovations["t_s"].size and half.innovations["t_s"].max() <= run.world.t_s


@pytest.mark.parametrize(
    ("table", "field"),
    [
        ({"attitude_filter": "kalman"}, "estimation.attitude_filter"),
        ({"gate_probability": 1.0}, "estimation.gate_probability"),
        ({"initial_position_sigma_m": 0.0}, "estimation.initial_position_sigma_m"),
        ({"star_tracker_update_s": -1.0}, "estimation.star_tracker_update_s"),
    ],
)
def test_bad_estimation_figures_are_refused_naming_the_field(table, field):
    from sim.scenario import with_overrides

    with pytest.raises(ScenarioError, match=field):
        simulate(with_overrides(default_scenario(), estimation=table), duration_s=10.0)


def test_held_fast_sensor_rows_give_the_samples_of_every_stretch(monkeypatch):
    """On perfect knowledge the runner holds the gyro's and star trackers' rows over stretches
    up to a record step and samples them in one pass (Run._sample_held); with faults on both
    (stuck, loss of track, dropout, a bias jump, spikes) the record, the measurement log and
    the counts equal those of sampling at every stretch's end, as for a reader of measurements."""
    from awareness.harness.knowledge import PerfectKnowledge

    st, g = {"target": "star_tracker_1"}, {"target": "gyro"}
    faults = faults_from_tables(
        [
            {**st, "kind": "stuck", "onset": 12.35, "duration": 7.0},
            {**st, "kind": "loss_of_track", "onset": 25.05, "duration": 9.0},
            {**st, "kind": "dropout", "onset": 40.0, "duration": 15.0, "magnitude": 0.5},
            {**g, "kind": "gyro_bias_jump", "onset": 31.75, "magnitude": 1e-3},
            {**g, "kind": "spikes", "onset": 47.0, "duration": 8.0, "magnitude": 0.2,
             "probability": 0.3},
        ]
    )  # fmt: skip
    held = _run(seed=5, faults=faults)
    monkeypatch.setattr(PerfectKnowledge, "reads_measurements", True)
    each = _run(seed=5, faults=faults)
    assert held == each
    assert held.measurement_counts["gyro"] == each.measurement_counts["gyro"] > 500


def test_held_group_samples_give_the_samples_of_every_second(monkeypatch):
    """On perfect knowledge the 1 Hz sensor groups (telemetry, tachometers, sun sensors) keep
    each second's truth and sample it in one pass with the fast sensors' rows
    (ScalarGroup.hold / flush); with faults on their members (a bias, a stuck tachometer, a
    sun sensor's dropouts, spikes, a drift, a scale factor, ending and starting inside record
    steps) the record, the measurement log and the counts equal those of sampling every
    second, as for a reader of measurements."""
    from awareness.harness.knowledge import PerfectKnowledge

    faults = faults_from_tables(
        [
            {"target": "bus_voltage", "kind": "bias", "onset": 12.35, "magnitude": 0.4},
            {"target": "wheel_tach_2", "kind": "stuck", "onset": 20.0, "duration": 13.0},
            {"target": "sun_sensor_px", "kind": "dropout", "onset": 15.0, "duration": 30.0,
             "magnitude": 0.5},
            {"target": "battery_voltage_1", "kind": "spikes", "onset": 31.0, "duration": 9.0,
             "magnitude": 2.0, "probability": 0.4},
            {"target": "array_current_wing_1", "kind": "drift", "onset": 5.5, "magnitude": 1e-3},
            {"target": "sun_sensor_mz", "kind": "scale_factor", "onset": 44.45, "magnitude": 0.1},
        ]
    )  # fmt: skip
    held = _run(seed=6, faults=faults)
    monkeypatch.setattr(PerfectKnowledge, "reads_measurements", True)
    each = _run(seed=6, faults=faults)
    assert held == each
    assert 0 < held.measurement_counts["sun_sensor_px"] < held.measurement_counts["sun_sensor_mx"]
    assert held.measurement_counts["bus_voltage"] == each.measurement_counts["bus_voltage"] > 50


def test_counts_of_many_dropout_layouts_are_exact(monkeypatch):
    """Dropouts on a group member over 90 held flushes: more layouts of the held blocks than
    the runner counts by layout (64), the rest counted sample by sample, to the same counts as
    sampling every second."""
    from awareness.harness.knowledge import PerfectKnowledge

    s = undispersed(default_scenario())
    fault = faults_from_tables(
        [{"target": "sun_sensor_px", "kind": "dropout", "onset": 0.0, "magnitude": 0.5}]
    )
    held = simulate(s, fault, seed=8, duration_s=900.0, knowledge="perfect")
    monkeypatch.setattr(PerfectKnowledge, "reads_measurements", True)
    each = simulate(s, fault, seed=8, duration_s=900.0, knowledge="perfect")
    assert held.measurement_counts == each.measurement_counts
    assert 300 < held.measurement_counts["sun_sensor_px"] < 600  # about half of 900


def test_star_tracker_rows_with_their_own_sun_directions_equal_single_samples():
    """The exclusion cone row by row: rows whose Sun direction lies inside it are invalid, as
    each sample on its own with that row's Sun direction (sim.sensors.base.TickView)."""
    from sim.sensors.attitude_sensors import StarTracker
    from sim.sensors.base import TickView
    from sim.sensors.config import StarTrackerConfig

    cfg = StarTrackerConfig()
    a, b = (StarTracker("st", cfg, np.random.default_rng(3)) for _ in range(2))
    k = 12
    q = np.tile([0.0, 0.0, 0.0, 1.0], (k, 1))
    w = np.zeros((k, 3))
    bore = a.boresight_b
    u = np.array([bore if j % 3 == 0 else -bore for j in range(k)])  # Sun in the cone, or not
    state = SimpleNamespace(u_sun_b=-bore, q_i_b=q[0], omega_b=w[0])
    times = [0.1 * j for j in range(k)]
    rows = a.sample_rows(q, w, times, state, u)
    single = [b.sample(TickView(state, q[j], w[j], u[j]), times[j]) for j in range(k)]
    assert [m.valid for m in rows] == [m.valid for m in single] == [j % 3 != 0 for j in range(k)]
    for x, y in zip(rows, single, strict=True):
        assert x.value.tobytes() == y.value.tobytes()


@pytest.mark.parametrize("duration_s", [65.5, 61.37])
def test_held_rows_reach_the_flight_software_by_its_last_step(monkeypatch, duration_s):
    """A run that ends off a record step: the rows held since the last record step are handed
    to the flight software at its last control step, as at every step for a reader (the same
    record, summary and counts)."""
    from awareness.harness.knowledge import PerfectKnowledge

    s = undispersed(default_scenario())
    held = simulate(s, seed=2, duration_s=duration_s, knowledge="perfect")
    monkeypatch.setattr(PerfectKnowledge, "reads_measurements", True)
    each = simulate(s, seed=2, duration_s=duration_s, knowledge="perfect")
    assert held.onboard_summary["measurements_seen"] == each.onboard_summary["measurements_seen"]
    assert held == each


def test_a_stopped_run_keeps_the_samples_of_its_held_rows(monkeypatch):
    """An error at 55.05 s, rows held since the 50 s record step: the stopped record still
    counts and logs them, as a run sampling at every stretch does."""
    from awareness.harness.knowledge import PerfectKnowledge
    from sim.world import World

    apply = World.apply

    def failing(self, command):
        if self.elapsed_s > 55.0:
            raise RuntimeError("actuator bus fault")
        return apply(self, command)

    monkeypatch.setattr(World, "apply", failing)
    records = []
    for reads in (False, True):
        monkeypatch.setattr(PerfectKnowledge, "reads_measurements", reads)
        with pytest.raises(RunStopped) as stop:
            _run(seed=4)
        records.append(stop.value.record)
    held, each = records
    assert not held.complete and held.measurement_counts == each.measurement_counts
    assert held.measurements == each.measurements
    assert held.measurement_counts["gyro"] >= 550


@pytest.mark.parametrize("stop_tick", [123, 555])
def test_a_run_stopped_next_to_a_fault_keeps_every_sample_held(monkeypatch, stop_tick):
    """An error in the tick just before a fault's (123: the fault at 12.35 s runs alone, after
    the held samples are taken) or inside a stretch (555): the stopped record counts and logs
    every sample taken, held or not, as a run sampling at every stretch does."""
    from awareness.harness.knowledge import PerfectKnowledge
    from sim.world import World

    after_ticks = World._after_ticks

    def failing(self, m, *rest):
        if self.clock.tick + m > stop_tick:
            raise RuntimeError("model exploded")
        after_ticks(self, m, *rest)

    monkeypatch.setattr(World, "_after_ticks", failing)
    fault = faults_from_tables(
        [{"target": "bus_voltage", "kind": "bias", "onset": 12.35, "magnitude": 0.4}]
    )
    records = []
    for reads in (False, True):
        monkeypatch.setattr(PerfectKnowledge, "reads_measurements", reads)
        with pytest.raises(RunStopped) as stop:
            _run(seed=6, faults=fault)
        records.append(stop.value.record)
    held, each = records
    assert held.measurement_counts == each.measurement_counts
    assert held.measurements == each.measurements
    assert held.measurement_counts["bus_voltage"] == stop_tick // 10


def test_the_measurement_record_copies_what_it_keeps():
    """A kept block row is copied (a view would keep the whole block alive)."""
    from awareness.harness.runner import build

    run = build(undispersed(default_scenario()), knowledge="perfect", seed=1)
    run.start(30.0, record_measurements=True)
    run.advance_to(300)
    assert run.measurements._values and all(v.base is None for v in run.measurements._values)


def test_a_history_too_small_for_the_stretch_is_refused():
    from awareness.harness.runner import build
    from sim.world import AttitudeHistory

    world = build(default_scenario(), knowledge=None, with_sensors=False).world
    with pytest.raises(ValueError, match="do not fit a history of 4 rows"):
        world.advance(6, AttitudeHistory(4), 2)
