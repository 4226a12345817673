"""Filter consistency: the chi-square bands (awareness.harness.consistency) and, marked slow, a
small seeded Monte Carlo of the closed loop on estimates whose ANEES and NIS fall in them.

The full-size figure (50 runs of 2 h) comes from ``python benchmarks/consistency.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from awareness.harness.consistency import anees_band, consistency_report, nees, probe_runs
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


@pytest.mark.slow
def test_closed_loop_filters_are_consistent_in_a_small_monte_carlo():
    """Four seeded 40-minute runs (the full size is the benchmark's): each filter's ANEES over
    the runs lies in the 99 % band at most sample times, and the star tracker's NIS (thousands
    of updates, the sharpest test) in its 99 % band."""
    samples = probe_runs(default_scenario(), range(2000, 2004), 2400.0, every_s=120.0, skip_s=600.0)
    rep = consistency_report(samples, probability=0.99)
    for name in ("attitude", "orbit", "soc"):
        f = rep["filters"][name]
        assert f["inside_fraction"] >= 0.8, (name, f["anees_t"])
        assert np.all(np.isfinite(f["anees_t"]))
    st = rep["nis"]["star_tracker"]
    assert st["dof"] == 3 and st["band"].contains(st["mean"]), st
