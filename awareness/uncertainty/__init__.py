"""Uncertainty propagation (issue 20): linearisation, the unscented transform and Monte Carlo
through a model or a chain of models (:mod:`.propagate`), the paper's three chains built from the
toolkit's own models (:mod:`.chains`), their figures (:mod:`.plots`) and ``awareness propagate``
(:mod:`.cli`). DESIGN.md, "What it is for" (3); paper Example ex:navigation-uncertainty.

The entry point is ``from awareness.uncertainty.propagate import propagate`` (not re-exported
here: the function would hide its module of the same name).
"""

from awareness.uncertainty.propagate import (
    METHODS,
    Chain,
    Distribution,
    Model,
    Propagation,
    StageResult,
    TailProbability,
)

__all__ = [
    "METHODS",
    "Chain",
    "Distribution",
    "Model",
    "Propagation",
    "StageResult",
    "TailProbability",
]
