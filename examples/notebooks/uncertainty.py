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
# # Uncertainty across subsystems: linearisation, the unscented transform and Monte Carlo
#
# The paper's example ex:navigation-uncertainty asks for uncertainty that flows from one
# subsystem to the next: attitude knowledge becomes antenna pointing loss, which becomes link
# quality (C/N0), which becomes data throughput. `awareness.uncertainty` pushes a Gaussian (or
# a sample set) through such a chain of the toolkit's own models by three methods:
#
# * **linearisation**: the mean through the model, the covariance through its Jacobian;
# * **the unscented transform**: a few sigma points through the model (filterpy's points);
# * **Monte Carlo**: many samples through the batched model, with confidence intervals.
#
# This notebook shows where they agree, and where linearisation breaks. The same studies run
# from the command line: `awareness propagate link|tcm|recharge`.

# %%
# %matplotlib inline
import os

import numpy as np

from awareness.uncertainty.chains import build_case
from awareness.uncertainty.plots import figure_case
from awareness.uncertainty.propagate import Chain, Model, propagate

SMALL = os.environ.get("AWARENESS_NOTEBOOK_SIZE") == "small"
N = 4_000 if SMALL else 40_000  # Monte Carlo samples
SEED = 20241


def table(result):
    """Mean and standard deviation of each stage's first output, by method."""
    print(f"{'stage':16s} {'quantity':28s} {'linear':>22s} {'unscented':>22s} {'Monte Carlo':>22s}")
    for st in result.stages:
        name = f"{st.monte_carlo.names[0]} [{st.monte_carlo.units[0]}]"
        cells = [f"{x.mean[0]:10.4g} +- {x.std[0]:9.3g}" for x in st.by_method().values()]
        print(f"{st.name:16s} {name:28s} " + " ".join(f"{c:>22s}" for c in cells))


# %% [markdown]
# ## 1. A mild nonlinearity: the three methods agree
#
# The recharge chain: the five arrays' health (efficiency factors, 1-sigma 10 %) and the
# attitude error (0.5 deg) feed the generated power (eq:power-solar-lf), then the net power,
# then the time to recharge the two 40 Wh batteries from 30 % to 95 % (eq:power-charge-lf,
# the paper's low-fidelity model: energy in at the net power, no charge-rate limit). Over
# this spread the chain is nearly linear: the three methods give the same standard
# deviation, and UT and Monte Carlo the same mean (the recharge time goes as 1 / power:
# linearisation's mean is a little short).

# %%
case = build_case("recharge")
result = propagate(case.chain, case.mean, case.cov, n_samples=N, seed=SEED)
table(result)
mc = result.final.monte_carlo
lo, hi = mc.mean_interval(0.99)
ut = result.final.unscented
print("recharge time: UT mean", ut.mean[0], "s; MC 99 % interval", lo[0], hi[0])
assert lo[0] <= ut.mean[0] <= hi[0], "UT and MC disagree on a mildly nonlinear chain"

# %%
fig = figure_case(result, case)
fig  # a notebook shows the figure a cell ends with

# %% [markdown]
# ## 2. Where linearisation breaks: pointing loss on boresight
#
# On the downlink attitude the antenna points at the Earth; the attitude error moves the
# boresight off the Earth by an angle theta, and the pointing loss is 12 (theta/theta_3dB)^2
# dB (SMAD eq. 13-21): quadratic, with a zero gradient at theta = 0. Linearisation therefore
# says the loss is exactly zero with zero spread, whatever the attitude uncertainty, while
# the truth (Monte Carlo) is a skewed distribution of mean about 0.14 dB at 0.5 deg of
# attitude knowledge. The unscented transform catches the mean exactly and about half the
# spread: its three-point rule cannot see the fourth moment of a chi-square-like output.

# %%
case = build_case("link")
result = propagate(case.chain, case.mean, case.cov, n_samples=N, seed=SEED)
table(result)
loss = result.stage("pointing_loss").by_method()
lo, hi = loss["monte_carlo"].mean_interval(0.99)
print(f"pointing loss mean: linear {loss['linear'].mean[0]:.4f} dB, unscented "
      f"{loss['unscented'].mean[0]:.4f} dB, Monte Carlo 99 % [{lo[0]:.4f}, {hi[0]:.4f}] dB")  # fmt: skip
assert loss["linear"].mean[0] < lo[0], "linearisation should miss the mean loss here"
assert lo[0] <= loss["unscented"].mean[0] <= hi[0]

# %%
fig = figure_case(result, case)
fig  # a notebook shows the figure a cell ends with

# %% [markdown]
# ### And where a Gaussian of any kind breaks: the link's throughput at 2 deg of knowledge
#
# The downlink rate is planned on boresight and held, with a 3 dB margin. At 0.5 deg of
# attitude knowledge the pointing loss never uses the margin up, so the throughput does not
# vary at all (above). At 2 deg it sometimes does, and then the frames fail down the code's
# waterfall: the throughput is full or almost nothing. A Gaussian summary (linearised or
# unscented) cannot say how often the link delivers less than 90 %; Monte Carlo can, with
# its Clopper-Pearson interval.

# %%
case = build_case("link", attitude_sigma_rad=np.radians(2.0))
result = propagate(case.chain, case.mean, case.cov, n_samples=N, seed=SEED)
q = case.tail  # the question the chain is asked: throughput below 90 % of its nominal
print(q.text)
for k, x in result.final.by_method().items():
    tp = x.tail_probability(q.threshold, q.component, q.above)
    ci = f" [{tp.low:.3f}, {tp.high:.3f}] (Clopper-Pearson 95 %)" if tp.n else ""
    print(f"  {k:12s} {tp.probability:.3f}{ci}")
mc_tail = result.final.monte_carlo.tail_probability(q.threshold, q.component, q.above)
assert 0.05 < mc_tail.probability < 0.95, "expected a split link at 2 deg"

# %%
fig = figure_case(result, case)
fig  # a notebook shows the figure a cell ends with

# %% [markdown]
# ## 3. A chain of your own
#
# Any batched function can be a stage. Here, the textbook case of Julier & Uhlmann (1997)
# (also Simon, *Optimal State Estimation*, section 14.1): a range and bearing measurement
# turned into Cartesian coordinates. With a large bearing uncertainty the mean of the
# Cartesian position moves inward (the arc's chord); linearisation keeps it on the circle.

# %%
polar = Model(
    "to_cartesian",
    lambda x: np.column_stack([x[:, 0] * np.cos(x[:, 1]), x[:, 0] * np.sin(x[:, 1])]),
    ("range", "bearing"),
    ("m", "rad"),
    ("x", "y"),
    ("m", "m"),
    description="range and bearing to Cartesian",
)
r_m, sigma_r_m, sigma_b_rad = 1.0, 0.02, np.radians(15.0)
result = propagate(Chain([polar]), [r_m, np.pi / 2], np.diag([sigma_r_m**2, sigma_b_rad**2]),
                   n_samples=N, seed=SEED)  # fmt: skip
d = result.final.by_method()
# exact mean of y: r E[sin b] = r sin(pi/2) exp(-sigma_b^2 / 2) (Gaussian characteristic function)
y_exact = r_m * np.exp(-(sigma_b_rad**2) / 2)
lo, hi = d["monte_carlo"].mean_interval(0.99)
for k, x in d.items():
    print(f"{k:12s} mean y = {x.mean[1]:.5f} m")
print(f"exact        mean y = {y_exact:.5f} m; Monte Carlo 99 % [{lo[1]:.5f}, {hi[1]:.5f}]")
assert lo[1] <= y_exact <= hi[1] and d["linear"].mean[1] > hi[1]
