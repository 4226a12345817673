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

from __future__ import annotations

import importlib
from typing import Any

#: Public names -> their module, imported on first use: the command line builds its parser
#: from awareness.campaign.cli without the engine's imports (scipy, the flight software).
_LAZY = {
    "CampaignInterrupted": "awareness.campaign.engine",
    "CampaignResult": "awareness.campaign.engine",
    "run_campaign": "awareness.campaign.engine",
    "CampaignSpec": "awareness.campaign.spec",
    "CampaignSpecError": "awareness.campaign.spec",
    "load_campaign": "awareness.campaign.spec",
    "CampaignStoreError": "awareness.campaign.store",
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'awareness.campaign' has no attribute {name!r}")
    return getattr(importlib.import_module(_LAZY[name]), name)


__all__ = sorted(_LAZY)
