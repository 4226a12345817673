"""Campaign specifications (TOML): what a fault-injection campaign samples, validated whole
before any run starts.

A campaign file::

    [campaign]
    name = "smoke"
    scenario = "default"        # or a scenario TOML, relative to this file
    runs = 8
    seed = 2024                 # the master seed: run i draws from its i-th child
    duration = "10min"          # each run's length (seconds, or "90s", "30min", "6h", "1d")
    knowledge = "estimated"     # or "perfect" (no awareness: nothing is detected)
    share_prefix = 1            # runs per group sharing seed and dispersions (see below)

    [overrides]                 # scenario fields for every run (sim.scenario.with_overrides)
    awareness = { false_alarm_rate_per_h = 0.01 }

    [dispersions]               # each a distribution (see Distribution)
    initial_soc = { dist = "uniform", low = 0.7, high = 0.95 }
    battery_capacity_wh = { dist = "normal", mean = 40.0, sigma = 1.0 }

    [faults]
    fault_free_fraction = 0.25
    onset = { dist = "uniform", low = "2min", high = "5min" }
    [[faults.kinds]]
    kind = "wheel_friction"
    weight = 1.0
    targets = ["wheel_1", "wheel_2"]   # default: every component the kind applies to
    magnitude = { dist = "loguniform", low = 2e-7, high = 1e-5 }

    [stop]                      # optional: stop when every probability's CI is this narrow
    ci_width = 0.2
    min_runs = 20

    [report]
    magnitude_bins = 3
    confidence = 0.95

Distributions: a number (or a duration string) is fixed; a table names ``dist``:
``fixed`` (value), ``uniform`` (low, high), ``loguniform`` (low, high > 0), ``normal`` (mean,
sigma; optional low, high truncate it), ``lognormal`` (median, sigma of the log), ``choice``
(values, optional weights).

Dispersions (:data:`DISPERSIONS`), each applied through :func:`sim.scenario.with_overrides`
(the scenario has one set of figures, so the design the flight software flies on follows
the dispersed figures too):

* ``initial_soc``: ``initial.soc`` [-];
* ``initial_rate_rad_s``: each axis of ``initial.omega_b_rad_s`` [rad/s], drawn apart;
* ``initial_attitude_deg``: each body-axis component of a rotation vector [deg] applied to
  ``initial.q_i_b`` (``q_i_b (x) exp(phi)``);
* ``sensor_noise_scale``: a factor [-] on every ``sigma*`` figure of each sensor in its
  ``sensors`` list (default: every sensor), one draw per sensor;
* ``inertia_scale``: a factor [-] on ``spacecraft.wet_mass_kg`` and ``wing_mass_kg`` (the
  scenario has no inertia field: the mass properties are built from the masses and the
  geometry, so at the same geometry the inertia about the centre of mass scales by it);
* ``array_efficiency``: each array's ``efficiency`` [-], drawn apart;
* ``battery_capacity_wh``: ``spacecraft.battery.capacity_wh`` [Wh].

``share_prefix = K``: runs come in groups of K consecutive indices sharing the scenario's
dispersions and the simulation seed (those of the group's first run), each drawing its own
fault; on knowledge that can be forked (``perfect``, or ``estimated`` with the awareness
off) the engine simulates the group's fault-free prefix once and forks it at each onset
(awareness.campaign.engine), with the same bits as running each from the start.

Every error is a :class:`CampaignSpecError` (an InputError) naming the dotted field:
``faults.kinds[1].magnitude.high: must be in [0, 1] (fraction) for kind 'array_string_loss',
got 1.5``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import special

from faults.kinds import KINDS
from faults.spec import FaultSpec, FaultSpecError
from sim.errors import InputError
from sim.scenario import (
    Scenario,
    ScenarioError,
    default_scenario,
    load_scenario,
    parse_duration_s,
    with_overrides,
)


class CampaignSpecError(InputError):
    """A campaign specification is malformed or does not fit its scenario."""


# --- distributions ------------------------------------------------------------------------

#: Parameters of each distribution (required, optional).
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "fixed": (("value",), ()),
    "uniform": (("low", "high"), ()),
    "loguniform": (("low", "high"), ()),
    "normal": (("mean", "sigma"), ("low", "high")),
    "lognormal": (("median", "sigma"), ()),
    "choice": (("values",), ("weights",)),
}


def _number(value: Any, where: str, duration: bool = False) -> float:
    """A finite number (or, where ``duration``, a duration string such as "5min") [s]."""
    if duration and isinstance(value, str):
        try:
            return parse_duration_s(value, where)
        except ScenarioError as exc:
            raise CampaignSpecError(str(exc)) from None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CampaignSpecError(f"{where}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise CampaignSpecError(f"{where}: must be finite, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Distribution:
    """One sampled figure: ``kind`` (a key of :data:`DISTRIBUTIONS`) and its parameters, in
    the figure's own unit (seconds for times)."""

    kind: str
    params: tuple[tuple[str, Any], ...]

    @property
    def p(self) -> dict[str, Any]:
        return dict(self.params)

    def sample(self, rng: np.random.Generator, size: int | None = None) -> Any:
        """Draw one value (``size=None``) or ``size`` values from ``rng``."""
        p, n = self.p, 1 if size is None else size
        if self.kind == "fixed":
            x = np.full(n, p["value"], dtype=float)
        elif self.kind == "uniform":
            x = rng.uniform(p["low"], p["high"], n)
        elif self.kind == "loguniform":
            x = np.exp(rng.uniform(math.log(p["low"]), math.log(p["high"]), n))
        elif self.kind == "normal":
            x = self._truncated_normal(rng, n)
        elif self.kind == "lognormal":
            x = p["median"] * np.exp(p["sigma"] * rng.standard_normal(n))
        else:  # choice
            values = list(p["values"])
            w = p.get("weights")
            prob = None if w is None else np.asarray(w, float) / float(np.sum(w))
            picks = rng.choice(len(values), size=n, p=prob)
            out = [values[int(k)] for k in picks]
            return out[0] if size is None else out
        return float(x[0]) if size is None else [float(v) for v in x]

    def _truncated_normal(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """A normal, truncated to [low, high] where given, by its inverse CDF (one uniform
        draw per value, so the stream does not depend on rejections)."""
        p = self.p
        mean, sigma = p["mean"], p["sigma"]
        if sigma == 0.0:
            return np.full(n, mean)
        lo = special.ndtr((p.get("low", -math.inf) - mean) / sigma)
        hi = special.ndtr((p.get("high", math.inf) - mean) / sigma)
        return mean + sigma * special.ndtri(lo + (hi - lo) * rng.uniform(size=n))

    def support(self) -> tuple[float, float]:
        """The smallest and largest value it can give (infinite for an untruncated normal)."""
        p = self.p
        if self.kind == "fixed":
            return p["value"], p["value"]
        if self.kind in ("uniform", "loguniform"):
            return p["low"], p["high"]
        if self.kind == "normal":
            if p["sigma"] == 0.0:
                return p["mean"], p["mean"]
            return p.get("low", -math.inf), p.get("high", math.inf)
        if self.kind == "lognormal":
            return (0.0, math.inf) if p["sigma"] > 0 else (p["median"], p["median"])
        values = [v for v in p["values"] if isinstance(v, (int, float))]
        return (min(values), max(values)) if values else (math.nan, math.nan)

    def probes(self) -> list[tuple[str, float]]:
        """Values to validate the figure with, each with the parameter it comes from: the
        finite ends of the support, or the centre of an unbounded one."""
        p = self.p
        if self.kind == "choice":
            return [(f"values[{k}]", v) for k, v in enumerate(p["values"])]
        lo, hi = self.support()
        centre = {"normal": "mean", "lognormal": "median"}.get(self.kind, "value")
        out = []
        for name, v in (("low", lo), ("high", hi)):
            if math.isfinite(v):
                out.append((name if self.kind != "fixed" else "value", v))
        if not out or (self.kind in ("normal", "lognormal") and len(out) < 2):
            out.append((centre, p[centre]))
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "dist": self.kind,
            **{k: list(v) if isinstance(v, tuple) else v for k, v in self.params},
        }


