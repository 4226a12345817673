"""What run i of a campaign is: its dispersed scenario, its fault and its seed, all from the
i-th child of the master ``SeedSequence`` (so run i is reproducible alone).

Run i's child ``SeedSequence(seed).spawn(runs)[i]`` is spawned in three: ``[0]`` draws the
dispersions, ``[1]`` the fault, ``[2]`` is the seed :func:`simulate` gets. Each figure is drawn
from its own named Generator (sim.seeding.RunSeeds: ``"dispersion:initial_soc"``,
``"fault:onset"``, ...), so adding a dispersion changes no other figure's draw. With
``share_prefix = K`` the runs of a group (indices ``g K`` to ``g K + K - 1``) take the
dispersions and the simulation seed of the group's first run and draw their own fault.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from awareness.campaign.spec import CampaignSpec, Dispersion, FaultChoice
from faults.kinds import KINDS
from faults.spec import FaultSpec
from sim.models import quaternion as Q
from sim.scenario import Scenario, sensors_config, with_overrides
from sim.seeding import RunSeeds

DISPERSION_STREAM, FAULT_STREAM, SIMULATION_STREAM = 0, 1, 2


def run_sequences(master_seed: int, index: int) -> list[np.random.SeedSequence]:
    """The three SeedSequences of run ``index``: ``SeedSequence(master_seed).spawn(n)[index]``
    (for any ``n > index``) spawned in three (dispersions, fault, simulation)."""
    child = np.random.SeedSequence(master_seed, spawn_key=(index,))
    return child.spawn(3)


@dataclass(frozen=True)
class RunPlan:
    """Run ``index`` as sampled: ``group`` (the first index of its prefix group), ``seed``
    (simulate's), ``params`` (each dispersion's draw by column name), ``overrides`` (for
    with_overrides), ``faults`` (the FaultSpecs injected; empty: a fault-free run)."""

    index: int
    group: int
    seed: np.random.SeedSequence
    params: dict[str, float] = field(default_factory=dict)
    overrides: dict[str, Any] = field(default_factory=dict)
    faults: tuple[FaultSpec, ...] = ()

    def scenario(self, base: Scenario) -> Scenario:
        """The run's scenario: ``base`` with the dispersions applied."""
        return with_overrides(base, **self.overrides) if self.overrides else base


def plan_run(spec: CampaignSpec, base: Scenario, index: int) -> RunPlan:
    """Sample run ``index`` of ``spec`` on its base scenario (no simulation)."""
    group = index // spec.share_prefix * spec.share_prefix
    lead = run_sequences(spec.seed, group)
    own = run_sequences(spec.seed, index)
    streams = RunSeeds(lead[DISPERSION_STREAM])
    drawn = [(d, _draw(d, base, streams)) for d in spec.dispersions]
    fault = sample_fault(spec, RunSeeds(own[FAULT_STREAM]))
    return RunPlan(
        index=index,
        group=group,
        seed=lead[SIMULATION_STREAM],
        params=params_of(drawn, base),
        overrides=overrides_of(base, drawn),
        faults=() if fault is None else (fault,),
    )


# --- dispersions --------------------------------------------------------------------------


def sensor_sigma_fields(base: Scenario) -> dict[str, tuple[str, ...]]:
    """Each sensor configuration of the scenario's suite -> its ``sigma*`` noise figures."""
    cfg = sensors_config(base)
    out = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            sig = tuple(g.name for g in dataclasses.fields(value) if g.name.startswith("sigma"))
            if sig:
                out[f.name] = sig
    return out


def _noise_sensors(d: Dispersion, base: Scenario) -> tuple[str, ...]:
    return d.sensors or tuple(sensor_sigma_fields(base))


def draws_of(d: Dispersion, base: Scenario) -> int:
    """How many values dispersion ``d`` draws on ``base``."""
    if d.name in ("initial_rate_rad_s", "initial_attitude_deg"):
        return 3
    if d.name == "sensor_noise_scale":
        return len(_noise_sensors(d, base))
    if d.name == "array_efficiency":
        return len(base.spacecraft.arrays)
    return 1


def _draw(d: Dispersion, base: Scenario, streams: RunSeeds) -> list[float]:
    return [
        float(v)
        for v in d.dist.sample(streams.generator(f"dispersion:{d.name}"), draws_of(d, base))
    ]


def _labels(d: Dispersion, base: Scenario) -> list[str]:
    if d.name in ("initial_rate_rad_s", "initial_attitude_deg"):
        return [f"{d.name}_{a}" for a in "xyz"]
    if d.name == "sensor_noise_scale":
        return [f"{d.name}_{s}" for s in _noise_sensors(d, base)]
    if d.name == "array_efficiency":
        return [f"{d.name}_{a.name}" for a in base.spacecraft.arrays]
    return [d.name]


def params_of(drawn: list[tuple[Dispersion, list[float]]], base: Scenario) -> dict[str, float]:
    """Column name -> value of every draw (``initial_rate_rad_s_x``, ``array_efficiency_wing_1``)."""
    out: dict[str, float] = {}
    for d, values in drawn:
        out.update(zip(_labels(d, base), values, strict=True))
    return out


