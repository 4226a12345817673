# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # A first run: the SmallSat on approach, its estimators, and a fault it notices
#
# This notebook flies the packaged default scenario (the paper's 178 kg SmallSat approaching
# the small body Bennu) twice: once fault-free, once with a gyro bias jump injected. It shows
# what a run returns (`simulate()` gives a `RunRecord`: plain data, no files), the onboard
# estimators' errors against their own 3-sigma, the power budget, and the awareness: the
# alarm, the diagnosis and the executive's response, beside the injected fault.
#
# Open it in Jupyter or VS Code (it is a jupytext percent script), or run it as plain Python.
# `AWARENESS_NOTEBOOK_SIZE=small` (set by the test suite) shortens the runs.

# %%
# %matplotlib inline
import os

import numpy as np
from scipy.spatial.transform import Rotation

from awareness.harness import plots
from awareness.harness.runner import simulate
from faults import FaultSpec
from sim.scenario import default_scenario

SMALL = os.environ.get("AWARENESS_NOTEBOOK_SIZE") == "small"
HOURS = 0.75 if SMALL else 3.0  # simulated hours of each run
ONSET_S = 1200.0 if SMALL else 3600.0  # the fault's onset, seconds after the start
SEED = 2024

# %% [markdown]
# ## 1. The scenario and a fault-free run
#
# The scenario is a validated, frozen TOML file (`sim/scenarios/default.toml`). The run is a
# function of the scenario, the faults and the seed: the same inputs give the same bits.

# %%
scenario = default_scenario()
print(scenario.run.name, "| attitude step", scenario.steps.attitude_s, "s | record every",
      scenario.steps.record_s, "s")  # fmt: skip
clean = simulate(scenario, seed=SEED, duration_s=HOURS * 3600.0)
summary = clean.summary()
for key in ("simulated_s", "wall_s", "real_time_factor", "soc_min", "alarms", "diagnoses"):
    print(f"{key:18s} {summary.get(key)}")

# %% [markdown]
# ## 2. The estimators against their own uncertainty
#
# Each panel is an estimation error (estimate minus truth: the harness keeps both side by
# side) with the filter's own +/-3 sigma. A consistent filter keeps its error inside the band
# about 99.7 % of the time, and not far inside it.

# %%
fig = plots.figure_estimation(clean.table)
fig  # a notebook shows the figure a cell ends with

# %%
tbl = clean.table
q_true = Rotation.from_quat(np.column_stack([tbl[f"q_i_b_{a}"] for a in "xyzw"]))
q_est = Rotation.from_quat(np.column_stack([tbl[f"q_i_b_est_{a}"] for a in "xyzw"]))
att_err_rad = (q_est.inv() * q_true).as_rotvec()  # body axes (the MEKF's error convention)
sigma_rad = np.column_stack([tbl[f"sigma_att_b_{a}"] for a in "xyz"])
settled = tbl["elapsed_s"] > 600.0  # after the uplinked 0.5 deg has been corrected
inside = np.mean(np.abs(att_err_rad[settled]) <= 3.0 * sigma_rad[settled], axis=0)
print("attitude error inside 3 sigma, per body axis:", np.round(inside, 3))
assert np.all(inside > 0.95), "the attitude filter is not consistent on this run"

# %% [markdown]
# ## 3. The power budget
#
# Solar-array generation, loads and the batteries' state of charge (eq:power-solar-lf and
# eq:power-charge-hf of the paper).

# %%
fig = plots.figure_power(clean.table)
fig  # a notebook shows the figure a cell ends with

# %% [markdown]
# ## 4. A fault, noticed
#
# A gyro bias jump of 3e-5 rad/s (6 deg/h) about the body x axis at `ONSET_S`. The onboard
# software never sees the fault's specification: it sees only the gyro's and star tracker's
# samples. The detectors' thresholds come from one system false-alarm rate
# (`[awareness] false_alarm_rate_per_h`, 0.01 per hour by default).

# %%
fault = FaultSpec("gyro-jump", "gyro", "gyro_bias_jump", ONSET_S, magnitude=(3e-5, 0.0, 0.0))
faulty = simulate(scenario, [fault], seed=SEED, duration_s=HOURS * 3600.0)
aw = faulty.awareness
first = min((a["t_s"] for a in aw["alarms"]), default=None)
t0 = faulty.t0_s
print("alarms:", len(aw["alarms"]), "| first alarm",
      None if first is None else f"{first - t0 - ONSET_S:.0f} s after the onset")  # fmt: skip
for d in aw["diagnoses"]:
    print(f"diagnosis at +{d['t_s'] - t0 - ONSET_S:.0f} s: {d['component']} ({d['fault_class']})")
for a in aw["actions"]:
    print(f"action at +{a['t_s'] - t0 - ONSET_S:.0f} s: {a['action']} {a['component']}")
assert any(d["component"] == "gyro" for d in aw["diagnoses"]), "the gyro was not blamed"

# %% [markdown]
# The timeline shows the injected fault (band), every alarm on the stream that raised it, the
# diagnosis and the response, and the executive's mode, on one time axis.

# %%
windows = plots.fault_windows(faulty.fault_log, faulty.t0_s)
fig = plots.figure_timeline(faulty.table, windows, aw["alarms"], aw["diagnoses"], aw["actions"])
fig  # a notebook shows the figure a cell ends with

# %% [markdown]
# ## 5. Where next
#
# * `awareness run --out runs/first` writes all of this to a run directory (Parquet tables,
#   the figures as PNG, `summary.json`).
# * The notebook `tuning.py` tunes the estimators' noise by likelihood; `campaign.py` runs a
#   small fault campaign and scores it; `uncertainty.py` propagates uncertainty through the
#   paper's chains of subsystem models.
