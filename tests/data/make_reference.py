"""Write the reference records of tests/test_physics_unchanged.py and their tolerances: 2 h of
the default scenario (undispersed), truth only and closed loop on perfect knowledge, every 60 s.

    python tests/data/make_reference.py truth
    python tests/data/make_reference.py closed_loop

Run only when the physics is meant to change, and say why in the commit.

The tolerance of each column is measured, not chosen: the same run is repeated from initial
states perturbed by a few ulps (:data:`ULPS` in every perturbed field, signs drawn from a fixed
seed, :data:`N_PERTURBED` runs), and a column's tolerance is :data:`FACTOR` times the largest
departure any of them shows from the unperturbed run, plus :data:`ULPS` ulps of the column's
largest magnitude. A perturbation of a few ulps is what another CPU's or C library's rounding
does to a state; the factor covers that such rounding acts at every step, not once at the start
(a random walk over the run's steps grows like their square root, and the departures measured
here are the largest over the run already). The tolerances are written to
``reference_2h_<case>_tolerance.json`` with the platform that measured them.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from awareness.harness.platform import platform_info
from awareness.harness.runner import simulate
from sim.scenario import default_scenario, undispersed, with_overrides

COLUMNS = (
    "t_s", "elapsed_s", "r_sc_sb_i_", "v_sc_sb_i_", "q_i_b_", "omega_b_", "wheel_speed_",
    "battery_soc_", "data_stored_bytes", "mode", "solar_power_w", "link_effective_rate_bps",
    "wing_angle", "sep_propellant_kg",
)  # fmt: skip
DURATION_S = 7200.0
EVERY = 6  # rows of the record (10 s) kept: every 60 s
ULPS = 4
N_PERTURBED = 3
FACTOR = 10.0
#: The scale of a field whose value is 0 (its ulp would be subnormal): a typical magnitude.
ZERO_SCALE = {"q_i_b": 1.0, "omega_b_rad_s": 1e-3, "wheel_speeds_rpm": 1e3}


def run(case: str, scenario) -> dict[str, np.ndarray]:
    truth = case == "truth"
    r = simulate(
        scenario,
        duration_s=DURATION_S,
        knowledge=None if truth else "perfect",
        with_sensors=not truth,
    )
    return {k: v[::EVERY] for k, v in r.table.items() if k.startswith(COLUMNS)}


def _step(x: float, k: int, scale: float) -> float:
    """``x`` moved by ``k`` ulps of ``max(|x|, scale)``."""
    return x + k * math.ulp(max(abs(x), scale))


def perturbed(base, rng: np.random.Generator):
    """``base`` with its initial state and the small body's mean anomaly moved by +-ULPS ulps."""
    ini = base.initial

    def move(x: float, scale: float = 0.0) -> float:
        return _step(float(x), int(rng.choice((-ULPS, ULPS))), scale)

    initial = {
        "range_m": move(ini.range_m),
        "direction_i": [move(x) for x in ini.direction_i],
        "approach_speed_m_s": move(ini.approach_speed_m_s),
        "q_i_b": [move(x, ZERO_SCALE["q_i_b"]) for x in ini.q_i_b],
        "omega_b_rad_s": [move(x, ZERO_SCALE["omega_b_rad_s"]) for x in ini.omega_b_rad_s],
        "soc": move(ini.soc),
    }
    sb = {"mean_anomaly_deg": move(base.small_body.mean_anomaly_deg)}
    return with_overrides(base, initial=initial, small_body=sb)


def main(case: str) -> None:
    if case not in ("truth", "closed_loop"):
        raise SystemExit(f"case must be 'truth' or 'closed_loop', got {case!r}")
    base = undispersed(default_scenario())  # as the reference was made before dispersions
    ref = run(case, base)
    rng = np.random.default_rng(20261222)
    spread = {k: 0.0 for k in ref}
    for _ in range(N_PERTURBED):
        other = run(case, perturbed(base, rng))
        for k, v in ref.items():
            d = np.abs(other[k].astype(float) - v.astype(float))
            spread[k] = max(spread[k], float(np.max(d)) if d.size else 0.0)
    tol = {}
    for k, v in ref.items():
        big = float(np.max(np.abs(v.astype(float)))) if v.size else 0.0
        floor = ULPS * math.ulp(big) if v.dtype.kind == "f" else 0.0
        tol[k] = FACTOR * spread[k] + floor
    out = Path(__file__).parent
    np.savez_compressed(out / f"reference_2h_{case}.npz", **ref)
    meta = {
        "how": (
            f"{FACTOR:g} x the largest departure of {N_PERTURBED} runs from initial states "
            f"perturbed by +-{ULPS} ulps, plus {ULPS} ulps of the column's largest magnitude "
            "(tests/data/make_reference.py)"
        ),
        "platform": platform_info(),
        "departure": spread,
        "tolerance": tol,
    }
    (out / f"reference_2h_{case}_tolerance.json").write_text(json.dumps(meta, indent=1) + "\n")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "")