def parse_distribution(value: Any, where: str, duration: bool = False) -> Distribution:
    """A :class:`Distribution` from a number, a duration string (``duration``) or a table."""
    if not isinstance(value, Mapping):
        return Distribution("fixed", (("value", _number(value, where, duration)),))
    kind = value.get("dist")
    if kind not in DISTRIBUTIONS:
        raise CampaignSpecError(
            f"{where}.dist: must be one of {sorted(DISTRIBUTIONS)}, got {kind!r}"
        )
    required, optional = DISTRIBUTIONS[kind]
    unknown = sorted(set(value) - {"dist", *required, *optional})
    if unknown:
        raise CampaignSpecError(
            f"{where}: unknown field(s) {unknown} for dist {kind!r}; allowed: "
            f"{['dist', *required, *optional]}"
        )
    for key in required:
        if key not in value:
            raise CampaignSpecError(f"{where}.{key}: required for dist {kind!r}")
    if kind == "choice":
        return Distribution(kind, _choice_params(value, where))
    params = {
        k: _number(value[k], f"{where}.{k}", duration) for k in (*required, *optional) if k in value
    }
    _check_params(kind, params, where)
    return Distribution(kind, tuple(params.items()))


def _check_params(kind: str, p: dict[str, float], where: str) -> None:
    if kind in ("uniform", "loguniform") or ("low" in p and "high" in p):
        if p["high"] < p["low"]:
            raise CampaignSpecError(
                f"{where}.high: must be >= low ({p['low']:g}), got {p['high']:g}"
            )
    if kind == "loguniform" and p["low"] <= 0.0:
        raise CampaignSpecError(f"{where}.low: must be > 0 for a loguniform, got {p['low']:g}")
    if kind in ("normal", "lognormal") and p["sigma"] < 0.0:
        raise CampaignSpecError(f"{where}.sigma: must be >= 0, got {p['sigma']:g}")
    if kind == "lognormal" and p["median"] <= 0.0:
        raise CampaignSpecError(f"{where}.median: must be > 0, got {p['median']:g}")


