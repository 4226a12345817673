"""Uncertainty propagation (issue 20): linearisation, the unscented transform and Monte Carlo
through a model or a chain of models (:mod:`.propagate`), the paper's three chains built from the
toolkit's own models (:mod:`.chains`), their figures (:mod:`.plots`) and ``awareness propagate``
(:mod:`.cli`). DESIGN.md, "What it is for" (3); paper Example ex:navigation-uncertainty."""

from awareness.uncertainty.propagate import (
    METHODS,
    Chain,
    Distribution,
    Model,
    Propagation,
    StageResult,
    TailProbability,
    linearised,
    monte_carlo,
    numerical_jacobian,
    propagate,
    unscented,
)

__all__ = [
    "METHODS",
    "Chain",
    "Distribution",
    "Model",
    "Propagation",
    "StageResult",
    "TailProbability",
    "linearised",
    "monte_carlo",
    "numerical_jacobian",
    "propagate",
    "unscented",
]
