"""``awareness report DIR``: (re)write a campaign directory's report (figures as PNG, one
self-contained ``report.html``, ``report.json``) from what the directory holds, without
simulating anything (the same as ``awareness campaign SPEC --out DIR --report-only``)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("campaign_dir", metavar="DIR", help="a campaign's --out directory")
    return p


def main(args: argparse.Namespace) -> int:
    from awareness.campaign.cli import write_report

    return write_report(Path(args.campaign_dir))


__all__ = ["add_arguments", "main"]
