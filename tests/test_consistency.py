"""Filter consistency: the chi-square bands (awareness.harness.consistency) and, marked slow, a
small seeded Monte Carlo of the closed loop on estimates whose ANEES and NIS fall in them.

The full-size figure (50 runs of 2 h) comes from ``python benchmarks/consistency.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from awareness.harness.consistency import (
    BLOCKS,
    anees_band,
    consistency_report,
    nees,
    probe_runs,
)
from sim.scenario import default_scenario


def test_anees_band_matches_the_chi_square_table():
    # chi-square table (e.g. Abramowitz & Stegun 1964, Table 26.8): chi2(100) has its 2.5 % and
    # 97.5 % points at 74.222 and 129.561; N = 50 runs of a 2-state error average them over 50.
    b = anees_band(50, 2)
    assert b.lo == pytest.approx(74.222 / 50, abs=1e-4)
    assert b.hi == pytest.approx(129.561 / 50, abs=1e-4)
    assert b.contains(2.0) and not b.contains(1.4)


def test_nees_of_known_errors():
    P = np.diag([4.0, 1.0])
    assert nees(np.array([2.0, 1.0]), P) == pytest.approx(2.0)  # 4/4 + 1/1
    e = np.array([[[2.0, 0.0], [0.0, 3.0]]])  # (runs, times, n)
    np.testing.assert_allclose(nees(e, np.broadcast_to(P, (1, 2, 2, 2))), [[1.0, 9.0]])


def test_nees_of_consistent_gaussian_samples_is_inside_the_band():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(6, 6))
    P = A @ A.T + np.eye(6)
    e = rng.multivariate_normal(np.zeros(6), P, size=(40, 25))
    v = nees(e, np.broadcast_to(P, (40, 25, 6, 6)))
    band = anees_band(40, 6, probability=0.99)
    assert np.mean((v.mean(axis=0) >= band.lo) & (v.mean(axis=0) <= band.hi)) >= 0.9
    assert not anees_band(40, 6).contains(2.0 * v.mean())  # twice too confident: outside


#: The streams whose mean NIS is known to fall outside its band, and on which side: the
#: evidence of benchmarks/consistency.py (README, "Consistency"). Each is asserted to be still
#: there, so that mending it fails this test and moves it into the consistent set.
KNOWN_OFF_BAND = {
    "battery_voltage": "conservative",  # a resistance-error allowance the truth does not need
}


@pytest.fixture(scope="module")
def small_monte_carlo():
    """Eight seeded 40-minute closed loops on estimates (the full size is the benchmark's),
    sampled every 60 s after the first 10 min: 30 times."""
    samples = probe_runs(default_scenario(), range(2000, 2008), 2400.0, every_s=60.0, skip_s=600.0)
    return consistency_report(samples, probability=0.95)


def _fewest_inside(n_times: int, p_outside: float = 0.05, alpha: float = 1e-3) -> int:
    """The fewest of ``n_times`` per-time ANEES values a consistent filter leaves inside their
    95 % band, at the ``alpha`` level: n minus the binomial(n, 0.05) quantile at 1 - alpha (the
    times taken as independent; correlated times only make the count vary more)."""
    return n_times - int(stats.binom.ppf(1.0 - alpha, n_times, p_outside))


@pytest.mark.slow
@pytest.mark.parametrize("block", list(BLOCKS))
def test_every_state_block_is_inside_its_band_as_often_as_the_binomial_allows(
    small_monte_carlo, block
):
    f = small_monte_carlo["filters"][block]
    assert f["dim"] == BLOCKS[block] and f["runs"] == 8
    n = f["anees_t"].size
    inside = round(f["inside_fraction"] * n)
    assert inside >= _fewest_inside(n), (block, f["anees_t"], f["band"])
    assert np.all(np.isfinite(f["anees_t"]))


@pytest.mark.slow
def test_every_nis_stream_is_inside_its_pooled_band_or_known_off(small_monte_carlo):
    """The mean NIS of each stream over all its accepted updates (thousands for the tracker;
    innovations of a consistent filter are white, so the pooled band is the right one)."""
    nis = small_monte_carlo["nis"]
    assert {"star_tracker", "sun_sensor", "radiometric", "battery_voltage"} <= set(nis)
    for kind, n in nis.items():
        b = n["band"]
        side = KNOWN_OFF_BAND.get(kind)
        if side is None:
            assert b.contains(n["mean"]), (kind, n["mean"], b)
        elif side == "conservative":
            assert n["mean"] < b.lo, (
                f"{kind} is no longer conservative: move it out of KNOWN_OFF_BAND"
            )
        else:
            assert n["mean"] > b.hi, f"{kind} is no longer overconfident: move it"
