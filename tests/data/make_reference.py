"""Write the reference records of tests/test_physics_unchanged.py: 2 h of the default scenario,
truth only and closed loop on perfect knowledge, every 60 s.

    python tests/data/make_reference.py truth
    python tests/data/make_reference.py closed_loop

Run only when the physics is meant to change, and say why in the commit.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from awareness.harness.runner import simulate
from sim.scenario import default_scenario, undispersed

COLUMNS = (
    "t_s", "elapsed_s", "r_sc_sb_i_", "v_sc_sb_i_", "q_i_b_", "omega_b_", "wheel_speed_",
    "battery_soc_", "data_stored_bytes", "mode", "solar_power_w", "link_effective_rate_bps",
    "wing_angle", "sep_propellant_kg",
)  # fmt: skip


def main(case: str) -> None:
    truth = case == "truth"
    r = simulate(
        undispersed(default_scenario()),  # as the reference was made before dispersions
        duration_s=7200.0,
        knowledge=None if truth else "perfect",
        with_sensors=not truth,
    )
    keep = {k: v[::6] for k, v in r.table.items() if k.startswith(COLUMNS)}
    np.savez_compressed(Path(__file__).parent / f"reference_2h_{case}.npz", **keep)


if __name__ == "__main__":
    main(sys.argv[1])
