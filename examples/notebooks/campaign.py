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
# # A small fault campaign and its report
#
# A campaign is many seeded runs with sampled dispersions and faults, scored against the
# fault log: how often each fault is detected (Pd), how fast, how often the spacecraft cries
# wolf (false alarms per hour), and how often it blames the wrong component. Every figure
# carries its confidence interval.
#
# This notebook runs the smoke campaign of `examples/campaigns/smoke.toml` (wheel failures and
# battery cell shorts, a third of the runs fault-free), resumes it, re-runs one run alone to
# show it is reproducible, and reads the report. From the command line the same is
# `awareness campaign examples/campaigns/smoke.toml --out runs/smoke` then
# `awareness report runs/smoke`.

# %%
# %matplotlib inline
import os
import tempfile
from pathlib import Path

import pyarrow.parquet as pq

import awareness
from awareness.campaign import load_campaign, run_campaign
from awareness.campaign.report import compute, report

SMALL = os.environ.get("AWARENESS_NOTEBOOK_SIZE") == "small"
# the example specs beside the package of this clone (pip install -e .)
SPEC = Path(awareness.__file__).resolve().parents[1] / "examples" / "campaigns" / "smoke.toml"
OUT = Path(os.environ.get("AWARENESS_NOTEBOOK_OUT") or tempfile.mkdtemp()) / "campaign-smoke"
RUNS = 4 if SMALL else 12
WORKERS = 0 if SMALL else 2  # 0: in this process (the test suite's kernel); 2: a local pool

# %% [markdown]
# ## 1. The spec
#
# A TOML file: the base scenario, runs, master seed, duration, dispersions (each a
# distribution) and the fault sampling (kinds with weights, targets, onset and magnitude
# distributions, the fault-free fraction). It is validated whole before any run; a bad field
# is named (`faults.kinds[1].magnitude.high: must be in ...`).

# %%
spec = load_campaign(SPEC)
print(spec.name, "|", spec.runs, "runs of", spec.duration_s, "s | master seed", spec.seed)
print("fault kinds:", [k.kind for k in spec.faults], "| fault-free fraction",
      spec.fault_free_fraction)  # fmt: skip

# %% [markdown]
# ## 2. Run half, then resume
#
# Each finished run is one fsynced line of `manifest.jsonl`: a campaign killed partway (Ctrl-C,
# `kill -9`, a lost Dask worker) resumes with the same call, keeping what finished and
# running none twice.

# %%
first = run_campaign(spec, OUT, runs=RUNS // 2, workers=WORKERS, progress=False)
print("first call:", first.ran, "ran,", first.failed, "failed")
second = run_campaign(spec, OUT, runs=RUNS, workers=WORKERS, progress=False)
print("resumed:", second.skipped, "kept,", second.ran, "ran now;", second.finished, "finished")
assert second.skipped == first.finished and second.finished == RUNS

# %% [markdown]
# ## 3. One run alone, the same bits
#
# Run i takes the i-th child of the master SeedSequence for its dispersions, its fault and its
# simulation seed: re-run alone (`--only I`), it gives the record the campaign stored.

# %%
again = run_campaign(spec, OUT, runs=RUNS, only=1, workers=0, progress=False)
print("run 1 re-run alone: identical to the stored one:", again.identical)
assert again.identical

# %% [markdown]
# ## 4. The runs table
#
# `summaries.parquet`: one row per run, with the sampled parameters, the injected fault, the
# first alarm, the diagnosis and whether it named the right component.

# %%
table = pq.read_table(OUT / "summaries.parquet").to_pylist()
cols = ("index", "fault_kind", "fault_target", "detected", "latency_s", "diagnosis_component",
        "isolation_correct", "false_alarms", "wall_s")  # fmt: skip
for row in table:
    print("  ".join(f"{c}={row[c]}" for c in cols))

# %% [markdown]
# ## 5. The report
#
# Pd and false alarms per hour with their intervals (Clopper-Pearson, Garwood), the detection
# latency, the isolation confusion matrix (with "unknown"), and ROC curves from re-thresholding
# the recorded detector statistics, without re-simulating.

# %%
numbers = compute(OUT)
print("overall:", numbers["overall"])
print("false alarms:", numbers["false_alarms"])
paths = report(OUT)
print("report:", paths["html"])


# %%
def show(path: Path):
    """The PNG in a notebook (IPython's display), its path as plain Python."""
    try:
        from IPython.display import Image
    except ImportError:
        return str(path)
    return Image(filename=str(path))


show(paths["detection"])

# %%
show(paths["confusion"])

# %%
show(paths["roc"])
