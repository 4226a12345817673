"""``python -m awareness.harness.warmup [--jobs N] [--force] [--write-manifest]`` (see the
package: what ``awareness warmup`` does, and the manifest's generator)."""

import sys

from awareness.harness.warmup import main

if __name__ == "__main__":
    sys.exit(main())
