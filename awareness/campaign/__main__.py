"""``python -m awareness.campaign SPEC.toml --out DIR``: what ``awareness campaign`` does."""

import sys

from awareness.campaign.cli import run

if __name__ == "__main__":
    sys.exit(run())
