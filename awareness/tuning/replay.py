"""Replay a run's recorded measurements through standalone onboard filters built with candidate
noise parameters: the innovations' Gaussian log-likelihood, their NIS and, against the
recorded truth, the NEES.

Why a replay: a run is simulated once per seed (:func:`record_runs`, every sample kept); each
candidate set of noise parameters then costs one pass of a filter over the recorded samples
(about 0.2 s for 30 min of attitude data, 0.1 s of battery data), not a new simulation. The
filters are the onboard ones (awareness.onboard.estimation), built as
:func:`awareness.onboard.estimation.knowledge.estimated_knowledge` builds them, from the
design record with the assumed figures replaced in a copy of the sensors' specification
(``dataclasses.replace``): the filters themselves are not touched.

What the replay mirrors of the onboard knowledge source (EstimatedKnowledge):

* the uplinked initial knowledge: :func:`awareness.harness.knowledge.uplinked_initial` from the
  recorded truth at the start, with the replay's own generator (the record does not keep the
  onboard draw; a consistent prior either way);
* attitude: the gyro propagates in blocks up to each update; a star tracker's first usable
  sample in each ``[estimation] star_tracker_update_s`` and each sun sensor's in each
  ``sun_sensor_update_s`` update the filter (the knowledge source's decimation), the Sun
  direction from the recorded position (onboard: the orbit estimate, a few km off at 1 au:
  1e-8 rad);
* state of charge: each battery current stamped at the start of its period (the telemetry's
  averaging ADC), every voltage handed over (the filter decimates them itself).

Not mirrored: the chi-square gate is off by default (``gate_probability=None``): the likelihood
is then that of the filter's Gaussian model, smooth in the parameters, where a gate would make
it jump as samples cross it; the attitude lag (0 for the default sensors), exclusions and the
awareness's responses (tuning runs are fault-free).

Noise parameters (:data:`PARAMETERS`) are named by the field they replace, unit in the name:
the gyro's ``sigma_v_rad_sqrt_s`` (angle random walk) and ``sigma_u_rad_s1p5`` (rate random
walk), the star trackers' ``sigma_cross_rad`` and ``sigma_about_rad`` (their reported
covariance ``diag(c^2, c^2, a^2)``, sensor axes, sim.sensors.attitude_sensors.StarTracker: what
the attitude filter assumes), the battery current's ``current_sigma_a`` (the SoC filter's
process noise), the SoC filter's ``bias_walk_a_sqrt_s`` and the ``[estimation]``
``battery_resistance_rel_sigma`` (its voltage model's allowance for the IR drops).

This is ground software (it reads the truth for the NEES): it lives outside awareness.onboard.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Mapping, Sequence
from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np

from awareness.harness.consistency import nees
from awareness.harness.knowledge import uplinked_initial
from awareness.onboard.estimation.attitude import (
    STAR_TRACKER_PREFIX,
    SUN_SENSOR_PREFIX,
    AttitudeMEKF,
    AttitudeUKF,
)
from awareness.onboard.estimation.battery import CoulombCountingSoC
from awareness.onboard.knowledge import InitialKnowledge
from awareness.tuning.catalog import FILTERS, PARAMETERS, Parameter
from sim.models.interfaces import Measurement
from sim.scenario import Scenario, design_of, with_overrides

__all__ = [
    "FILTERS",
    "PARAMETERS",
    "Parameter",
    "Replay",
    "RunData",
    "nominal_parameters",
    "record_runs",
    "replay",
    "resolve_parameters",
    "run_data",
    "truth_parameters",
    "tuning_scenario",
]

#: The key the replay's own generator adds to the run's seed (for the uplinked initial error).
_GROUND_KEY = 0x54554E45  # "TUNE"

#: Stream kinds of the innovations (the NIS pools).
STAR, SUN, VOLTAGE = "star_tracker", "sun_sensor", "battery_voltage"


class AttitudeUpdate(NamedTuple):
    """A star tracker or sun sensor sample the attitude filter is updated on: its time of
    validity [s TDB], sensor id, stream kind (:data:`STAR` or :data:`SUN`), value, how many
    gyro samples come before it, and for a sun sensor the unit spacecraft -> Sun direction
    (inertial) it is predicted from."""

    t_s: float
    sensor_id: str
    kind: str
    value: np.ndarray
    k_gyro: int
    u_sun_i: np.ndarray | None


class BatterySample(NamedTuple):
    """A battery current or voltage sample as the SoC filter takes it: time (a current's at the
    start of its period), sensor id, value, whether a voltage, and the pack (0-based)."""

    t_s: float
    sensor_id: str
    value: np.ndarray
    is_voltage: bool
    pack: int


@dataclasses.dataclass(frozen=True, eq=False)
class RunData:
    """What the replay needs of one recorded run (the record itself is dropped: at a 0.1 s
    record step it holds some 150 columns at 10 Hz).

    ``gyro_t`` (n,), ``gyro_w`` (n, 3): the valid gyro samples; ``attitude_updates``,
    ``battery``: the filters' other inputs in the order the knowledge source hands them over;
    ``truth_*``: the recorded truth at every tick (``truth_q`` (k, 4) q_i_b, ``truth_b`` (k, 3)
    the gyro's bias [rad/s], ``truth_soc`` (k, packs)); ``onboard_innovations``: the onboard
    filters' innovation log of the run (RunRecord.innovations), or None."""

    seed: int
    t0_s: float
    duration_s: float
    design: Any
    estimation: Any
    initial: InitialKnowledge
    gyro_t: np.ndarray
    gyro_w: np.ndarray
    attitude_updates: tuple[AttitudeUpdate, ...]
    battery: tuple[BatterySample, ...]
    truth_t: np.ndarray
    truth_q: np.ndarray
    truth_b: np.ndarray
    truth_soc: np.ndarray
    onboard_innovations: dict | None = None

    def truth_row(self, t_s: float) -> int | None:
        """The truth's row at ``t_s`` (the nearest, within half a tick), or None."""
        return _nearest_row(self.truth_t, t_s)


@dataclasses.dataclass(frozen=True)
class Replay:
    """One replay's result: the total Gaussian log-likelihood of the innovations (every update
    that has one; with the gate on, the gated ones too); ``innovations``, the accepted updates
    that have one as columns (``t_s`` [s TDB], ``sensor_id``, ``kind`` the stream kind, ``nis``,
    ``dof``); ``nees_sequences``, the NEES per state block at the sampled times, one time-ordered
    sequence per independent error (the attitude filter's one; one per battery pack), with
    ``nees_dof``; and how many updates the filter rejected (gated, numerical, unused: a dark
    sun sensor ...)."""

    log_likelihood: float
    innovations: dict[str, np.ndarray]
    nees_sequences: dict[str, tuple[np.ndarray, ...]]
    nees_dof: dict[str, int]
    rejected: int

    @property
    def nees(self) -> dict[str, np.ndarray]:
        """The NEES of each state block, its sequences one after the other."""
        return {k: np.concatenate(v) for k, v in self.nees_sequences.items()}

    @property
    def nis(self) -> dict[str, np.ndarray]:
        """The NIS of each stream kind."""
        kinds = self.innovations["kind"]
        return {k: self.innovations["nis"][kinds == k] for k in dict.fromkeys(kinds.tolist())}

    @property
    def nis_dof(self) -> dict[str, int]:
        """The innovation's dimension of each stream kind."""
        kinds, dof = self.innovations["kind"].tolist(), self.innovations["dof"].tolist()
        return dict(zip(kinds, dof, strict=True))


# --- recording ------------------------------------------------------------------------------


def tuning_scenario(scenario: Scenario) -> Scenario:
    """``scenario`` with every sample kept in the measurement record (``steps.record_s`` set
    to ``steps.attitude_s``: the measurement record keeps one sample per sensor and record
    step, and the gyro and trackers report every tick) and the awareness off (it changes
    nothing the sensors report in a fault-free run, and costs as much again)."""
    return with_overrides(
        scenario, steps={"record_s": scenario.steps.attitude_s}, awareness={"enabled": False}
    )


def record_runs(
    scenario: Scenario,
    seeds: Sequence[int],
    duration_s: float,
    *,
    progress: bool = False,
) -> list[RunData]:
    """Simulate ``scenario`` (:func:`tuning_scenario` of it) once per seed for ``duration_s``
    [s], in closed loop on the onboard estimators, and keep what the replay needs of each."""
    from awareness.harness.runner import simulate

    if not seeds:
        raise ValueError("seeds: at least one seed is needed")
    s = tuning_scenario(scenario)
    out = []
    for seed in seeds:
        record = simulate(
            s, seed=seed, duration_s=duration_s, record_measurements=True, progress=progress
        )
        out.append(run_data(record))
    return out


def run_data(record: Any) -> RunData:
    """What the replay needs of a RunRecord simulated with ``record_measurements=True`` at a
    record step no longer than the gyro's period (:func:`tuning_scenario`). Raises ValueError
    naming ``record.measurements`` when none were recorded or the gyro's were decimated."""
    log = record.measurements
    if log is None or len(log) == 0:
        raise ValueError(
            "record.measurements: none recorded; simulate(..., record_measurements=True) "
            "with tuning_scenario(scenario), or use record_runs()"
        )
    scenario = record.scenario
    design = design_of(scenario)
    ns = design.sensors
    rows = _log_rows(log)
    gyro = [(t, v) for sid, t, v, ok in rows if sid == "gyro" and ok]
    if len(gyro) < 2:
        raise ValueError("record.measurements: fewer than two valid gyro samples")
    gyro_t = np.array([t for t, _ in gyro])
    if float(np.median(np.diff(gyro_t))) > 1.5 * ns.gyro.period_s:
        raise ValueError(
            f"record.measurements: the gyro's samples are {float(np.median(np.diff(gyro_t))):g} s "
            f"apart, its period is {ns.gyro.period_s:g} s (decimated to steps.record_s = "
            f"{scenario.steps.record_s:g} s): simulate tuning_scenario(scenario)"
        )
    table = record.table
    truth_t = np.asarray(table["t_s"], dtype=float)
    r_sc = _columns(table, "r_sc_sun_i_", "xyz")
    est = scenario.estimation
    return RunData(
        seed=int(record.seed_entropy),
        t0_s=float(record.t0_s),
        duration_s=float(truth_t[-1] - truth_t[0]),
        design=design,
        estimation=est,
        initial=_initial(record, est),
        gyro_t=gyro_t,
        gyro_w=np.array([v for _, v in gyro]),
        attitude_updates=_attitude_updates(rows, est, gyro_t, truth_t, r_sc),
        battery=_battery_samples(rows, ns.battery_current.period_s),
        truth_t=truth_t,
        truth_q=_columns(table, "q_i_b_", "xyzw"),
        truth_b=_columns(table, "gyro_bias_b_", "xyz"),
        truth_soc=_columns(table, "battery_soc_", [str(k + 1) for k in range(ns.battery_count)]),
        onboard_innovations=record.innovations,
    )


def _log_rows(log: Any) -> list[tuple[str, float, np.ndarray, bool]]:
    """The measurement log's rows ``(sensor id, t_s, value, valid)`` of the sensors the
    attitude and SoC filters read, in the log's canonical order (by time, then the suite's
    sensor order), only those with a finite time and value."""
    ids = log.sensor_ids
    wanted = np.array([_replayed(sid) for sid in ids] + [False])
    width = np.arange(log.values.shape[1])
    finite = np.all(np.isfinite(log.values) | (width[None, :] >= log.size[:, None]), axis=1)
    keep = np.flatnonzero(wanted[log.sensor] & finite & np.isfinite(log.t_s))
    return [
        (ids[k], t, log.values[i, :n].copy(), ok)
        for i, k, t, n, ok in zip(
            keep.tolist(),
            log.sensor[keep].tolist(),
            log.t_s[keep].tolist(),
            log.size[keep].tolist(),
            log.valid[keep].tolist(),
            strict=True,
        )
    ]


def _replayed(sensor_id: str) -> bool:
    """Whether the replay reads this sensor (the gyro, trackers, sun sensors, battery
    currents and voltages)."""
    return sensor_id == "gyro" or sensor_id.startswith(
        (STAR_TRACKER_PREFIX, SUN_SENSOR_PREFIX, "battery_current_", "battery_voltage_")
    )


def _nearest_row(t: np.ndarray, t_s: float) -> int | None:
    """The row of the times ``t`` (increasing, one a tick) nearest ``t_s``, if within half a
    tick, else None."""
    k = int(np.searchsorted(t, t_s))
    best = min((i for i in (k - 1, k) if 0 <= i < t.size), key=lambda i: abs(t[i] - t_s))
    half_tick = 0.5 * (t[1] - t[0]) if t.size > 1 else math.inf
    return best if abs(t[best] - t_s) <= half_tick else None


def _columns(table: Mapping[str, np.ndarray], prefix: str, suffixes: Sequence[str]) -> np.ndarray:
    """``table[prefix + s]`` for each suffix, side by side (rows, len(suffixes))."""
    return np.column_stack([np.asarray(table[prefix + s], dtype=float) for s in suffixes])


def _initial(record: Any, estimation: Any) -> InitialKnowledge:
    """The ground's uplinked initial knowledge drawn from the recorded truth at the start."""
    table = record.table
    n_wheels = sum(1 for c in table if c.startswith("wheel_speed_"))
    n_packs = sum(1 for c in table if c.startswith("battery_soc_"))
    state = SimpleNamespace(
        t_s=float(table["t_s"][0]),
        q_i_b=_columns(table, "q_i_b_", "xyzw")[0],
        r_sc_sun_i=_columns(table, "r_sc_sun_i_", "xyz")[0],
        v_sc_sun_i=_columns(table, "v_sc_sun_i_", "xyz")[0],
        battery_soc=_columns(table, "battery_soc_", [str(k + 1) for k in range(n_packs)])[0],
        wheel_speeds_rad_s=_columns(table, "wheel_speed_", [str(k + 1) for k in range(n_wheels)])[
            0
        ],
        data_stored_bytes=float(table["data_stored_bytes"][0]),
        mass_kg=float(table["mass_kg"][0]),
        sep_propellant_kg=float(table["sep_propellant_kg"][0]),
    )
    seq = np.random.SeedSequence(
        record.seed_entropy, spawn_key=(*record.seed_spawn_key, _GROUND_KEY)
    )
    return uplinked_initial(SimpleNamespace(state=state), estimation, np.random.default_rng(seq))


def _attitude_updates(
    rows: list, estimation: Any, gyro_t: np.ndarray, truth_t: np.ndarray, r_sc_sun_i: np.ndarray
) -> tuple[AttitudeUpdate, ...]:
    """The star tracker and sun sensor samples the knowledge source would update the attitude
    filter on: per sensor the first valid sample at or after each update period (its
    ``_slot`` rule; an invalid sample would be refused without using up the slot)."""
    next_use: dict[str, float] = {}
    out = []
    for sid, t, value, ok in rows:
        if sid.startswith(STAR_TRACKER_PREFIX):
            kind, period = STAR, estimation.star_tracker_update_s
        elif sid.startswith(SUN_SENSOR_PREFIX):
            kind, period = SUN, estimation.sun_sensor_update_s
        else:
            continue
        if not ok or t < next_use.get(sid, -math.inf):
            continue
        next_use[sid] = t + period - 1e-9
        u_sun = None
        row = _nearest_row(truth_t, t) if kind == SUN else None
        if row is not None:
            r = r_sc_sun_i[row]
            u_sun = -r / math.sqrt(float(r @ r))
        k = int(np.searchsorted(gyro_t, t, side="right"))  # the gyro first at one time
        out.append(AttitudeUpdate(t, sid, kind, value, k, u_sun))
    return tuple(out)


def _battery_samples(rows: list, current_period_s: float) -> tuple[BatterySample, ...]:
    """The valid battery samples in the SoC filter's order: a current stamped at its period's
    start; at one time the voltage first (it came a control step before the current that is
    stamped back to it)."""
    out = []
    for sid, t, value, ok in rows:
        for prefix, is_voltage, shift in (
            ("battery_voltage_", True, 0.0),
            ("battery_current_", False, current_period_s),
        ):
            if ok and sid.startswith(prefix) and sid[len(prefix) :].isdigit():
                pack = int(sid[len(prefix) :]) - 1
                out.append(BatterySample(t - shift, sid, value, is_voltage, pack))
    out.sort(key=lambda s: (s.t_s, 0 if s.is_voltage else 1))
    return tuple(out)


# --- parameters -----------------------------------------------------------------------------


def _soc_default(name: str) -> float:
    """A tuning argument's default in CoulombCountingSoC (the knowledge factory leaves it)."""
    return float(inspect.signature(CoulombCountingSoC.__init__).parameters[name].default)


def _first_tracker(design: Any) -> Any:
    """The sensor specification of the first enabled star tracker."""
    for st in design.star_trackers:
        if st.enabled:
            return getattr(design.sensors, st.name)
    raise ValueError("design.star_trackers: none is enabled; the attitude filter has no tracker")


def nominal_parameters(design: Any, estimation: Any, filter: str) -> dict[str, float]:
    """The noise figures ``filter`` assumes as the knowledge factory builds it: the design's
    sensor figures, the SoC filter's defaults, the ``[estimation]`` allowance."""
    _check_filter(filter)
    ns = design.sensors
    if filter == "attitude":
        st = _first_tracker(design)
        return {
            "sigma_v_rad_sqrt_s": float(ns.gyro.sigma_v_rad_sqrt_s),
            "sigma_u_rad_s1p5": float(ns.gyro.sigma_u_rad_s1p5),
            "sigma_cross_rad": float(st.sigma_cross_rad),
            "sigma_about_rad": float(st.sigma_about_rad),
        }
    return {
        "current_sigma_a": float(ns.battery_current.sigma),
        "bias_walk_a_sqrt_s": _soc_default("bias_walk_a_sqrt_s"),
        "resistance_rel_sigma": float(estimation.battery_resistance_rel_sigma),
    }


def truth_parameters(design: Any, estimation: Any, filter: str) -> dict[str, float]:
    """The truth's values of ``filter``'s noise figures: the design's sensor figures (the truth's
    sensors draw with them), NaN for the model allowances (:class:`Parameter`)."""
    nominal = nominal_parameters(design, estimation, filter)
    return {k: v if PARAMETERS[k].truth_is_nominal else math.nan for k, v in nominal.items()}


def resolve_parameters(run: RunData, filter: str, values: Mapping[str, float]) -> dict[str, float]:
    """Every noise figure of ``filter``: ``values`` over the nominal ones. Raises ValueError
    naming a parameter that is not ``filter``'s or a value that is not finite and > 0."""
    out = nominal_parameters(run.design, run.estimation, filter)
    for name, v in values.items():
        if name not in out:
            raise ValueError(
                f"parameter {name!r}: not one of the {filter} filter's; one of {sorted(out)}"
            )
        x = float(v)
        if not (math.isfinite(x) and x > 0.0):
            raise ValueError(f"parameter {name}: must be a finite number > 0, got {v!r}")
        out[name] = x
    return out


def _check_filter(filter: str) -> None:
    if filter not in FILTERS:
        raise ValueError(f"filter: unknown {filter!r}; one of {', '.join(FILTERS)}")


# --- the filters ----------------------------------------------------------------------------


def attitude_filter(run: RunData, p: Mapping[str, float], gate_probability: float | None):
    """The attitude filter ``[estimation] attitude_filter`` names, as the knowledge factory
    builds it, with the gyro's figures of ``p``."""
    ns = run.design.sensors
    gyro = dataclasses.replace(
        ns.gyro, sigma_v_rad_sqrt_s=p["sigma_v_rad_sqrt_s"], sigma_u_rad_s1p5=p["sigma_u_rad_s1p5"]
    )
    cls = AttitudeMEKF if run.estimation.attitude_filter == "mekf" else AttitudeUKF
    return cls.from_design(
        run.design,
        gyro,
        run.t0_s,
        run.initial.q_i_b,
        sigma_attitude0_rad=run.initial.attitude_sigma_rad,
        sun_fov_half_angle_rad=math.radians(ns.sun_sensors.fov_half_angle_deg),
        gate_probability=gate_probability,
    )


def soc_filter(run: RunData, p: Mapping[str, float], gate_probability: float | None):
    """The state-of-charge filter as the knowledge factory builds it, with the current noise,
    bias walk and resistance allowance of ``p``."""
    ns = run.design.sensors
    sensors = dataclasses.replace(
        ns, battery_current=dataclasses.replace(ns.battery_current, sigma=p["current_sigma_a"])
    )
    return CoulombCountingSoC.from_design(
        run.design,
        sensors,
        run.t0_s,
        run.initial.soc,
        sigma_soc0=run.initial.soc_sigma,
        resistance_rel_sigma=p["resistance_rel_sigma"],
        bias_walk_a_sqrt_s=p["bias_walk_a_sqrt_s"],
        gate_probability=gate_probability,
    )


# --- replay ---------------------------------------------------------------------------------


def replay(
    run: RunData,
    filter: str,
    values: Mapping[str, float] | None = None,
    *,
    gate_probability: float | None = None,
    nees_every_s: float | None = None,
    skip_s: float = 0.0,
) -> Replay:
    """Replay ``run`` through ``filter`` (one of :data:`FILTERS`) with the noise figures
    ``values`` over the nominal ones (:func:`resolve_parameters`). ``nees_every_s``: sample
    the NEES against the recorded truth at the first update at least this long [s] after the
    last sample, from ``skip_s`` after the start (None: no NEES)."""
    _check_filter(filter)
    if nees_every_s is not None and not (math.isfinite(nees_every_s) and nees_every_s > 0.0):
        raise ValueError(f"nees_every_s: must be a finite number > 0 or None, got {nees_every_s!r}")
    p = resolve_parameters(run, filter, values or {})
    fn = _replay_attitude if filter == "attitude" else _replay_soc
    return fn(run, p, gate_probability, nees_every_s, run.t0_s + float(skip_s))


class _Pools:
    """Log-likelihood and innovations gathered over one replay."""

    def __init__(self) -> None:
        self.ll = 0.0
        self.rows: list[tuple[float, str, str, float, int]] = []
        self.rejected = 0

    def add(self, kind: str, rec: Any) -> None:
        if rec.log_likelihood is not None:
            self.ll += rec.log_likelihood
        if rec.accepted and rec.nis is not None:
            self.rows.append((rec.t_s, rec.sensor_id, kind, rec.nis, rec.dof))
        elif not rec.accepted:
            self.rejected += 1

    def result(self, nees_values: dict[str, tuple], nees_dof: dict[str, int]) -> Replay:
        cols = list(zip(*self.rows, strict=True)) if self.rows else [()] * 5
        innovations = {
            "t_s": np.array(cols[0], dtype=float),
            "sensor_id": np.array(cols[1], dtype=str),
            "kind": np.array(cols[2], dtype=str),
            "nis": np.array(cols[3], dtype=float),
            "dof": np.array(cols[4], dtype=np.int64),
        }
        return Replay(self.ll, innovations, nees_values, nees_dof, self.rejected)


#: The attitude filter's NEES blocks: name -> rows of the error state [dtheta_b, db].
_ATTITUDE_BLOCKS = {"attitude+bias": slice(0, 6), "attitude": slice(0, 3), "gyro_bias": slice(3, 6)}


def _star_cov(p: Mapping[str, float]) -> np.ndarray:
    """A tracker's reported covariance: ``diag(c^2, c^2, a^2)``, sensor axes (StarTracker)."""
    sig = np.array([p["sigma_cross_rad"], p["sigma_cross_rad"], p["sigma_about_rad"]])
    return np.diag(sig * sig)


def _replay_attitude(run: RunData, p, gate, every_s, t_nees) -> Replay:
    f = attitude_filter(run, p, gate)
    ns = run.design.sensors
    cov = {STAR: _star_cov(p), SUN: np.array([[ns.sun_sensors.sigma_output**2]])}
    pools = _Pools()
    errors, covs = [], []
    j = 0
    for u in run.attitude_updates:
        if u.k_gyro > j:
            f.propagate_gyro_block(run.gyro_t[j : u.k_gyro], run.gyro_w[j : u.k_gyro])
            j = u.k_gyro
        if u.u_sun_i is not None:
            f.set_sun_direction_i(u.u_sun_i)
        rec = f.update(Measurement.trusted(u.t_s, u.sensor_id, u.value, cov[u.kind], u.t_s, True))
        pools.add(u.kind, rec)
        if every_s is not None and u.kind == STAR and rec.accepted and u.t_s >= t_nees:
            row = run.truth_row(u.t_s)
            if row is not None:
                errors.append(f.error_state(run.truth_q[row], run.truth_b[row]))
                covs.append(np.array(f.state_view()[2]))
                t_nees = u.t_s + every_s
        f.drain()
    values, dof = {}, {}
    if errors:
        e, P = np.array(errors), np.array(covs)
        for name, s in _ATTITUDE_BLOCKS.items():
            values[name] = (nees(e[:, s], P[:, s, s]),)
            dof[name] = s.stop - s.start
    return pools.result(values, dof)


def _replay_soc(run: RunData, p, gate, every_s, t_nees) -> Replay:
    f = soc_filter(run, p, gate)
    ns = run.design.sensors
    cov = {
        True: np.array([[ns.battery_voltage.sigma**2]]),
        False: np.array([[ns.battery_current.sigma**2]]),
    }
    pools = _Pools()
    n_packs = run.truth_soc.shape[1]
    next_t = [t_nees] * n_packs
    errors: list[list[float]] = [[] for _ in range(n_packs)]
    variances: list[list[float]] = [[] for _ in range(n_packs)]
    for s in run.battery:
        rec = f.update(
            Measurement.trusted(s.t_s, s.sensor_id, s.value, cov[s.is_voltage], s.t_s, True)
        )
        if not s.is_voltage:
            continue
        pools.add(VOLTAGE, rec)
        if every_s is not None and rec.accepted and rec.nis is not None and s.t_s >= next_t[s.pack]:
            row = run.truth_row(s.t_s)
            if row is not None:
                errors[s.pack].append(run.truth_soc[row, s.pack] - float(f.soc[s.pack]))
                variances[s.pack].append(float(f.soc_sigma[s.pack]) ** 2)
                next_t[s.pack] = s.t_s + every_s
        f.drain()
    values, dof = {}, {}
    if any(errors):
        values["soc"] = tuple(
            np.array(e) ** 2 / np.array(v) for e, v in zip(errors, variances, strict=True) if e
        )
        dof["soc"] = 1
    return pools.result(values, dof)