def _merge(into: dict, top: dict) -> None:
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = v


def overrides_of(base: Scenario, drawn: list[tuple[Dispersion, list[float]]]) -> dict[str, Any]:
    """The with_overrides sections that apply the draws to ``base``."""
    out: dict[str, Any] = {}
    for d, values in drawn:
        _merge(out, _override(d, values, base))
    return out


def _override(d: Dispersion, v: list[float], base: Scenario) -> dict[str, Any]:
    sc, ini = base.spacecraft, base.initial
    if d.name == "initial_soc":
        return {"initial": {"soc": v[0]}}
    if d.name == "initial_rate_rad_s":
        return {"initial": {"omega_b_rad_s": list(v)}}
    if d.name == "initial_attitude_deg":
        q0 = Q.normalize(np.asarray(ini.q_i_b, dtype=float))
        q = Q.normalize(Q.multiply(q0, Q.from_rotvec(np.radians(np.asarray(v)))))
        return {"initial": {"q_i_b": [float(x) for x in q]}}
    if d.name == "sensor_noise_scale":
        cfg = sensors_config(base)
        fields = sensor_sigma_fields(base)
        table: dict[str, dict] = {}
        for s, factor in zip(_noise_sensors(d, base), v, strict=True):
            current = getattr(cfg, s)
            table[s] = {f: getattr(current, f) * factor for f in fields[s]}
        return {"sensors": table}
    if d.name == "inertia_scale":
        return {
            "spacecraft": {
                "wet_mass_kg": sc.wet_mass_kg * v[0],
                "wing_mass_kg": sc.wing_mass_kg * v[0],
            }
        }
    if d.name == "array_efficiency":
        arrays = [
            {**dataclasses.asdict(a), "efficiency": e} for a, e in zip(sc.arrays, v, strict=True)
        ]
        return {"spacecraft": {"arrays": arrays}}
    if d.name == "battery_capacity_wh":
        return {"spacecraft": {"battery": {"capacity_wh": v[0]}}}
    raise AssertionError(f"no override for dispersion {d.name!r}")  # spec validates the names


def apply_dispersion(base: Scenario, drawn: list[tuple[Dispersion, list[float]]]) -> Scenario:
    """``base`` with the draws applied (ScenarioError if it does not validate)."""
    return with_overrides(base, **overrides_of(base, drawn))


# --- faults -------------------------------------------------------------------------------


def sample_fault(spec: CampaignSpec, streams: RunSeeds) -> FaultSpec | None:
    """The run's fault drawn from its fault streams, or None for a fault-free run."""
    if not spec.faults or streams.generator("fault:free").uniform() < spec.fault_free_fraction:
        return None
    w = np.array([c.weight for c in spec.faults])
    c = spec.faults[int(streams.generator("fault:kind").choice(len(w), p=w / w.sum()))]
    table: dict[str, Any] = {
        "id": "f1",
        "kind": c.kind,
        "target": c.targets[int(streams.generator("fault:target").integers(len(c.targets)))],
        "onset": c.onset.sample(streams.generator("fault:onset")),
    }
    if c.magnitude is not None:
        table["magnitude"] = _magnitude(c, streams)
    for key in ("duration", "probability", "ramp"):
        d = getattr(c, key)
        if d is not None:
            table[key] = d.sample(streams.generator(f"fault:{key}"))
    if c.kind == "gyro_axis_failure":
        table["axis"] = c.axes[int(streams.generator("fault:axis").integers(len(c.axes)))]
    return FaultSpec.from_dict(table, "sampled fault")


def _magnitude(c: FaultChoice, streams: RunSeeds) -> float | list[float]:
    """The magnitude: a number, or for a vector kind a vector of the drawn norm, its direction
    uniform on the sphere (or on the circle perpendicular to ``perpendicular_to``)."""
    m = c.magnitude.sample(streams.generator("fault:magnitude"))
    rule = KINDS[c.kind].magnitude
    if rule is None or rule.shape != "vector3":
        return m
    rng = streams.generator("fault:direction")
    if c.perpendicular_to is None:
        u = rng.standard_normal(3)
    else:
        n = np.asarray(c.perpendicular_to) / math.hypot(*c.perpendicular_to)
        a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = a - (a @ n) * n
        e1 /= math.sqrt(float(e1 @ e1))
        e2 = np.cross(n, e1)
        phi = rng.uniform(0.0, 2.0 * math.pi)
        u = math.cos(phi) * e1 + math.sin(phi) * e2
    u = u / math.sqrt(float(u @ u))
    return [float(x) for x in m * u]


def magnitude_of(spec_or_value: Any) -> float | None:
    """A fault's scalar magnitude for binning: the number, a vector's norm, None for none."""
    m = getattr(spec_or_value, "magnitude", spec_or_value)
    if m is None:
        return None
    if isinstance(m, (tuple, list)):
        return float(math.sqrt(sum(float(x) ** 2 for x in m)))
    return float(m)


__all__ = [
    "RunPlan",
    "apply_dispersion",
    "draws_of",
    "magnitude_of",
    "plan_run",
    "run_sequences",
    "sample_fault",
    "sensor_sigma_fields",
]