def _choice_params(value: Mapping, where: str) -> tuple[tuple[str, Any], ...]:
    values = value["values"]
    if not isinstance(values, list) or not values:
        raise CampaignSpecError(f"{where}.values: expected a non-empty list, got {values!r}")
    params: list[tuple[str, Any]] = [("values", tuple(values))]
    if "weights" in value:
        w = value["weights"]
        if not isinstance(w, list) or len(w) != len(values):
            raise CampaignSpecError(
                f"{where}.weights: expected {len(values)} numbers (one per value), got {w!r}"
            )
        weights = tuple(_number(x, f"{where}.weights[{k}]") for k, x in enumerate(w))
        if any(x < 0 for x in weights) or sum(weights) <= 0:
            raise CampaignSpecError(f"{where}.weights: must be >= 0 with a positive sum, got {w!r}")
        params.append(("weights", weights))
    return tuple(params)


# --- the spec -----------------------------------------------------------------------------

#: The dispersions a campaign may sample: name -> (unit, what it sets).
DISPERSIONS: dict[str, tuple[str, str]] = {
    "initial_soc": ("-", "initial.soc"),
    "initial_rate_rad_s": ("rad/s", "initial.omega_b_rad_s, each axis"),
    "initial_attitude_deg": ("deg", "a rotation vector (body axes) applied to initial.q_i_b"),
    "sensor_noise_scale": ("-", "every sigma* figure of each listed sensor, one draw each"),
    "inertia_scale": ("-", "spacecraft.wet_mass_kg and wing_mass_kg (inertia at fixed geometry)"),
    "array_efficiency": ("-", "spacecraft.arrays[*].efficiency, each array"),
    "battery_capacity_wh": ("Wh", "spacecraft.battery.capacity_wh"),
}

KNOWLEDGE = ("estimated", "perfect")


@dataclass(frozen=True)
class Dispersion:
    """One dispersion of :data:`DISPERSIONS`; ``sensors``: for ``sensor_noise_scale``."""

    name: str
    dist: Distribution
    sensors: tuple[str, ...] = ()


