"""The link learns (awareness.onboard.estimation.link.Cn0OffsetFilter): the measured C/N0 less
the model's prediction is a C/N0 offset with its sigma, which follows the real link (a
transmitter power drop shows as the offset leaving 0 by its size) and which the downlink planner
flies on instead of the prior link figures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from awareness.harness.runner import simulate
from awareness.onboard.estimation import link as L
from faults import faults_from_tables
from sim.models.interfaces import Measurement
from sim.scenario import default_scenario, with_overrides

T0 = 7.5e8


def _cn0(t: float, value: float, sigma: float = 0.3) -> Measurement:
    return Measurement(t, "downlink_cn0", [value, 0.0], np.diag([sigma**2, 1e-6]))


def test_the_offset_converges_like_a_scalar_kalman_filter():
    """Constant prediction 40 dB-Hz, measurements 38.5 + noise: the offset tends to -1.5 dB and
    its variance to the information form 1 / (1/P0 + n/R) (no drift: PSD 0)."""
    rng = np.random.default_rng(4)
    f = L.Cn0OffsetFilter(T0, sigma0_db=0.7, psd_db2_s=0.0)
    n, R = 200, 0.3**2
    for k in range(1, n + 1):
        f.set_prediction(40.0, 0.0)
        rec = f.update(_cn0(T0 + 10.0 * k, 38.5 + 0.3 * rng.standard_normal()))
        assert rec.accepted, rec.detail
    assert f.sigma_db == pytest.approx(math.sqrt(1.0 / (1.0 / 0.49 + n / R)), rel=1e-9)
    assert abs(f.offset_db + 1.5) < 4.0 * f.sigma_db
    # the prior: the link's uncertain figures together
    assert L.Cn0OffsetFilter(T0).sigma_db == pytest.approx(math.sqrt(L.LinkUncertainty().var_db2))


def test_bad_samples_are_refused_with_their_reason():
    f = L.Cn0OffsetFilter(T0)
    assert f.update(_cn0(T0 + 1.0, 40.0)).reason == "unused"  # no prediction set yet
    f.set_prediction(40.0, 0.0)
    bad = Measurement(T0 + 2.0, "downlink_cn0", [40.0], [[0.09]])
    assert f.update(bad).reason == "shape"
    assert f.update(_cn0(T0 + 3.0, math.nan)).reason == "not_finite"
    assert f.update(_cn0(T0 + 4.0, 80.0)).reason == "gated"  # 40 dB off: beyond the gate
    assert f.offset_db == 0.0 and np.isfinite(f.sigma_db)
    with pytest.raises(ValueError, match="var_db2"):
        f.set_prediction(40.0, -1.0)


def test_the_planner_flies_on_the_learned_offset():
    dist = L.Cn0Distribution.gaussian(45.0, math.sqrt(L.LinkUncertainty().var_db2 + 0.04))
    learned = L.with_learned_offset(dist, -3.0, 0.05)
    assert learned.mean_dbhz == pytest.approx(42.0)
    assert learned.std_dbhz == pytest.approx(math.sqrt(0.04 + 0.05**2))


@pytest.fixture(scope="module")
def passes():
    """3 h on estimates with a downlink early (low start threshold), with and without a 3 dB
    transmitter power drop from 10 min on."""
    sc = with_overrides(
        default_scenario(), onboard={"downlink_start_bytes": 2e6, "downlink_stop_bytes": 1e6}
    )
    drop = {"target": "transmitter", "kind": "transmitter_power_drop", "magnitude": 3.0}
    out = {}
    for name, faults in (("nominal", []), ("drop", [{**drop, "onset": 600.0}])):
        out[name] = simulate(sc, faults_from_tables(faults), seed=3, duration_s=3 * 3600.0)
    return out


@pytest.mark.slow
def test_the_learned_offset_follows_the_real_link(passes):
    for name, expected in (("nominal", 0.0), ("drop", -3.0)):
        t = passes[name].table
        used = passes[name].innovations["sensor_id"] == "downlink_cn0"
        assert used.sum() > 50, name  # a pass happened and its C/N0 was used
        b, s = float(t["cn0_offset_est_db"][-1]), float(t["cn0_offset_sigma_db"][-1])
        assert s < 0.2, name  # learned, from the prior 0.69 dB
        # within its 3 sigma of the truth (plus the model's own error, a few hundredths)
        assert abs(b - expected) < 3.0 * s + 0.05, (name, b, s)
