"""Fault-injection campaigns (DESIGN.md, "Campaigns"): many seeded ``simulate()`` calls with
sampled dispersions and faults, recorded so that nothing is lost or run twice, and scored
with confidence intervals.

* :mod:`~awareness.campaign.spec`: the campaign TOML, validated before any run;
* :mod:`~awareness.campaign.sampling`: run i from the i-th child of the master SeedSequence;
* :mod:`~awareness.campaign.engine`: :func:`run_campaign` on a local pool of reused worker
  processes, in this process, or on Dask; resume, failures, Ctrl-C, forked prefixes;
* :mod:`~awareness.campaign.store`: the campaign directory (header, append-only manifest,
  per-run statistics, the runs table);
* :mod:`~awareness.campaign.outcome`: one run's row and statistics;
* :mod:`~awareness.campaign.score`: Pd, false alarms per hour, latency, confusion, ROC;
* :mod:`~awareness.campaign.report`: figures, an HTML page and report.json;
* :mod:`~awareness.campaign.cli`: ``awareness campaign SPEC.toml --out DIR``.
"""

from awareness.campaign.engine import CampaignInterrupted, CampaignResult, run_campaign
from awareness.campaign.spec import CampaignSpec, CampaignSpecError, load_campaign
from awareness.campaign.store import CampaignStoreError

__all__ = [
    "CampaignInterrupted",
    "CampaignResult",
    "CampaignSpec",
    "CampaignSpecError",
    "CampaignStoreError",
    "load_campaign",
    "run_campaign",
]