@dataclass(frozen=True)
class FaultChoice:
    """One entry of ``[[faults.kinds]]``: a kind with its weight, targets and the
    distributions of its onset [s], magnitude (kind units; for a vector kind, the norm),
    duration [s] (None: permanent) and extra parameters."""

    kind: str
    weight: float
    targets: tuple[str, ...]
    onset: Distribution
    magnitude: Distribution | None = None
    duration: Distribution | None = None
    probability: Distribution | None = None
    ramp: Distribution | None = None
    axes: tuple[int, ...] = (0, 1, 2)
    perpendicular_to: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class StopRule:
    """Stop once every reported probability's confidence interval (at ``confidence``) is
    narrower than ``ci_width``, after at least ``min_runs`` runs."""

    ci_width: float
    confidence: float = 0.95
    min_runs: int = 10


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign (module docstring). ``duration_s`` [s]; ``base_dir``: where a
    relative ``scenario`` path is read from."""

    name: str
    scenario: str
    runs: int
    seed: int
    duration_s: float
    knowledge: str = "estimated"
    share_prefix: int = 1
    overrides: dict = field(default_factory=dict)
    dispersions: tuple[Dispersion, ...] = ()
    fault_free_fraction: float = 0.0
    faults: tuple[FaultChoice, ...] = ()
    stop: StopRule | None = None
    magnitude_bins: int = 3
    confidence: float = 0.95
    base_dir: str = "."

    def with_changes(self, **changes: Any) -> CampaignSpec:
        """A copy with some fields replaced (``runs``, ``duration_s`` from the command line)."""
        return dataclasses.replace(self, **changes)

    def identity(self) -> dict[str, Any]:
        """What a run's result depends on (not ``runs``, the stopping rule or the report's
        settings, which a resumed campaign may change): hashed into the manifest's header."""
        from awareness.harness.record import json_safe

        d = json_safe(dataclasses.asdict(self))
        for key in ("runs", "stop", "magnitude_bins", "confidence", "base_dir", "name"):
            d.pop(key, None)
        return d


SECTIONS = ("campaign", "overrides", "dispersions", "faults", "stop", "report")
CAMPAIGN_KEYS = ("name", "scenario", "runs", "seed", "duration", "knowledge", "share_prefix")


def _table(value: Any, where: str) -> Mapping:
    if not isinstance(value, Mapping):
        raise CampaignSpecError(f"{where}: expected a table, got {value!r}")
    return value


def _keys(table: Mapping, allowed: tuple[str, ...], where: str) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise CampaignSpecError(f"{where}: unknown field(s) {unknown}; allowed: {list(allowed)}")


