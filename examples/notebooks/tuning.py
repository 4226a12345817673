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
# # Tuning an estimator by the likelihood of its innovations
#
# A filter is only as good as the noise figures it assumes. Assume the star tracker ten times
# noisier than it is and the attitude filter trusts its gyro too much: its errors stay small
# but its own 3-sigma is far too wide, its innovations far too small for their covariance
# (NIS << dof), and the detectors that rest on those innovations go blind.
#
# This notebook
# 1. records seeded closed-loop runs (every gyro and star tracker sample),
# 2. replays them through the attitude filter with the star tracker's noise mis-set 10x, and
#    shows NIS and NEES outside their chi-square bands,
# 3. draws the innovations' log-likelihood against the assumed noise: its maximum sits at
#    the truth,
# 4. fits the figures automatically (`awareness.tuning.tune`, scipy.optimize over the log of
#    each figure, its 95 % factor from the curvature) and shows NIS and NEES back inside.
#
# The same from the command line: `awareness tune attitude --mis-set 10`.

# %%
# %matplotlib inline
import os

import numpy as np
from matplotlib.figure import Figure

from awareness.tuning.fit import format_tuning, log_likelihood, tune
from awareness.tuning.replay import nominal_parameters, record_runs, replay
from sim.scenario import default_scenario

SMALL = os.environ.get("AWARENESS_NOTEBOOK_SIZE") == "small"
DURATION_S = 600.0 if SMALL else 1800.0
SEEDS = (20,) if SMALL else (20, 21)
MIS_SET = 10.0

# %% [markdown]
# ## 1. Seeded runs, recorded once
#
# The runs fly the closed loop on the onboard estimators; every measurement is kept so that
# the filter can be replayed as often as a fit needs without simulating again.

# %%
runs = record_runs(default_scenario(), SEEDS, DURATION_S)
run = runs[0]
nominal = nominal_parameters(run.design, run.estimation, "attitude")
print("the attitude filter's nominal noise figures:")
for k, v in nominal.items():
    print(f"  {k:22s} {v:.4g}")

# %% [markdown]
# ## 2. The star tracker's noise mis-set 10x
#
# NIS: each innovation's squared size in its own covariance, mean dof (3) for a consistent
# filter. NEES: the attitude error against the recorded truth in the filter's covariance,
# mean 3 (the three attitude error states) for a consistent filter.

# %%
STAR = ("sigma_cross_rad", "sigma_about_rad")
wrong = {k: MIS_SET * nominal[k] for k in STAR}
for label, values in (("nominal", {}), (f"star tracker x{MIS_SET:g}", wrong)):
    r = replay(run, "attitude", values, nees_every_s=30.0, skip_s=300.0)
    nis = r.nis["star_tracker"]
    nees = r.nees["attitude"]
    print(f"{label:20s} mean NIS star tracker {nis.mean():7.3f} (dof 3)   "
          f"mean NEES attitude {nees.mean():7.3f} (dof {r.nees_dof['attitude']})")  # fmt: skip

# %% [markdown]
# ## 3. The likelihood knows the truth
#
# The innovations' Gaussian log-likelihood, summed over the runs, as a function of the star
# tracker's assumed noise (both axes scaled together). It peaks at the scale the truth flies.

# %%
scales = np.geomspace(0.3, 10.0, 7 if SMALL else 13)
ll = [
    log_likelihood(runs, "attitude", {k: s * nominal[k] for k in STAR}) for s in scales
]  # fmt: skip
best = scales[int(np.argmax(ll))]
print(f"largest log-likelihood at {best:.2f} x the nominal star tracker noise")
assert 0.5 < best < 2.0, "the likelihood should peak near the true noise"

fig = Figure(figsize=(7.5, 4.0), layout="constrained")
ax = fig.add_subplot()
ax.semilogx(scales, np.array(ll) - max(ll), "o-")
ax.axvline(1.0, color="0.4", ls="--", label="the truth's noise (the design's figure)")
ax.axvline(MIS_SET, color="C3", ls=":", label=f"the mis-set start ({MIS_SET:g}x)")
ax.set_xlabel("assumed star tracker noise / the design's figure [-]")
ax.set_ylabel("log-likelihood - its maximum [-]")
ax.set_title("Innovations' log-likelihood against the star tracker noise the filter assumes")
ax.grid(alpha=0.3, which="both")
ax.legend()
fig  # a notebook shows the figure a cell ends with

# %% [markdown]
# ## 4. Automatic tuning
#
# `tune` starts the chosen figures at 10x their nominal value, maximises the likelihood over
# the log of each (scipy.optimize, bounded within two decades), gives each a 95 % factor from
# the curvature, says which the data cannot hold (a likelihood flat within 1.92 at a tenth and
# at ten times: the gyro's rate random walk in runs this short), and measures NIS and NEES
# before and after against their chi-square bands.

# %%
result = tune(runs, "attitude", names=STAR, mis_set=MIS_SET)
print(format_tuning(result))
for k in STAR:
    ratio = result.fit.values[k] / result.truth[k]
    print(f"{k}: fitted / truth = {ratio:.3f}")
    assert 1 / 1.5 < ratio < 1.5, f"{k} not recovered within 1.5x"
inside = result.after.inside()
print("inside the bands after tuning:", inside)
assert inside["NIS star_tracker"], "the star tracker NIS should be back in its band"

# %%
fig = Figure(figsize=(7.5, 3.6), layout="constrained")
ax = fig.add_subplot()
names = ["NIS star_tracker", "NEES attitude"]
before = [result.before.nis["star_tracker"], result.before.nees["attitude"]]
after = [result.after.nis["star_tracker"], result.after.nees["attitude"]]
for i, ((m0, band), (m1, _)) in enumerate(zip(before, after, strict=True)):
    ax.fill_between([i - 0.3, i + 0.3], band.lo, band.hi, color="0.8", lw=0,
                    label="95 % chi-square band of the mean" if i == 0 else None)  # fmt: skip
    ax.hlines([band.lo, band.hi], i - 0.3, i + 0.3, color="0.3", lw=1)
    ax.plot(i - 0.15, m0, "v", color="C3", ms=9, label="mis-set 10x" if i == 0 else None)
    ax.plot(i + 0.15, m1, "o", color="C2", ms=9, label="after tuning" if i == 0 else None)
ax.set_xticks(range(len(names)), names)
ax.set_yscale("log")
ax.set_ylabel("mean over the runs [-]")
ax.set_title("Consistency before and after tuning (mean NIS per stream, NEES per block)")
ax.grid(alpha=0.3, axis="y", which="both")
ax.set_xlim(-0.6, len(names) - 0.4)
ax.legend(loc="lower right")
fig  # a notebook shows the figure a cell ends with
