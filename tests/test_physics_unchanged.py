"""The physics is unchanged: 2 h default runs against stored reference records
(tests/data/reference_2h_*.npz, written by tests/data/make_reference.py, every 60 s).

The tolerance of each column is not the bits of the machine that wrote the reference: it is the
run's measured sensitivity to rounding (tests/data/reference_2h_*_tolerance.json: ten times the
largest departure of runs whose initial state was perturbed by a few ulps, plus a few ulps of the
column). A change of the physics moves a column far beyond that; another CPU's rounding does not.
Bit-identity is asserted where it holds: between two runs on one machine
(tests/test_simulate.py) and across numpy's and OpenBLAS's CPU-specific code paths
(tests/test_portable.py).

The measured sensitivities are themselves bounded by :data:`CEILING`, figures far below what
the physics resolves (the RK4 orbit step's own error is about 1e-6 m per step, the star tracker's
noise 1e-5 rad): a reference whose runs were chaotic (a discrete decision flipping under an ulp)
would get a tolerance too loose to mean anything, and fails here instead.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from awareness.harness.runner import simulate
from sim.scenario import default_scenario, undispersed

DATA = Path(__file__).parent / "data"

#: Largest tolerance a reference may claim, per column prefix (units of the column).
CEILING = {
    "r_sc_sb_i_": 0.1,  # m
    "v_sc_sb_i_": 1e-6,  # m/s
    "q_i_b_": 1e-6,
    "omega_b_": 1e-8,  # rad/s
    "wheel_speed_": 1e-2,  # rad/s
    "wing_angle": 1e-6,  # rad
    "battery_soc_": 1e-6,
    "solar_power_w": 1e-3,  # W
    "data_stored_bytes": 1.0,  # B
    "link_effective_rate_bps": 1.0,
    "sep_propellant_kg": 1e-9,
    "t_s": 1e-6,
    "elapsed_s": 1e-9,
    "mode": 0.0,
}


def _reference(case: str) -> tuple[dict, dict]:
    ref = np.load(DATA / f"reference_2h_{case}.npz")
    meta = json.loads((DATA / f"reference_2h_{case}_tolerance.json").read_text())
    return {k: ref[k] for k in ref.files}, meta["tolerance"]


@pytest.mark.parametrize("case", ["truth", "closed_loop"])
def test_every_column_has_a_measured_tolerance_below_its_ceiling(case):
    ref, tol = _reference(case)
    assert set(tol) == set(ref)
    for name, t in tol.items():
        ceiling = next(v for k, v in CEILING.items() if name.startswith(k))
        assert 0.0 <= t <= ceiling, f"{name}: tolerance {t:g} above the ceiling {ceiling:g}"


@pytest.mark.slow
@pytest.mark.parametrize("case", ["truth", "closed_loop"])
def test_two_hour_record_matches_the_reference(case):
    ref, tol = _reference(case)
    truth = case == "truth"
    rec = simulate(
        undispersed(default_scenario()),  # as the reference was made before dispersions
        duration_s=7200.0,
        knowledge=None if truth else "perfect",
        with_sensors=not truth,
    )
    rows = slice(0, None, 6)
    for name, expected in ref.items():
        np.testing.assert_allclose(
            rec.table[name][rows], expected, rtol=0, atol=tol[name], err_msg=name
        )