def _int(value: Any, where: str, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise CampaignSpecError(f"{where}: expected a whole number >= {lo}, got {value!r}")
    return value


def _fraction(value: Any, where: str) -> float:
    x = _number(value, where)
    if not 0.0 <= x <= 1.0:
        raise CampaignSpecError(f"{where}: must be in [0, 1], got {value!r}")
    return x


def spec_from_dict(table: Mapping, base_dir: str | Path = ".") -> CampaignSpec:
    """Validate a campaign given as nested dicts (as tomllib returns); nothing is simulated.
    The scenario is loaded and the faults' targets checked against its components."""
    _table(table, "campaign file")
    _keys(table, SECTIONS, "campaign file")
    c = _table(table.get("campaign", {}), "campaign")
    _keys(c, CAMPAIGN_KEYS, "campaign")
    for key in ("runs", "seed", "duration"):
        if key not in c:
            raise CampaignSpecError(f"campaign.{key}: required field is missing")
    duration_s = _number(c["duration"], "campaign.duration", duration=True)
    if duration_s <= 0.0:
        raise CampaignSpecError(f"campaign.duration: must be > 0, got {c['duration']!r}")
    knowledge = c.get("knowledge", "estimated")
    if knowledge not in KNOWLEDGE:
        raise CampaignSpecError(
            f"campaign.knowledge: must be one of {list(KNOWLEDGE)}, got {knowledge!r}"
        )
    scenario = c.get("scenario", "default")
    if not isinstance(scenario, str) or not scenario:
        raise CampaignSpecError(
            f"campaign.scenario: expected 'default' or a path, got {scenario!r}"
        )
    name = c.get("name", "campaign")
    if not isinstance(name, str) or not name:
        raise CampaignSpecError(f"campaign.name: expected a non-empty string, got {name!r}")
    overrides = dict(_table(table.get("overrides", {}), "overrides"))
    report = _table(table.get("report", {}), "report")
    _keys(report, ("magnitude_bins", "confidence"), "report")
    spec = CampaignSpec(
        name=name,
        scenario=scenario,
        runs=_int(c["runs"], "campaign.runs", 1),
        seed=_int(c["seed"], "campaign.seed", 0),
        duration_s=duration_s,
        knowledge=knowledge,
        share_prefix=_int(c.get("share_prefix", 1), "campaign.share_prefix", 1),
        overrides=overrides,
        dispersions=_dispersions(table.get("dispersions", {})),
        stop=_stop(table["stop"]) if "stop" in table else None,
        magnitude_bins=_int(report.get("magnitude_bins", 3), "report.magnitude_bins", 1),
        confidence=_confidence(report.get("confidence", 0.95), "report.confidence"),
        base_dir=str(base_dir),
    )
    base = resolve_scenario(spec)
    fault_free, choices = _faults(table.get("faults", {}), base, duration_s)
    spec = spec.with_changes(fault_free_fraction=fault_free, faults=choices)
    _check_dispersions(spec, base)
    return spec


def _confidence(value: Any, where: str) -> float:
    x = _number(value, where)
    if not 0.0 < x < 1.0:
        raise CampaignSpecError(f"{where}: must be in (0, 1), got {value!r}")
    return x


def _stop(value: Any) -> StopRule:
    t = _table(value, "stop")
    _keys(t, ("ci_width", "confidence", "min_runs"), "stop")
    if "ci_width" not in t:
        raise CampaignSpecError("stop.ci_width: required field is missing")
    width = _number(t["ci_width"], "stop.ci_width")
    if not 0.0 < width <= 1.0:
        raise CampaignSpecError(f"stop.ci_width: must be in (0, 1], got {t['ci_width']!r}")
    return StopRule(
        width,
        _confidence(t.get("confidence", 0.95), "stop.confidence"),
        _int(t.get("min_runs", 10), "stop.min_runs", 1),
    )


def _dispersions(value: Any) -> tuple[Dispersion, ...]:
    t = _table(value, "dispersions")
    _keys(t, tuple(DISPERSIONS), "dispersions")
    out = []
    for name in DISPERSIONS:  # a fixed order: the file's order changes nothing
        if name not in t:
            continue
        where = f"dispersions.{name}"
        entry = t[name]
        sensors: tuple[str, ...] = ()
        if name == "sensor_noise_scale" and isinstance(entry, Mapping) and "sensors" in entry:
            entry = dict(entry)
            listed = entry.pop("sensors")
            if not isinstance(listed, list) or not all(isinstance(s, str) for s in listed):
                raise CampaignSpecError(
                    f"{where}.sensors: expected a list of sensor names, got {listed!r}"
                )
            sensors = tuple(listed)
        out.append(Dispersion(name, parse_distribution(entry, where), sensors))
    return tuple(out)


FAULT_KEYS = ("fault_free_fraction", "onset", "kinds")
KIND_KEYS = (
    "kind", "weight", "targets", "onset", "magnitude", "duration", "probability", "ramp",
    "axis", "perpendicular_to",
)  # fmt: skip


def _faults(
    value: Any, scenario: Scenario, duration_s: float
) -> tuple[float, tuple[FaultChoice, ...]]:
    t = _table(value, "faults")
    _keys(t, FAULT_KEYS, "faults")
    kinds = t.get("kinds", [])
    if not isinstance(kinds, list):
        raise CampaignSpecError("faults.kinds: expected an array of tables ([[faults.kinds]])")
    fault_free = _fraction(
        t.get("fault_free_fraction", 0.0 if kinds else 1.0), "faults.fault_free_fraction"
    )
    if not kinds and fault_free < 1.0:
        raise CampaignSpecError(
            "faults.kinds: no fault kind given, so every run is fault-free; add [[faults.kinds]] "
            "or set faults.fault_free_fraction = 1"
        )
    onset = parse_distribution(t["onset"], "faults.onset", duration=True) if "onset" in t else None
    components = _components(scenario)
    return fault_free, tuple(
        _fault_choice(k, entry, onset, components, duration_s) for k, entry in enumerate(kinds)
    )


def _components(scenario: Scenario) -> dict[str, str]:
    """Name -> kind of every component of the scenario's World and sensor suite."""
    from sim.scenario import sensors_config
    from sim.seeding import RunSeeds
    from sim.sensors import SensorSuite
    from sim.world import World

    world = World(scenario)
    suite = SensorSuite(sensors_config(scenario), RunSeeds(0), scenario.steps.attitude_s)
    return {n: c.kind for n, c in {**world.components, **suite.components}.items()}


def _fault_choice(
    k: int, entry: Any, onset: Distribution | None, components: dict[str, str], duration_s: float
) -> FaultChoice:
    from faults.injector import applies

    where = f"faults.kinds[{k}]"
    e = _table(entry, where)
    _keys(e, KIND_KEYS, where)
    kind = e.get("kind")
    if kind not in KINDS:
        _probe({"target": "x", "kind": kind, "onset": 0.0}, where)  # faults.spec's message
    fk = KINDS[kind]
    applicable = sorted(n for n, ck in components.items() if applies(fk, ck))
    targets = e.get("targets", applicable)
    if not isinstance(targets, list) or not targets:
        raise CampaignSpecError(
            f"{where}.targets: expected a non-empty list of names, got {targets!r}"
        )
    for j, name in enumerate(targets):
        if name not in applicable:
            raise CampaignSpecError(
                f"{where}.targets[{j}]: {name!r} is not a component kind {kind!r} applies to; "
                f"it applies to {applicable}"
            )
    weight = _number(e.get("weight", 1.0), f"{where}.weight")
    if weight <= 0:
        raise CampaignSpecError(f"{where}.weight: must be > 0, got {weight:g}")
    if "onset" in e:
        onset = parse_distribution(e["onset"], f"{where}.onset", duration=True)
    if onset is None:
        raise CampaignSpecError(f"{where}.onset: required (here or as faults.onset)")
    ow = f"{where}.onset" if "onset" in e else "faults.onset"
    lo, hi = onset.support()
    if lo < 0.0 or not hi < duration_s:
        raise CampaignSpecError(
            f"{ow}: every onset must be in [0, {duration_s:g}) s (campaign.duration), "
            f"this one can be anywhere in [{lo:g}, {hi:g}] s"
        )
    dists = {
        key: parse_distribution(e[key], f"{where}.{key}", duration=key in ("duration", "ramp"))
        for key in ("magnitude", "duration", "probability", "ramp")
        if key in e
    }
    choice = FaultChoice(
        kind, weight, tuple(targets), onset, **dists, axes=_axes(e, where),
        perpendicular_to=_perpendicular(e, where, fk.magnitude),
    )  # fmt: skip
    _check_fault_values(choice, where)
    return choice


def _axes(e: Mapping, where: str) -> tuple[int, ...]:
    axes = e.get("axis", [0, 1, 2])
    axes = [axes] if isinstance(axes, int) and not isinstance(axes, bool) else axes
    if (
        not isinstance(axes, list)
        or not axes
        or any(a not in (0, 1, 2) or isinstance(a, bool) for a in axes)
    ):
        raise CampaignSpecError(
            f"{where}.axis: expected 0, 1, 2 or a list of them, got {e.get('axis')!r}"
        )
    return tuple(axes)


def _perpendicular(e: Mapping, where: str, rule) -> tuple[float, float, float] | None:
    if "perpendicular_to" not in e:
        return None
    v = e["perpendicular_to"]
    if rule is None or rule.shape != "vector3":
        raise CampaignSpecError(
            f"{where}.perpendicular_to: only for a kind with a 3-vector magnitude"
        )
    if not isinstance(v, list) or len(v) != 3:
        raise CampaignSpecError(f"{where}.perpendicular_to: expected 3 numbers, got {v!r}")
    xs = tuple(_number(x, f"{where}.perpendicular_to[{j}]") for j, x in enumerate(v))
    if math.hypot(*xs) < 1e-9:
        raise CampaignSpecError(f"{where}.perpendicular_to: must not be the zero vector")
    return xs  # type: ignore[return-value]


def _probe(table: dict, where: str, rename: tuple[str, str] | None = None) -> FaultSpec:
    """faults.spec's validation of one fault table at path ``where``; ``rename``: (prefix,
    replacement) of the message (``faults.kinds[1].magnitude`` -> ``...magnitude.high``)."""
    try:
        return FaultSpec.from_dict(table, where, default_id="probe")
    except FaultSpecError as exc:
        msg = str(exc)
        if rename is not None and msg.startswith(rename[0]):
            msg = rename[1] + msg[len(rename[0]) :]
        raise CampaignSpecError(msg) from None


def _check_fault_values(c: FaultChoice, where: str) -> None:
    """Every parameter at the ends of its distribution makes a valid FaultSpec (faults.spec's
    checks, named by the parameter: ``faults.kinds[1].magnitude.high: ...``)."""
    rule = KINDS[c.kind].magnitude
    base: dict[str, Any] = {"target": c.targets[0], "kind": c.kind, "onset": 0.0}
    if c.kind == "gyro_axis_failure":
        base["axis"] = c.axes[0]
    if rule is None and c.magnitude is not None:
        _probe({**base, "magnitude": 1.0}, where)  # "takes no magnitude"
    for key in ("probability", "ramp", "duration"):
        d = getattr(c, key)
        if d is not None:
            base[key] = d.probes()[0][1]
    if rule is not None and c.magnitude is None:
        _probe(base, where)  # "magnitude: required for kind ..."
    for key in ("magnitude", "probability", "ramp", "duration"):
        d = getattr(c, key)
        if d is None:
            continue
        for param, v in d.probes():
            value: Any = v
            if key == "magnitude" and rule is not None and rule.shape == "vector3":
                value = [float(v), 0.0, 0.0]  # the norm along one axis
            name = f"{where}.{key}"
            _probe(
                {**base, key: value},
                where,
                None if d.kind == "fixed" else (name, f"{name}.{param}"),
            )


def _check_dispersions(spec: CampaignSpec, base: Scenario) -> None:
    """Each dispersion at the ends of its distribution gives a scenario that validates."""
    from awareness.campaign.sampling import apply_dispersion, sensor_sigma_fields

    for d in spec.dispersions:
        where = f"dispersions.{d.name}"
        if d.name == "sensor_noise_scale":
            known = sensor_sigma_fields(base)
            for j, s in enumerate(d.sensors):
                if s not in known:
                    raise CampaignSpecError(
                        f"{where}.sensors[{j}]: no sensor {s!r} with noise figures; sensors: {sorted(known)}"
                    )
        for param, v in d.dist.probes():
            if not isinstance(v, (int, float)):
                raise CampaignSpecError(f"{where}.{param}: expected a number, got {v!r}")
            try:
                apply_dispersion(base, [(d, _constant(d, base, float(v)))])
            except ScenarioError as exc:
                at = f"{where}.{param}" if d.dist.kind != "fixed" else where
                raise CampaignSpecError(
                    f"{at}: {v:g} gives a scenario that does not validate ({exc})"
                ) from None


def _constant(d: Dispersion, base: Scenario, v: float) -> list[float]:
    from awareness.campaign.sampling import draws_of

    return [v] * draws_of(d, base)


def resolve_scenario(spec: CampaignSpec) -> Scenario:
    """The campaign's base scenario: ``default`` or the file (relative to the spec's
    directory), with ``[overrides]`` applied; errors name ``campaign.scenario`` or
    ``overrides.<field>``."""
    if spec.scenario == "default":
        scenario = default_scenario()
    else:
        path = Path(spec.scenario)
        path = path if path.is_absolute() else Path(spec.base_dir) / path
        try:
            scenario = load_scenario(path)
        except ScenarioError as exc:
            raise CampaignSpecError(f"campaign.scenario: {exc}") from None
    if spec.overrides:
        try:
            scenario = with_overrides(scenario, **spec.overrides)
        except ScenarioError as exc:
            raise CampaignSpecError(
                f"overrides.{exc}"
                if not str(exc).startswith("unknown section")
                else f"overrides: {exc}"
            ) from None
    return scenario


def load_campaign(path: str | Path, *, duration: str | float | None = None) -> CampaignSpec:
    """Read and validate a campaign TOML file (module docstring); ``duration`` (seconds or a
    string like "6h") replaces ``campaign.duration`` before the validation, so that the
    onsets are checked against it."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise CampaignSpecError(
            f"cannot read campaign file {path}: {exc.strerror or exc}"
        ) from None
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CampaignSpecError(f"{path}: not valid TOML: {exc}") from None
    if duration is not None and isinstance(table.get("campaign"), dict):
        table["campaign"]["duration"] = duration
    return spec_from_dict(table, base_dir=path.resolve().parent)


__all__ = [
    "DISPERSIONS",
    "DISTRIBUTIONS",
    "CampaignSpec",
    "CampaignSpecError",
    "Dispersion",
    "Distribution",
    "FaultChoice",
    "StopRule",
    "load_campaign",
    "parse_distribution",
    "resolve_scenario",
    "spec_from_dict",
]
