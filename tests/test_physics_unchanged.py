"""The physics is unchanged by the speed work: 2 h default runs against records made before it
(tests/data/reference_2h_*.npz, written by tests/data/make_reference.py at commit 'comms figure:
frame error rate...', every 60 s).

Tolerances: the truth alone is deterministic floating point; a compiled kernel may reassociate
sums, so agreement is to rounding amplified over 72 000 attitude steps (1e-9 in attitude, 1e-6 m
in position). In closed loop the flight software's decisions feed back, so the bound is looser
(the same modes at the same times; attitude to 1e-6, SoC to 1e-6).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from awareness.harness.runner import simulate
from sim.scenario import default_scenario, undispersed

DATA = Path(__file__).parent / "data"

TOL = {  # (absolute tolerance truth only, closed loop) per column prefix
    "r_sc_sb_i_": (1e-6, 1e-3),  # m
    "v_sc_sb_i_": (1e-9, 1e-6),  # m/s
    "q_i_b_": (1e-9, 1e-6),
    "omega_b_": (1e-12, 1e-8),  # rad/s
    "wheel_speed_": (1e-8, 1e-4),  # rad/s
    "wing_angle": (1e-9, 1e-6),  # rad
    "battery_soc_": (1e-9, 1e-6),
    "solar_power_w": (1e-6, 1e-3),  # W
    "data_stored_bytes": (1e-3, 10.0),  # B
    "link_effective_rate_bps": (1e-6, 1.0),
    "sep_propellant_kg": (1e-12, 1e-9),
    "t_s": (0.0, 0.0),
    "elapsed_s": (0.0, 0.0),
    "mode": (0.0, 0.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", ["truth", "closed_loop"])
def test_two_hour_record_matches_the_reference(case):
    ref = np.load(DATA / f"reference_2h_{case}.npz")
    truth = case == "truth"
    rec = simulate(
        undispersed(default_scenario()),  # as the reference was made before dispersions
        duration_s=7200.0,
        knowledge=None if truth else "perfect",
        with_sensors=not truth,
    )
    rows = slice(0, None, 6)
    for name in ref.files:
        tol = next(v for k, v in TOL.items() if name.startswith(k))[0 if truth else 1]
        np.testing.assert_allclose(rec.table[name][rows], ref[name], rtol=0, atol=tol, err_msg=name)
