"""What the warm-up says of whatever it skipped: a :class:`WarmupWarning`, never an error."""

from __future__ import annotations

import sys
import warnings

#: The warm-up's package: a warning is attributed to the first caller outside it.
PACKAGE = __name__.rpartition(".")[0]


class WarmupWarning(RuntimeWarning):
    """Something the warm-up skipped; the run compiles it lazily instead."""


def warn(message: str) -> None:
    """A WarmupWarning, attributed to the first caller outside this package."""
    frame, level = sys._getframe(0), 1
    while frame is not None and _inside(frame.f_globals.get("__name__")):
        frame, level = frame.f_back, level + 1
    warnings.warn(f"warm-up: {message}", WarmupWarning, stacklevel=level)


def _inside(module: str | None) -> bool:
    return module == PACKAGE or (module or "").startswith(f"{PACKAGE}.")
