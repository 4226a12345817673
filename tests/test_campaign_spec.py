"""Campaign specs and sampling: every bad field is named before anything runs; run i is drawn
from the i-th child of the master SeedSequence, so it is the same alone as in the whole."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from awareness.campaign.sampling import plan_run, run_sequences
from awareness.campaign.spec import (
    CampaignSpecError,
    Distribution,
    load_campaign,
    parse_distribution,
    resolve_scenario,
    spec_from_dict,
)
from sim.errors import InputError
from sim.scenario import design_of

BASE = {
    "campaign": {"name": "t", "runs": 10, "seed": 7, "duration": "10min"},
    "dispersions": {
        "initial_soc": {"dist": "uniform", "low": 0.7, "high": 0.9},
        "battery_capacity_wh": {
            "dist": "normal",
            "mean": 40.0,
            "sigma": 1.0,
            "low": 36.0,
            "high": 44.0,
        },
    },
    "faults": {
        "fault_free_fraction": 0.2,
        "onset": {"dist": "uniform", "low": "1min", "high": "5min"},
        "kinds": [
            {"kind": "wheel_failure", "targets": ["wheel_1", "wheel_2"]},
            {
                "kind": "array_string_loss",
                "magnitude": {"dist": "uniform", "low": 0.3, "high": 0.8},
            },
        ],
    },
}


def _with(path: str, value, base=BASE) -> dict:
    """BASE with the field at ``path`` ("a.b[1].c") set to ``value`` (None: deleted)."""
    t = copy.deepcopy(base)
    node, keys = t, path.replace("[", ".[").split(".")
    for k in keys[:-1]:
        node = node[int(k[1:-1])] if k.startswith("[") else node.setdefault(k, {})
    last = keys[-1]
    if value is None:
        del node[last]
    else:
        node[last] = value
    return t


@pytest.fixture(scope="module")
def spec():
    return spec_from_dict(BASE)


@pytest.fixture(scope="module")
def base(spec):
    return resolve_scenario(spec)


BAD = [
    ("campaign.runs", None, "campaign.runs: required field is missing"),
    ("campaign.runs", 0, "campaign.runs: expected a whole number >= 1"),
    ("campaign.seed", -1, "campaign.seed: expected a whole number >= 0"),
    ("campaign.duration", "ten minutes", "campaign.duration: expected seconds"),
    ("campaign.knowledge", "psychic", "campaign.knowledge: must be one of"),
    ("campaign.scenario", "/no/such.toml", "campaign.scenario: cannot read scenario file"),
    ("campaign.colour", "red", "campaign: unknown field(s) ['colour']"),
    ("overrides.awareness", {"enabled": "yes"}, "overrides.awareness.enabled: expected true or false"),
    ("dispersions.initial_soc.high", 1.5, "dispersions.initial_soc.high: 1.5 gives a scenario that does not validate"),
    ("dispersions.initial_soc.dist", "gaussian", "dispersions.initial_soc.dist: must be one of"),
    ("dispersions.initial_soc.low", None, "dispersions.initial_soc.low: required for dist 'uniform'"),
    ("dispersions.initial_soc", {"dist": "loguniform", "low": 0.0, "high": 1.0}, "dispersions.initial_soc.low: must be > 0"),
    ("dispersions.battery_capacity_wh.sigma", -1.0, "dispersions.battery_capacity_wh.sigma: must be >= 0"),
    ("dispersions.mass", 1.0, "dispersions: unknown field(s) ['mass']"),
    ("dispersions.sensor_noise_scale", {"dist": "fixed", "value": 1.1, "sensors": ["gyroscope"]},
     "dispersions.sensor_noise_scale.sensors[0]: no sensor 'gyroscope'"),
    ("faults.fault_free_fraction", 1.5, "faults.fault_free_fraction: must be in [0, 1]"),
    ("faults.onset.high", "20min", "faults.onset: every onset must be in [0, 600) s"),
    ("faults.kinds[0].kind", "wheel_fail", "faults.kinds[0].kind: unknown fault kind 'wheel_fail' (did you mean 'wheel_failure'?)"),
    ("faults.kinds[0].targets", ["wheel_1", "wheel_9"], "faults.kinds[0].targets[1]: 'wheel_9' is not a component"),
    ("faults.kinds[0].targets", ["gyro"], "faults.kinds[0].targets[0]: 'gyro' is not a component kind 'wheel_failure' applies to"),
    ("faults.kinds[0].weight", 0, "faults.kinds[0].weight: must be > 0"),
    ("faults.kinds[0].magnitude", 0.5, "faults.kinds[0].magnitude: kind 'wheel_failure' takes no magnitude"),
    ("faults.kinds[1].magnitude.high", 1.5, "faults.kinds[1].magnitude.high: must be in [0, 1] (fraction) for kind 'array_string_loss', got 1.5"),
    ("faults.kinds[1].magnitude", None, "faults.kinds[1].magnitude: required for kind 'array_string_loss'"),
    ("faults.kinds[1].ramp", "10min", "faults.kinds[1].ramp: not a parameter of kind 'array_string_loss'"),
    ("faults.kinds[0].axis", 3, "faults.kinds[0].axis: expected 0, 1, 2"),
    ("stop", {"ci_width": 2.0}, "stop.ci_width: must be in (0, 1]"),
    ("report", {"bins": 3}, "report: unknown field(s) ['bins']"),
]  # fmt: skip


@pytest.mark.parametrize(("path", "value", "message"), BAD, ids=[b[0] for b in BAD])
def test_a_bad_field_is_named(path, value, message):
    with pytest.raises(CampaignSpecError) as info:
        spec_from_dict(_with(path, value))
    assert message in str(info.value)
    assert isinstance(info.value, InputError)  # the one type the CLI catches


def test_the_example_campaigns_validate():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "examples" / "campaigns"
    smoke = load_campaign(root / "smoke.toml")
    held = load_campaign(root / "held_in.toml")
    assert smoke.runs >= 4 and smoke.duration_s <= 600.0
    kinds = {c.kind for c in held.faults}
    assert kinds == {
        "gyro_bias_jump", "gyro_axis_failure", "misalignment", "loss_of_track",
        "array_string_loss", "wheel_failure", "wheel_friction", "battery_cell_short",
    }  # fmt: skip
    assert held.stop is not None and held.fault_free_fraction > 0


def test_a_file_that_is_not_toml_is_named(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[campaign\nruns = 3")
    with pytest.raises(CampaignSpecError, match="bad.toml: not valid TOML"):
        load_campaign(bad)
    with pytest.raises(CampaignSpecError, match="cannot read campaign file"):
        load_campaign(tmp_path / "none.toml")


def test_a_duration_given_on_the_command_line_is_checked_against_the_onsets(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(
        '[campaign]\nruns = 2\nseed = 1\nduration = "10min"\n'
        '[faults]\nonset = { dist = "uniform", low = "1min", high = "5min" }\n'
        '[[faults.kinds]]\nkind = "wheel_failure"\n'
    )
    assert load_campaign(path).duration_s == 600.0
    assert load_campaign(path, duration="1h").duration_s == 3600.0
    with pytest.raises(
        CampaignSpecError, match=r"faults.onset: every onset must be in \[0, 120\) s"
    ):
        load_campaign(path, duration="2min")


def test_run_i_comes_from_the_ith_child_of_the_master_seed():
    children = np.random.SeedSequence(7).spawn(12)
    for i in (0, 5, 11):
        mine = run_sequences(7, i)
        theirs = children[i].spawn(3)
        for a, b in zip(mine, theirs, strict=True):
            assert a.spawn_key == b.spawn_key and a.entropy == b.entropy
            assert np.array_equal(a.generate_state(4), b.generate_state(4))


def test_run_5_alone_is_run_5_of_the_whole(spec, base):
    whole = [plan_run(spec, base, i) for i in range(spec.runs)]
    alone = plan_run(spec, base, 5)
    w = whole[5]
    assert alone.params == w.params and alone.faults == w.faults and alone.overrides == w.overrides
    assert alone.seed.spawn_key == w.seed.spawn_key == (5, 2)
    # the runs differ from each other, and some are fault-free
    assert len({tuple(p.params.values()) for p in whole}) == spec.runs
    assert any(not p.faults for p in whole) and any(p.faults for p in whole)
    for p in whole:
        if p.faults:
            f = p.faults[0]
            assert 60.0 <= f.onset_s <= 300.0
            assert f.kind != "array_string_loss" or 0.3 <= f.magnitude <= 0.8
            assert f.kind != "wheel_failure" or f.target in ("wheel_1", "wheel_2")
        assert 0.7 <= p.params["initial_soc"] <= 0.9
        assert 36.0 <= p.params["battery_capacity_wh"] <= 44.0


def test_adding_a_dispersion_changes_no_other_draw(spec, base):
    more = spec_from_dict(
        _with("dispersions.inertia_scale", {"dist": "normal", "mean": 1.0, "sigma": 0.02})
    )
    a, b = plan_run(spec, base, 3), plan_run(more, resolve_scenario(more), 3)
    assert {k: b.params[k] for k in a.params} == a.params
    assert a.faults == b.faults and "inertia_scale" in b.params


def test_a_prefix_group_shares_dispersions_and_seed_not_faults(base):
    spec = spec_from_dict(_with("campaign.share_prefix", 3))
    plans = [plan_run(spec, base, i) for i in range(6)]
    for g in (0, 3):
        group = plans[g : g + 3]
        assert all(p.group == g and p.params == group[0].params for p in group)
        assert all(p.seed.spawn_key == (g, 2) for p in group)
    assert plans[0].params != plans[3].params
    assert len({p.faults for p in plans[:3]}) > 1 or len({p.faults for p in plans[3:]}) > 1


def test_the_dispersions_reach_the_scenario(base):
    t = _with(
        "dispersions",
        {
            "initial_soc": 0.8,
            "initial_rate_rad_s": {"dist": "fixed", "value": 1e-4},
            "initial_attitude_deg": {"dist": "fixed", "value": 1.0},
            "sensor_noise_scale": {
                "dist": "fixed",
                "value": 2.0,
                "sensors": ["gyro", "battery_voltage"],
            },
            "inertia_scale": 1.1,
            "array_efficiency": 0.25,
            "battery_capacity_wh": 38.0,
        },
    )
    spec = spec_from_dict(t)
    sc = plan_run(spec, base, 0).scenario(base)
    assert sc.initial.soc == 0.8 and sc.initial.omega_b_rad_s == [1e-4] * 3
    angle = 2.0 * math.acos(min(1.0, abs(sc.initial.q_i_b[3])))
    assert angle == pytest.approx(math.radians(math.sqrt(3.0)), rel=1e-9)  # |(1, 1, 1)| deg
    assert sc.sensors["gyro"]["sigma_v_rad_sqrt_s"] == pytest.approx(2.0 * 9.7e-5 * math.sqrt(0.1))
    assert sc.sensors["battery_voltage"]["sigma"] == pytest.approx(0.02)
    assert all(a.efficiency == 0.25 for a in sc.spacecraft.arrays)
    assert sc.spacecraft.battery.capacity_wh == 38.0
    # inertia: every mass x 1.1 at the same geometry; the wheels' rotors are not scaled
    ratio = np.diag(design_of(sc).inertia_b) / np.diag(design_of(base).inertia_b)
    np.testing.assert_allclose(ratio, 1.1, rtol=2e-3)


def test_distributions_draw_within_their_support():
    rng = np.random.default_rng(1)
    d = parse_distribution(
        {"dist": "normal", "mean": 0.0, "sigma": 1.0, "low": -0.5, "high": 2.0}, "x"
    )
    v = np.array(d.sample(rng, 2000))
    assert v.min() >= -0.5 and v.max() <= 2.0 and d.support() == (-0.5, 2.0)
    lu = parse_distribution({"dist": "loguniform", "low": 1e-6, "high": 1e-3}, "x")
    v = np.log10(lu.sample(rng, 4000))
    assert -6.0 <= v.min() and v.max() <= -3.0 and abs(np.median(v) + 4.5) < 0.1
    ch = parse_distribution({"dist": "choice", "values": [1, 2], "weights": [0.0, 1.0]}, "x")
    assert set(ch.sample(rng, 50)) == {2}
    assert parse_distribution("5min", "x", duration=True) == Distribution(
        "fixed", (("value", 300.0),)
    )
    ln = parse_distribution({"dist": "lognormal", "median": 2.0, "sigma": 0.1}, "x")
    assert abs(np.median(ln.sample(rng, 4000)) - 2.0) < 0.02
